"""Trajectories over a frame of the camera: each track's anchor path, coloured by class, on top of the zones."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np

from app.analytics.points import anchor_points
from app.analytics.zones import CameraZones
from app.report.colors import class_bgr
from app.report.drawing import WHITE, draw_panel, draw_zones, image_scale, panel_size, quietest_corner
from app.report.table import CLASS_COLUMNS


def trajectories_image(
    backdrop: np.ndarray,
    points: Sequence[Mapping[str, Any]],
    video_sizes: Mapping[int, tuple[int, int]],
    zones: CameraZones | None = None,
    anchor: str = "bottom_center",
) -> np.ndarray:
    """A copy of ``backdrop`` (H, W, 3 BGR) with the zones and one polyline per track.

    points: :func:`app.store.report_queries.trajectories` rows (boxes in their video's pixels). video_sizes:
    ``{video_id: (width, height)}`` to rescale boxes of videos whose size differs from the backdrop (unknown:
    no rescaling). zones: in the backdrop's pixels, or None. A legend gives the tracks drawn per class, in the corner
    the paths cross least.
    """
    image = backdrop.copy()
    height, width = image.shape[:2]
    if zones is not None:
        draw_zones(image, zones, alpha=0.2)
    if points:
        video = np.array([p["video_id"] for p in points], np.int64)
        track = np.array([p["track_id"] for p in points], np.int64)
        xyxy = np.array([[p["x1"], p["y1"], p["x2"], p["y2"]] for p in points], np.float64)
        xy = anchor_points(xyxy, anchor)
        for vid, (vw, vh) in video_sizes.items():
            if vw and vh and (vw, vh) != (width, height):
                xy[video == vid] *= (width / vw, height / vh)
        starts = np.flatnonzero(np.r_[True, (video[1:] != video[:-1]) | (track[1:] != track[:-1])])
        ends = np.r_[starts[1:], len(points)]
    else:
        starts = ends = np.zeros(0, np.int64)
    thickness = max(1, int(round(1.2 * image_scale(image))))
    drawn = dict.fromkeys(CLASS_COLUMNS, 0)
    for a, b in zip(starts.tolist(), ends.tolist()):
        name = points[a]["class"] if points[a]["class"] in CLASS_COLUMNS else "unknown"
        drawn[name] += 1
        path = np.round(xy[a:b]).astype(np.int32)
        cv2.polylines(image, [path], False, class_bgr(name), thickness, cv2.LINE_AA)
        cv2.circle(image, tuple(int(v) for v in path[-1]), thickness + 1, class_bgr(name), -1, cv2.LINE_AA)
    legend = [(f"{name}: {n} tracks", class_bgr(name)) for name, n in drawn.items() if n] or [("no tracks", WHITE)]
    texts = [text for text, _ in legend]
    corner = quietest_corner(image.shape, panel_size(image, texts), xy if points else np.zeros((0, 2)))
    draw_panel(image, texts, [color for _, color in legend], corner)
    return image
