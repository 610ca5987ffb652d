"""The static backdrop of the synthetic scene: textured asphalt, kerbs, lane markings, side roads, a bus stop.

Drawn once per clip on the 640 x 360 reference image (the geometry of :mod:`app.video.scene`) and resized to
the clip's size; per-frame sensor noise is added by the renderer.
"""

from __future__ import annotations

import cv2
import numpy as np

from app.video.scene import (
    BUS_STOP_X,
    LANE_EDGES,
    NORTH_ROAD_X,
    REF_H,
    REF_W,
    ROAD_BOTTOM,
    ROAD_TOP,
    SIDE_ROAD_HALF_W,
    SOUTH_ROAD_X,
    SceneSpec,
)

ASPHALT, GRASS, PAVEMENT = (88, 90, 92), (70, 120, 85), (165, 170, 172)
WHITE, YELLOW = (225, 228, 230), (40, 190, 225)
KERB_W = 10


def _texture(rng: np.random.Generator, shape: tuple[int, int], sigma: float, blur: float) -> np.ndarray:
    """Smooth random grey-level variation, (H, W) float32 with standard deviation about ``sigma``."""
    noise = cv2.GaussianBlur(rng.normal(0.0, 1.0, shape).astype(np.float32), (0, 0), blur)
    return noise * (sigma / max(float(noise.std()), 1e-6))


def _dashes(img: np.ndarray, y: int, color: tuple[int, int, int], dash: int = 24, gap: int = 18) -> None:
    for x in range(4, int(REF_W), dash + gap):
        cv2.rectangle(img, (x, y - 1), (x + dash, y + 1), color, -1)


def road_background(spec: SceneSpec, rng: np.random.Generator) -> np.ndarray:
    """The empty scene, (height, width, 3) uint8 BGR."""
    h, w = int(REF_H), int(REF_W)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = GRASS
    top, bottom = int(ROAD_TOP), int(ROAD_BOTTOM)
    # Pavements along both kerbs, then the carriageway and the two side roads.
    cv2.rectangle(img, (0, top - KERB_W), (w, top), PAVEMENT, -1)
    cv2.rectangle(img, (0, bottom), (w, bottom + KERB_W), PAVEMENT, -1)
    # A row of buildings behind the north pavement, leaving the side road open.
    for x0 in range(0, w, 70):
        if abs(x0 + 30 - NORTH_ROAD_X) < 70:
            continue
        roof = int(rng.integers(20, 60))
        shade = tuple(int(v) for v in rng.integers(90, 200, 3))
        cv2.rectangle(img, (x0 + 4, roof), (x0 + 64, top - KERB_W - 4), shade, -1)
        for wy in range(roof + 8, top - KERB_W - 14, 14):
            for wx in range(x0 + 10, x0 + 58, 14):
                cv2.rectangle(img, (wx, wy), (wx + 7, wy + 7), (70, 60, 50), -1)
    cv2.rectangle(img, (0, top), (w, bottom), ASPHALT, -1)
    half_n, half_s = SIDE_ROAD_HALF_W
    cv2.rectangle(img, (int(NORTH_ROAD_X - half_n), 0), (int(NORTH_ROAD_X + half_n), top), ASPHALT, -1)
    cv2.rectangle(img, (int(SOUTH_ROAD_X - half_s), bottom), (int(SOUTH_ROAD_X + half_s), h), ASPHALT, -1)
    # Markings: edge lines, dashed lane lines, the double yellow median, the bus stop box and its shelter.
    cv2.line(img, (0, top + 3), (w, top + 3), WHITE, 2)
    cv2.line(img, (0, bottom - 3), (w, bottom - 3), WHITE, 2)
    _dashes(img, int(LANE_EDGES[1]), WHITE)
    _dashes(img, int(LANE_EDGES[3]), WHITE)
    median = int(LANE_EDGES[2])
    cv2.line(img, (0, median - 2), (w, median - 2), YELLOW, 2)
    cv2.line(img, (0, median + 2), (w, median + 2), YELLOW, 2)
    x0, x1 = int(BUS_STOP_X - 75), int(BUS_STOP_X + 60)
    cv2.rectangle(img, (x0, int(LANE_EDGES[3]) + 4), (x1, bottom - 6), YELLOW, 1)
    cv2.putText(img, "BUS", (int(BUS_STOP_X - 24), bottom - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.6, YELLOW, 2)
    cv2.rectangle(img, (x0 + 30, bottom + KERB_W + 6), (x1 - 30, bottom + KERB_W + 30), (120, 110, 100), -1)
    cv2.rectangle(img, (x0 + 34, bottom + KERB_W + 9), (x1 - 34, bottom + KERB_W + 26), (190, 180, 150), -1)
    # Surface texture: fine grain everywhere plus broad patches, so the road is not a flat colour.
    grain = _texture(rng, (h, w), 4.0, 0.8) + _texture(rng, (h, w), 6.0, 12.0)
    img = np.clip(img.astype(np.float32) + grain[..., None], 0, 255).astype(np.uint8)
    if (spec.width, spec.height) != (w, h):
        img = cv2.resize(img, (spec.width, spec.height), interpolation=cv2.INTER_AREA)
    return img
