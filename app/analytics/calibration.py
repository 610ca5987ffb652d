"""Camera calibration: a homography from image pixels to a metric ground plane, fitted from surveyed points.

The optional ``calibration:`` block of a camera file lists four or more image points with where they lie on the
road, either in metres in a local plane (``ground: [x, y]``) or as WGS84 coordinates (``latlon: [lat, lon]``),
all points the same way::

    calibration:
      points:
        - {image: [412, 630], ground: [0.0, 0.0]}      # lane-marking dash corners, kerb stones, ...
        - {image: [905, 610], ground: [3.5, 0.0]}
        - {image: [1010, 420], ground: [3.5, 12.0]}
        - {image: [610, 430], ground: [0.0, 12.0]}
      origin: [52.0907, 5.1214]                       # latlon only: the local plane's origin (default: the mean)

The road is taken as a plane, so image and ground are related by a 3x3 homography ``H`` (Hartley and Zisserman,
*Multiple View Geometry*, 2nd ed., section 4.1): ``[X, Y, 1]^T ~ H [u, v, 1]^T``. It is fitted by OpenCV
(``cv2.findHomography``, least squares over every point), and the residuals of the points against their surveyed
positions, in metres, say how far the plane and the survey agree. Four points fit exactly (zero residual), so a
fifth or sixth point is what makes the error meaningful.

WGS84 points are converted to east/north metres in the tangent plane at the origin with the ellipsoid's radii of
curvature there (an equirectangular projection): within 300 m of the origin the distortion is below 2 cm.
Longitude differences are taken the short way round, so a survey across the antimeridian (179.9999 and -179.9999)
is a few metres wide, not the width of the Earth.

:func:`calibration_warnings` says where a valid calibration gives poor speeds: count lines outside the area the
points cover, near or beyond the horizon (where a pixel is metres of road), and a horizon inside the frame.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import cv2
import numpy as np
import shapely

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3
DUPLICATE_PX = 0.5
DUPLICATE_M = 0.01
COLLINEAR_TOLERANCE = 0.01
"""Three points count as collinear when one is closer to the line through the other two than this share of
their largest separation."""
MAX_GENERAL_POSITION_CHECK = 20
"""Up to this many points every 4-subset is checked for general position; beyond, the fitted homography's
conditioning decides (so many points of a real survey are never all on two lines)."""
MAX_GROUND_M = 1e8
"""Largest ground coordinate (metres, either axis) a calibration point may have: UTM northings reach 1e7 m, and
beyond 1e8 the fit's arithmetic overflows long before it could mean anything."""
MAX_METRES_PER_PX = 1.0
"""A count line where one pixel is more than this on the ground is "near the horizon": box jitter of a pixel or
two there is metres of apparent motion, so its speeds are unreliable."""
OUTSIDE_SHARE = 0.5
"""A count line with more than this share of its length outside the calibration points' hull is warned about."""


class CalibrationError(ValueError):
    """A degenerate or inconsistent set of calibration points (the message says which points and why)."""


def latlon_to_local(latlon: np.ndarray, origin: tuple[float, float]) -> np.ndarray:
    """WGS84 ``(lat, lon)`` degrees (N, 2) -> east, north metres (N, 2) in the tangent plane at ``origin``."""
    lat0 = math.radians(origin[0])
    s2 = math.sin(lat0) ** 2
    meridian = WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5  # north-south radius of curvature
    normal = WGS84_A / math.sqrt(1 - WGS84_E2 * s2)  # east-west radius of curvature
    delta = np.asarray(latlon, np.float64).reshape(-1, 2) - np.asarray(origin, np.float64)
    delta[:, 1] = (delta[:, 1] + 180.0) % 360.0 - 180.0  # the short way round, across the antimeridian too
    d = np.radians(delta)
    return np.stack([d[:, 1] * normal * math.cos(lat0), d[:, 0] * meridian], axis=1)


def latlon_centre(latlon: np.ndarray) -> tuple[float, float]:
    """The mean (lat, lon) degrees of WGS84 points (N, 2), longitudes averaged the short way round (the centre of
    points at 179.9999 and -179.9999 is 180, not 0)."""
    latlon = np.asarray(latlon, np.float64).reshape(-1, 2)
    first = latlon[0, 1]
    lon = first + float(np.mean((latlon[:, 1] - first + 180.0) % 360.0 - 180.0))
    return float(np.mean(latlon[:, 0])), (lon + 180.0) % 360.0 - 180.0


def apply_homography(h: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Map points through a 3x3 homography. xy: (N, 2) -> (N, 2); NaN where a point maps to infinity."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    w = h[2, 0] * xy[:, 0] + h[2, 1] * xy[:, 1] + h[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (h[0, 0] * xy[:, 0] + h[0, 1] * xy[:, 1] + h[0, 2]) / w
        y = (h[1, 0] * xy[:, 0] + h[1, 1] * xy[:, 1] + h[1, 2]) / w
    out = np.stack([x, y], axis=1)
    out[w == 0] = np.nan
    return out


def horizon_side(h: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """The homogeneous scale ``w`` of image points (N, 2) -> (N,): the ground is where it has the sign it has at
    the calibration points; it is 0 on the horizon line."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return h[2, 0] * xy[:, 0] + h[2, 1] * xy[:, 1] + h[2, 2]


@dataclass(frozen=True)
class Calibration:
    """Image points with their ground positions, and the homography between them.

    image_points: ((u, v), ...) pixels of the camera file's ``frame_size``. ground_points: ((x, y), ...) metres in
    the local plane (east, north for WGS84 input), one per image point. origin_latlon: the plane's origin when
    the points were given as WGS84, else None.
    """

    image_points: tuple[tuple[float, float], ...]
    ground_points: tuple[tuple[float, float], ...]
    origin_latlon: tuple[float, float] | None = None

    @cached_property
    def homography(self) -> np.ndarray:
        """(3, 3) float64 image pixels -> ground metres, normalised to ``h[2, 2] == 1`` where possible."""
        return fit_homography(np.asarray(self.image_points), np.asarray(self.ground_points))

    @cached_property
    def ground_side(self) -> float:
        """+1 or -1: the sign of :func:`horizon_side` on the ground (at the calibration points)."""
        return float(np.sign(np.median(horizon_side(self.homography, np.asarray(self.image_points)))))

    def to_ground(self, xy: np.ndarray) -> np.ndarray:
        """Image pixels (N, 2) -> ground metres (N, 2); NaN for points on or above the horizon."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        ground = apply_homography(self.homography, xy)
        ground[horizon_side(self.homography, xy) * self.ground_side <= 0] = np.nan
        return ground

    def to_image(self, ground: np.ndarray) -> np.ndarray:
        """Ground metres (N, 2) -> image pixels (N, 2) (NaN where the ground point is behind the camera)."""
        h_inv = np.linalg.inv(self.homography)
        ground = np.asarray(ground, np.float64).reshape(-1, 2)
        image = apply_homography(h_inv, ground)
        back = horizon_side(h_inv, ground)  # sign of w for the inverse: points behind the camera flip it
        expected = np.sign(np.median(horizon_side(h_inv, np.asarray(self.ground_points))))
        image[back * expected <= 0] = np.nan
        return image

    def residuals_m(self) -> np.ndarray:
        """(N,) metres between each point's surveyed ground position and where the homography puts it."""
        fitted = apply_homography(self.homography, np.asarray(self.image_points))
        return np.hypot(*(fitted - np.asarray(self.ground_points)).T)

    def rescaled(self, sx: float, sy: float) -> Calibration:
        """The same calibration for a frame scaled by ``sx`` horizontally and ``sy`` vertically."""
        return replace(self, image_points=tuple((u * sx, v * sy) for u, v in self.image_points))


def fit_homography(image: np.ndarray, ground: np.ndarray) -> np.ndarray:
    """Least-squares homography (3, 3) from image points (N, 2) to ground points (N, 2), N >= 4.

    Raises :class:`CalibrationError` when OpenCV finds none (degenerate points).
    """
    h, _ = cv2.findHomography(np.asarray(image, np.float64), np.asarray(ground, np.float64), 0)
    if h is None or not np.isfinite(h).all() or abs(np.linalg.det(h)) < 1e-18:
        raise CalibrationError("the points do not determine a homography (are they on one line?)")
    return h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h


def check_points(image: np.ndarray, ground: np.ndarray) -> None:
    """Refuse point sets that cannot determine a plane-to-plane mapping.

    image, ground: (N, 2) pixels and metres. Raises :class:`CalibrationError` naming the points (0-based) for:
    fewer than four, a duplicate image or ground point, all points (or, with four, three of them) on one line,
    no four points in general position, or points on both sides of the fitted horizon.
    """
    n = len(image)
    if n < 4:
        raise CalibrationError(f"needs at least 4 points, got {n}")
    for what, pts, tol, unit in (("image", image, DUPLICATE_PX, "px"), ("ground", ground, DUPLICATE_M, "m")):
        d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
        i, j = np.nonzero(np.triu(d < tol, k=1))
        if len(i):
            raise CalibrationError(
                f"points {i[0]} and {j[0]} have the same {what} position (closer than {tol:g} {unit})"
            )
        if _all_collinear(pts):
            raise CalibrationError(f"all {what} points lie on one line: a homography needs a spread-out set")
        if n <= MAX_GENERAL_POSITION_CHECK and not _has_general_quad(pts):
            if n == 4:
                a, b, c = next(t for t in itertools.combinations(range(4), 3) if _collinear(*pts[list(t)]))
                raise CalibrationError(f"{what} points {a}, {b} and {c} lie on one line: the 4 points fix no plane")
            raise CalibrationError(f"no 4 {what} points are in general position (no 3 on a line)")
    h = fit_homography(image, ground)
    side = np.sign(horizon_side(h, image))
    if not (side == side[0]).all():
        raise CalibrationError("the fitted plane puts some points beyond the horizon: check the point pairs")


def _collinear(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
    span = max(np.hypot(*(b - a)), np.hypot(*(c - a)), np.hypot(*(c - b)))
    area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    return area2 / span <= COLLINEAR_TOLERANCE * span  # distance to the line through the other two, vs span


def _all_collinear(pts: np.ndarray) -> bool:
    centred = pts - pts.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    return s[1] <= COLLINEAR_TOLERANCE * s[0]


def _has_general_quad(pts: np.ndarray) -> bool:
    for quad in itertools.combinations(range(len(pts)), 4):
        if not any(_collinear(*pts[list(t)]) for t in itertools.combinations(quad, 3)):
            return True
    return False


def calibration_summary(calibration: Calibration) -> str:
    """One line on a calibration's fit, e.g. ``calibration: 6 points, reprojection error rms 0.04 m, max 0.07 m``."""
    residuals = calibration.residuals_m()
    n = len(residuals)
    if n == 4:
        return "calibration: 4 points fit exactly (add a fifth point to measure the reprojection error)"
    rms = float(np.sqrt(np.mean(residuals**2)))
    return f"calibration: {n} points, reprojection error rms {rms:.2f} m, max {residuals.max():.2f} m"


def _metres_per_pixel(calibration: Calibration, xy: np.ndarray) -> np.ndarray:
    """(N,) metres on the ground of a one-pixel step (the longer of a step right and a step down) at image points
    (N, 2); inf where the point or a step from it is beyond the horizon."""
    ground = calibration.to_ground(xy)
    steps = [np.hypot(*(calibration.to_ground(xy + step) - ground).T) for step in ((1.0, 0.0), (0.0, 1.0))]
    return np.nan_to_num(np.maximum(*steps), nan=np.inf)


def calibration_warnings(
    calibration: Calibration | None,
    frame_size: tuple[int, int],
    lines: Sequence[tuple[str, Sequence[tuple[float, float]]]],
    samples_per_px: float = 0.5,
) -> list[str]:
    """One line per place a calibrated camera's speeds are unreliable or missing (empty when none, or when the
    camera has no calibration): a horizon inside the frame, and per count line, the share of it outside the
    calibration points' convex hull (extrapolated speeds), points beyond the horizon (no speed) or where a pixel is
    more than :data:`MAX_METRES_PER_PX` on the ground. frame_size: ``(width, height)`` in pixels; lines: the
    camera file's count lines in order, ``(id, points)`` each. Lines are sampled every ``1 / samples_per_px``
    pixels. (Its caller passes the parts of :class:`app.analytics.zones.CameraZones`, which imports this module.)"""
    if calibration is None:
        return []
    width, height = frame_size
    out = []
    corners = np.array([[0.0, 0.0], [width, 0.0], [0.0, height], [width, height]])
    side = horizon_side(calibration.homography, corners) * calibration.ground_side
    if (side <= 0).any():
        out.append(
            "the calibrated plane's horizon crosses the frame: track points above it have no ground position, so "
            "no speed (check the points if the road goes on above it)"
        )
    hull = shapely.convex_hull(shapely.MultiPoint(calibration.image_points))
    for i, (line_id, points) in enumerate(lines):
        path = shapely.LineString(points)
        n = max(2, int(math.ceil(path.length * samples_per_px)) + 1)
        xy = shapely.get_coordinates(shapely.line_interpolate_point(path, np.linspace(0.0, path.length, n)))
        where = f"lines[{i}] ({line_id})"
        outside = 1.0 - shapely.intersection(path, hull).length / path.length
        if outside > OUTSIDE_SHARE:
            out.append(
                f"{where}: {outside:.0%} of it lies outside the calibrated area (the hull of the calibration "
                "points), so its speeds are extrapolated"
            )
        scale = _metres_per_pixel(calibration, xy)
        if np.isinf(scale).any():
            out.append(
                f"{where}: part of it is on or beyond the calibrated plane's horizon: crossings there get no speed"
            )
        elif scale.max() > MAX_METRES_PER_PX:
            out.append(
                f"{where}: near the horizon, one pixel is {scale.max():.1f} m on the ground there: its speeds "
                f"are unreliable (a line nearer the camera measures better)"
            )
    return out
