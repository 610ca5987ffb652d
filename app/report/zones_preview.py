"""Zones preview: a camera file's count lines and polygons drawn over a frame, to check them before a run.

Lines carry their id and an arrow per direction with its name on the side a vehicle counted under that name
ends up on (SPEC 6 convention, see :mod:`app.report.drawing`); polygons are filled semi-transparent with their id
and roles. Over a video frame the zones are rescaled from the file's ``frame_size`` to the frame, as ``process``
rescales them; without a frame they are drawn on a blank canvas of ``frame_size``.

A calibrated camera also gets its calibration points (numbered circles, with a cross where the fitted plane puts
their surveyed ground position) and a 10 m grid on the ground, so a wrong calibration shows at a glance: the
grid must lie flat on the road, its squares match lane widths and dash lengths, and every cross sit on its circle.
A calibration spanning more ground than :data:`MAX_GRID_LINES` squares of 10 m gets a coarser grid (100 m, 1 km,
...), as the note under the image says, so the preview stays quick whatever the span.

Example::

    zones = load_zones("zones/c010.yaml")
    preview_zones(zones, grab_frame("videos/c010_20240506T070000.mp4"), "preview.png")
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from app.analytics.calibration import Calibration
from app.analytics.zones import CameraZones
from app.errors import ConfigError
from app.report.drawing import blank_canvas, draw_zones, image_scale, put_label

GRID_M = 10.0
GRID_REACH_M = 150.0
"""The grid covers the ground the image shows, but at most this far beyond the calibration points (towards
the horizon the ground per pixel grows without bound)."""
MAX_GRID_LINES = 200
"""Most grid lines drawn along either axis: the spacing grows tenfold until the ground shown needs no more."""
GRID_BGR = (80, 220, 255)
POINT_BGR = (255, 0, 255)


def _ground_extent(calibration: Calibration, width: int, height: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(low, high) corners (2,) metres of the ground seen in a ``width`` x ``height`` image, or None."""
    u, v = np.meshgrid(np.linspace(0, width, 33), np.linspace(0, height, 19))
    ground = calibration.to_ground(np.c_[u.ravel(), v.ravel()])
    ground = ground[np.isfinite(ground).all(axis=1)]
    if not len(ground):
        return None
    points = np.asarray(calibration.ground_points)
    low = np.maximum(ground.min(axis=0), points.min(axis=0) - GRID_REACH_M)
    high = np.minimum(ground.max(axis=0), points.max(axis=0) + GRID_REACH_M)
    return low, high


def draw_ground_grid(image: np.ndarray, calibration: Calibration, spacing_m: float = GRID_M) -> float:
    """Lines every ``spacing_m`` metres of the ground plane, in place (``calibration`` in the image's pixels), or
    every 10, 100, ... times that where the ground shown would need more than :data:`MAX_GRID_LINES` lines along
    an axis. Returns the spacing drawn, metres."""
    height, width = image.shape[:2]
    extent = _ground_extent(calibration, width, height)
    if extent is None:
        return spacing_m
    low, high = extent
    while float(np.max(high - low)) / spacing_m > MAX_GRID_LINES:
        spacing_m *= 10.0
    thickness = max(1, int(round(image_scale(image))))
    along = np.linspace(0.0, 1.0, 400)
    for axis in (0, 1):
        for value in np.arange(np.ceil(low[axis] / spacing_m), np.floor(high[axis] / spacing_m) + 1) * spacing_m:
            ground = np.empty((len(along), 2))
            ground[:, axis] = value
            ground[:, 1 - axis] = low[1 - axis] + along * (high[1 - axis] - low[1 - axis])
            pixels = calibration.to_image(ground)
            finite = np.isfinite(pixels).all(axis=1)
            # Split the line where it leaves the ground (NaN), so no segment jumps across the horizon.
            for run in np.split(pixels, np.flatnonzero(np.diff(finite.astype(np.int8))) + 1):
                if len(run) > 1 and np.isfinite(run).all():
                    coords = np.round(np.clip(run, -4 * width, 5 * width)).astype(np.int32)
                    cv2.polylines(image, [coords], False, GRID_BGR, thickness + (value == 0), cv2.LINE_8)
    return spacing_m


def draw_calibration_points(image: np.ndarray, calibration: Calibration) -> None:
    """Each calibration point as a numbered circle, with a cross where its ground position projects back."""
    s = image_scale(image)
    back = calibration.to_image(np.asarray(calibration.ground_points))
    for i, (point, projected) in enumerate(zip(calibration.image_points, back)):
        centre = (int(round(point[0])), int(round(point[1])))
        cv2.circle(image, centre, max(4, int(round(6 * s))), POINT_BGR, max(1, int(round(2 * s))), cv2.LINE_AA)
        if np.isfinite(projected).all():
            cv2.drawMarker(
                image,
                (int(round(projected[0])), int(round(projected[1]))),
                POINT_BGR,
                cv2.MARKER_CROSS,
                max(6, int(round(10 * s))),
                max(1, int(round(s))),
                cv2.LINE_AA,
            )
        put_label(image, str(i), (point[0] + 14 * s, point[1] - 14 * s), POINT_BGR)


def preview_zones(zones: CameraZones, frame: np.ndarray | None = None, out_png: str | Path | None = None) -> np.ndarray:
    """Draw ``zones`` over ``frame`` ((H, W, 3) uint8 BGR, or None for a blank canvas of ``zones.frame_size``).

    Returns the drawn (H, W, 3) image; writes it as PNG to ``out_png`` when given.
    """
    if frame is None:
        image = blank_canvas(*zones.frame_size)
        note = f"{zones.camera}: {zones.frame_size[0]}x{zones.frame_size[1]} (no video frame)"
    else:
        image = np.ascontiguousarray(frame[..., :3], np.uint8).copy()
        height, width = image.shape[:2]
        note = f"{zones.camera}: zones {zones.frame_size[0]}x{zones.frame_size[1]} on a {width}x{height} frame"
        zones = zones.rescaled(width, height)
    if zones.calibration is not None:
        spacing = draw_ground_grid(image, zones.calibration)
        draw_calibration_points(image, zones.calibration)
        note += f"; {spacing:g} m ground grid"
    draw_zones(image, zones)
    put_label(image, note, (6, image.shape[0] - 6), centered=False)
    if out_png is not None:
        out = Path(out_png)
        out.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(out), image):
            raise ConfigError(f"--out: {out}: the image could not be written there")
    return image
