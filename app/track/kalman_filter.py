"""Constant-velocity Kalman filter over box states, vectorised over all tracks (paper section 4.1.1 and 4.2).

Two state layouts, chosen by ``TrackerConfig.kf``:

- ``xywh`` (the paper's change, eq. 10): ``x = [u, v, w, h, u', v', w', h']`` with the box centre ``(u, v)``, its
  width ``w`` and height ``h`` in pixels, and their velocities in pixels per frame.
- ``xyah`` (original DeepSORT, eq. 9): ``x = [u, v, a, h, u', v', a', h']`` with the aspect ratio ``a = w / h``.

Noise standard deviations are proportional to the box size, so a big box near the camera is allowed to move more
pixels than a small one far away: width-like terms (``u``, ``w``) scale with ``w``, height-like terms (``v``, ``h``)
with ``h`` (``xywh``); in ``xyah`` everything scales with ``h`` and the aspect terms use small constants. The
time step is one frame: ``F`` adds the velocity once per :meth:`KalmanFilter.predict`.

Every method takes a batch: ``mean`` (T, 8) and ``covariance`` (T, 8, 8) for T tracks.
"""

from __future__ import annotations

import numpy as np

from app.errors import ConfigError

KF_STATES: tuple[str, ...] = ("xywh", "xyah")

_POSITION_WEIGHT = 1.0 / 20.0
"""Std of a position term per pixel of box size (one frame)."""
_VELOCITY_WEIGHT = 1.0 / 160.0
"""Std of a velocity term per pixel of box size (one frame)."""
_BIRTH_CENTRE_VELOCITY_WEIGHT = 1.0 / 2.0
"""Std of a newborn track's centre velocity (``u'``, ``v'``) per pixel of box size: half a box per frame.

A track born from one detection knows nothing about its speed, and at 10 fps a vehicle moves a large part of its
length per frame (up to 0.4 on the demo road; KITTI's moving camera adds its own motion). Original DeepSORT (30 fps
pedestrians) uses ``10 * _VELOCITY_WEIGHT`` = 1/16 of the box, which makes 22 px/frame on a 66 px box a 5-sigma
velocity: the newborn's second detection fell outside its gate, and the update turned only 20 % of the displacement
into velocity, so the track lagged out of IoU range before ``n_init`` hits. With this prior the second frame's
update is close to two-point differencing (94 % of the displacement becomes velocity, xywh), and the 0.95 gate
reaches about 1.5 box sizes along one axis, for that second detection only: from then on the covariance is the usual
one (see :class:`app.track.association.Cascade`, stage 3). Tried 1/8 to 1: scores on KITTI and the demo clips stop
changing from 1/2 on, where the prior is uninformative next to the measurement. Size velocities keep the DeepSORT
prior (boxes grow slowly).
"""
_ASPECT_STD = 1e-2
"""xyah only: std of the aspect ratio at birth and per frame of process noise."""
_ASPECT_VELOCITY_STD = 1e-5
"""xyah only: std of the aspect ratio's velocity at birth and per frame."""
_ASPECT_MEASUREMENT_STD = 1e-1
"""xyah only: std of a measured aspect ratio."""
_MIN_SIZE = 1.0
"""Noise never scales with less than one pixel, so degenerate boxes keep a positive-definite covariance."""
_SCALE_TERMS = {"xywh": [2, 3, 2, 3], "xyah": [3, 3, 3, 3]}
"""Which measured term gives each of the four terms its pixel scale: w, h, w, h (xywh); h for all four (xyah)."""


def xyxy_to_measurement(xyxy: np.ndarray, kf: str) -> np.ndarray:
    """Boxes (N, 4) ``x1, y1, x2, y2`` -> measurements (N, 4) ``u, v, w, h`` or ``u, v, a, h``."""
    xyxy = np.asarray(xyxy, np.float64).reshape(-1, 4)
    wh = xyxy[:, 2:] - xyxy[:, :2]
    z = np.concatenate([xyxy[:, :2] + wh / 2.0, wh], axis=1)
    if kf == "xyah":
        z[:, 2] = wh[:, 0] / np.maximum(wh[:, 1], 1e-9)
    return z


def measurement_to_xyxy(z: np.ndarray, kf: str) -> np.ndarray:
    """Measurements or the first four state terms (N, >=4) -> boxes (N, 4) ``x1, y1, x2, y2``."""
    z = np.asarray(z, np.float64)
    w = z[:, 2] * z[:, 3] if kf == "xyah" else z[:, 2]
    half = np.stack([w, z[:, 3]], axis=1) / 2.0
    return np.concatenate([z[:, :2] - half, z[:, :2] + half], axis=1)


class KalmanFilter:
    """Kalman filter for boxes in image space with a constant-velocity motion model (eqs. 4-8).

    The observation model ``H = [I_4, 0]`` reads the first four state terms, so ``H P H^T`` and ``P H^T`` are
    slices of ``P`` and never built as matrices.
    """

    def __init__(self, kf: str = "xywh") -> None:
        if kf not in KF_STATES:
            raise ConfigError(f"tracker.kf: must be one of {', '.join(KF_STATES)}, got {kf!r}")
        self.state_layout = kf
        """``xywh`` or ``xyah``: what the four measured state terms are."""
        self._motion = np.eye(8)
        self._motion[:4, 4:] = np.eye(4)  # x_k = A x_{k-1}, dt = 1 frame (eq. 4)

    def _size_scales(self, z: np.ndarray) -> np.ndarray:
        """(T, 4) pixel scale of each of the four measured terms, from states or measurements (T, >=4)."""
        return np.maximum(np.abs(z[:, _SCALE_TERMS[self.state_layout]]), _MIN_SIZE)

    def _std(self, z: np.ndarray, position_weight: float, velocity_weight: float | None, aspect: float) -> np.ndarray:
        """Stds (T, 4), or (T, 8) with velocity terms, proportional to box size.

        In xyah the aspect ratio has no pixel scale: its std is the constant ``aspect`` and its velocity's
        ``_ASPECT_VELOCITY_STD``, as in original DeepSORT.
        """
        scales = self._size_scales(z)
        std = position_weight * scales
        if velocity_weight is not None:
            std = np.concatenate([std, velocity_weight * scales], axis=1)
        if self.state_layout == "xyah":
            std[:, 2] = aspect
            if velocity_weight is not None:
                std[:, 6] = _ASPECT_VELOCITY_STD
        return std

    def initiate(self, measurements: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """New tracks from unassociated measurements (N, 4): mean (N, 8) at zero velocity, covariance (N, 8, 8).

        The initial velocity is unknown: the centre's std is ``_BIRTH_CENTRE_VELOCITY_WEIGHT`` of the box size
        (wide enough for a fast vehicle at 10 fps), the size terms' ten times the per-frame process noise.
        """
        z = np.asarray(measurements, np.float64).reshape(-1, 4)
        mean = np.concatenate([z, np.zeros_like(z)], axis=1)
        std = self._std(z, 2.0 * _POSITION_WEIGHT, 10.0 * _VELOCITY_WEIGHT, _ASPECT_STD)
        std[:, 4:6] = _BIRTH_CENTRE_VELOCITY_WEIGHT * self._size_scales(z)[:, :2]
        return mean, _diag(std**2)

    def predict(self, mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One frame ahead: ``x = A x`` (eq. 4) and ``P = A P A^T + Q`` (eq. 8). (T, 8), (T, 8, 8) in and out."""
        std = self._std(mean, _POSITION_WEIGHT, _VELOCITY_WEIGHT, _ASPECT_STD)
        mean = mean @ self._motion.T
        covariance = self._motion @ covariance @ self._motion.T + _diag(std**2)
        return mean, covariance

    def project(self, mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States to measurement space: projected mean (T, 4) and innovation covariance ``H P H^T + R`` (T, 4, 4)."""
        std = self._std(mean, _POSITION_WEIGHT, None, _ASPECT_MEASUREMENT_STD)
        return mean[:, :4].copy(), covariance[:, :4, :4] + _diag(std**2)

    def update(
        self, mean: np.ndarray, covariance: np.ndarray, measurements: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Correct K states with their associated measurements (K, 4); returns the new mean (K, 8), cov (K, 8, 8).

        ``K = P H^T S^-1`` (eq. 6), ``x = x + K (z - H x)`` (eq. 5), ``P = P - K S K^T`` (= ``(I - K H) P``, eq. 7).
        """
        projected, innovation_cov = self.project(mean, covariance)
        # S is symmetric, so K^T = S^-1 (H P) = S^-1 P[:, :4, :]
        gain = np.linalg.solve(innovation_cov, covariance[:, :4, :]).transpose(0, 2, 1)
        innovation = np.asarray(measurements, np.float64).reshape(-1, 4) - projected
        new_mean = mean + np.einsum("kij,kj->ki", gain, innovation)
        new_cov = covariance - gain @ innovation_cov @ gain.transpose(0, 2, 1)
        return new_mean, (new_cov + new_cov.transpose(0, 2, 1)) / 2.0

    def gating_distance(self, mean: np.ndarray, covariance: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance (T, N) between each track's predicted measurement and each measurement.

        ``d_M(m, n) = (d_n - r_m)^T C_m^-1 (d_n - r_m)`` (eq. 11) over all four terms (chi-square with 4 dof).
        """
        projected, innovation_cov = self.project(mean, covariance)
        z = np.asarray(measurements, np.float64).reshape(-1, 4)
        diff = z[None, :, :] - projected[:, None, :]  # (T, N, 4)
        chol = np.linalg.cholesky(innovation_cov)  # (T, 4, 4), S = L L^T
        # L^-1 d for every (track, measurement): solve once per track with the N differences as columns
        white = np.linalg.solve(chol, diff.transpose(0, 2, 1))  # (T, 4, N)
        return np.einsum("tin,tin->tn", white, white)


def _diag(values: np.ndarray) -> np.ndarray:
    """(T, D) -> (T, D, D) diagonal matrices."""
    t, d = values.shape
    out = np.zeros((t, d, d))
    out.reshape(t, d * d)[:, :: d + 1] = values  # every (d + 1)-th element of a flattened matrix is diagonal
    return out
