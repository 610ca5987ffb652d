"""Zones preview: a camera file's count lines and polygons drawn over a frame, to check them before a run.

Lines carry their id and an arrow per direction with its name on the side a vehicle counted under that name
ends up on (SPEC 6 convention, see :mod:`app.report.drawing`); polygons are filled semi-transparent with their id
and roles. Over a video frame the zones are rescaled from the file's ``frame_size`` to the frame, as ``process``
rescales them; without a frame they are drawn on a blank canvas of ``frame_size``.

Example::

    zones = load_zones("zones/c010.yaml")
    preview_zones(zones, grab_frame("videos/c010_20240506T070000.mp4"), "preview.png")
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from app.analytics.zones import CameraZones
from app.report.drawing import blank_canvas, draw_zones, put_label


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
    draw_zones(image, zones)
    put_label(image, note, (6, image.shape[0] - 6), centered=False)
    if out_png is not None:
        out = Path(out_png)
        out.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(out), image):
            raise OSError(f"{out}: could not write the PNG")
    return image
