"""How synthetic vehicles look: per-class drawings with cv2 primitives, coloured per vehicle.

Each class has its own silhouette so a detector can tell them apart: a car is small with a cabin on a lower
body, a van is a tall box with a sloping nose, a truck is a long cargo box behind a lower cab (three wheels), a
bus is long and tall with a row of windows. Per-vehicle colours, stripes and details let a ReID model tell
identities apart. Sprites are drawn at twice their largest on-screen size and shrunk per frame, which gives
anti-aliased edges.

A sprite is a ``(bgr, alpha)`` pair: (h, w, 3) uint8 and (h, w) uint8 coverage (255 = opaque). Its drawn
pixels touch all four borders, so the sprite's rectangle is the vehicle's tight bounding box.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from app.video.traffic import BUS, CAR, TRUCK, VAN, Vehicle

SUPERSAMPLE = 2.5
"""Sprites are drawn this many times larger than their depth-scale-1 size (the nearest vehicles reach 1.2)."""

Color = tuple[int, int, int]
Sprite = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class VehicleLook:
    """Colours (BGR) and details of one vehicle. accent: stripe, cargo box or livery colour."""

    body: Color
    accent: Color
    window: Color
    stripe: bool
    variant: int
    """Class-specific shape variant: car 0 saloon / 1 hatchback, van 0 panel / 1 windowed, bus/truck: logo."""


def _hsv(h: float, s: float, v: float) -> Color:
    pixel = cv2.cvtColor(np.array([[[h, s, v]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return int(pixel[0]), int(pixel[1]), int(pixel[2])


def _paint(rng: np.random.Generator) -> Color:
    """A plausible body colour: often white, silver, grey or black, otherwise any hue."""
    if rng.random() < 0.45:
        grey = int(np.clip(rng.choice([245, 200, 150, 90, 35]) + rng.normal(0, 8), 0, 255))
        b, g, r = (int(np.clip(grey + t, 0, 255)) for t in rng.integers(-6, 7, 3))
        return b, g, r
    return _hsv(rng.uniform(0, 180), rng.uniform(110, 255), rng.uniform(90, 235))


def random_look(seed: int) -> VehicleLook:
    rng = np.random.default_rng(seed)
    body = _paint(rng)
    accent = _paint(rng)
    window = _hsv(rng.uniform(95, 115), rng.uniform(40, 110), rng.uniform(45, 95))
    return VehicleLook(body, accent, window, bool(rng.random() < 0.4), int(rng.integers(2)))


class _Canvas:
    """An image and its coverage mask, drawn together, in fractions of the sprite's width and height."""

    def __init__(self, width: float, height: float) -> None:
        self.w, self.h = max(4, int(round(width))), max(4, int(round(height)))
        self.bgr = np.zeros((self.h, self.w, 3), np.uint8)
        self.alpha = np.zeros((self.h, self.w), np.uint8)

    def _px(self, points: list[tuple[float, float]]) -> np.ndarray:
        scale = np.array([self.w - 1, self.h - 1], np.float64)
        return np.round(np.asarray(points, np.float64) * scale * 16).astype(np.int32)  # 4 fractional bits

    def poly(self, points: list[tuple[float, float]], color: Color, solid: bool = True) -> None:
        pts = [self._px(points)]
        cv2.fillPoly(self.bgr, pts, color, cv2.LINE_AA, shift=4)
        if solid:
            cv2.fillPoly(self.alpha, pts, 255, cv2.LINE_AA, shift=4)

    def rect(self, x0: float, y0: float, x1: float, y1: float, color: Color, solid: bool = False) -> None:
        self.poly([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], color, solid)

    def wheel(self, cx: float, radius_h: float) -> None:
        """A tyre with a hub whose bottom touches the sprite's bottom row; radius as a fraction of height."""
        r = radius_h * (self.h - 1)
        center = (int(round(cx * (self.w - 1) * 16)), int(round((self.h - 1 - r) * 16)))
        for img, color, rr in ((self.bgr, (25, 25, 25), r), (self.alpha, 255, r), (self.bgr, (150, 150, 150), r * 0.5)):
            cv2.circle(img, center, int(round(rr * 16)), color, -1, cv2.LINE_AA, shift=4)

    def sprite(self) -> Sprite:
        return self.bgr, self.alpha


def _darker(color: Color, factor: float = 0.6) -> Color:
    b, g, r = color
    return int(b * factor), int(g * factor), int(r * factor)


HEADLIGHT, TAILLIGHT = (200, 240, 255), (30, 30, 210)


def _car_side(c: _Canvas, look: VehicleLook) -> None:
    c.poly([(0, 0.50), (0.05, 0.42), (0.93, 0.44), (1, 0.54), (1, 0.80), (0, 0.80)], look.body)
    rear_top = 0.14 if look.variant else 0.32  # hatchback: the roof runs to the back
    c.poly([(rear_top - 0.12, 0.44), (rear_top, 0), (0.68, 0), (0.84, 0.44)], look.body)
    c.poly([(rear_top - 0.06, 0.42), (rear_top + 0.03, 0.08), (0.49, 0.08), (0.49, 0.42)], look.window, solid=False)
    c.poly([(0.52, 0.42), (0.52, 0.08), (0.66, 0.08), (0.78, 0.42)], look.window, solid=False)
    c.rect(0.51, 0.44, 0.515, 0.76, _darker(look.body))
    if look.stripe:
        c.rect(0.02, 0.60, 0.98, 0.65, look.accent)
    c.rect(0, 0.72, 1, 0.80, (40, 40, 40))
    c.rect(0.95, 0.52, 1, 0.60, HEADLIGHT)
    c.rect(0, 0.52, 0.03, 0.62, TAILLIGHT)
    c.wheel(0.20, 0.24)
    c.wheel(0.80, 0.24)


def _van_side(c: _Canvas, look: VehicleLook) -> None:
    c.poly([(0, 0.03), (0.02, 0), (0.72, 0), (0.86, 0.32), (1, 0.46), (1, 0.84), (0, 0.84)], look.body)
    c.poly([(0.62, 0.08), (0.71, 0.08), (0.83, 0.34), (0.62, 0.36)], look.window, solid=False)
    if look.variant:  # windowed passenger van
        for x in (0.06, 0.24, 0.42):
            c.rect(x, 0.08, x + 0.15, 0.34, look.window)
    else:
        c.rect(0.10, 0.30, 0.50, 0.50, look.accent)  # a company logo panel
    if look.stripe:
        c.rect(0, 0.62, 1, 0.68, look.accent)
    c.rect(0.58, 0.38, 0.585, 0.80, _darker(look.body))
    c.rect(0, 0.78, 1, 0.84, (40, 40, 40))
    c.rect(0.96, 0.50, 1, 0.58, HEADLIGHT)
    c.rect(0, 0.50, 0.025, 0.62, TAILLIGHT)
    c.wheel(0.17, 0.19)
    c.wheel(0.83, 0.19)


def _truck_side(c: _Canvas, look: VehicleLook) -> None:
    c.rect(0, 0, 0.74, 0.80, look.accent, solid=True)  # cargo box
    for x in np.linspace(0.06, 0.68, 6):
        c.rect(x, 0.04, x + 0.006, 0.76, _darker(look.accent, 0.8))
    if look.variant:
        c.rect(0.20, 0.25, 0.54, 0.50, look.body)
    c.poly([(0.76, 0.18), (0.92, 0.18), (1, 0.40), (1, 0.84), (0.76, 0.84)], look.body)  # cab
    c.poly([(0.80, 0.24), (0.91, 0.24), (0.97, 0.42), (0.80, 0.42)], look.window, solid=False)
    c.rect(0.02, 0.80, 0.98, 0.86, (45, 45, 45), solid=True)  # chassis
    c.rect(0.97, 0.56, 1, 0.64, HEADLIGHT)
    c.rect(0, 0.62, 0.02, 0.72, TAILLIGHT)
    c.wheel(0.11, 0.15)
    c.wheel(0.24, 0.15)
    c.wheel(0.87, 0.15)


def _bus_side(c: _Canvas, look: VehicleLook) -> None:
    c.poly([(0, 0.04), (0.02, 0), (0.98, 0), (1, 0.05), (1, 0.88), (0, 0.88)], look.body)
    c.rect(0.03, 0.12, 0.78, 0.48, look.window)
    for x in np.linspace(0.12, 0.70, 6):  # window pillars
        c.rect(x, 0.12, x + 0.012, 0.48, look.body)
    c.rect(0.80, 0.10, 0.89, 0.84, _darker(look.body, 0.5))  # door
    c.rect(0.81, 0.13, 0.88, 0.46, look.window)
    c.rect(0.91, 0.10, 1, 0.56, look.window)  # windscreen
    c.rect(0.88, 0.02, 0.99, 0.08, (40, 170, 240))  # destination sign
    c.rect(0, 0.56, 1, 0.64 if look.stripe else 0.60, look.accent)
    c.rect(0.97, 0.68, 1, 0.76, HEADLIGHT)
    c.rect(0, 0.66, 0.015, 0.78, TAILLIGHT)
    c.wheel(0.16, 0.15)
    c.wheel(0.83, 0.15)


def _end_view(c: _Canvas, cls: int, look: VehicleLook, front: bool) -> None:
    """A vehicle seen from behind (moving away) or from the front (coming closer)."""
    back_box = cls == TRUCK and not front
    panel = look.accent if back_box else look.body
    c.poly([(0.08, 0.12), (0.16, 0), (0.84, 0), (0.92, 0.12)], panel)  # roof
    c.rect(0, 0.12, 1, 0.86, panel, solid=True)
    if back_box:
        c.rect(0.495, 0.14, 0.505, 0.84, _darker(panel))  # cargo doors
    else:
        c.rect(0.10, 0.16, 0.90, 0.46 if cls != BUS else 0.52, look.window)
    light = HEADLIGHT if front else TAILLIGHT
    c.rect(0.04, 0.56, 0.20, 0.66, light)
    c.rect(0.80, 0.56, 0.96, 0.66, light)
    c.rect(0.38, 0.66, 0.62, 0.74, (230, 230, 230))  # number plate
    c.rect(0.06, 0.80, 0.26, 1, (25, 25, 25), solid=True)
    c.rect(0.74, 0.80, 0.94, 1, (25, 25, 25), solid=True)


_SIDE = {CAR: _car_side, VAN: _van_side, TRUCK: _truck_side, BUS: _bus_side}


@dataclass(frozen=True)
class VehicleSprites:
    """The four views of one vehicle: side facing right and left, rear and front (see module docstring)."""

    right: Sprite
    left: Sprite
    rear: Sprite
    front: Sprite

    def view(self, heading: float) -> Sprite:
        """The sprite for a direction of travel (radians, image axes): side views when mostly horizontal."""
        dx, dy = np.cos(heading), np.sin(heading)
        if abs(dx) >= abs(dy):
            return self.right if dx > 0 else self.left
        return self.front if dy > 0 else self.rear


def vehicle_sprites(vehicle: Vehicle) -> VehicleSprites:
    look = random_look(vehicle.look_seed)
    side = _Canvas(vehicle.length * SUPERSAMPLE, vehicle.height * SUPERSAMPLE)
    _SIDE[vehicle.cls](side, look)
    views = []
    for front in (False, True):
        end = _Canvas(vehicle.end_width * SUPERSAMPLE, vehicle.height * SUPERSAMPLE)
        _end_view(end, vehicle.cls, look, front)
        views.append(end.sprite())
    right = side.sprite()
    left = (right[0][:, ::-1].copy(), right[1][:, ::-1].copy())
    return VehicleSprites(right, left, views[0], views[1])
