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
    pixel = cv2.cvtColor(np.uint8([[[h, s, v]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return int(pixel[0]), int(pixel[1]), int(pixel[2])


def _paint(rng: np.random.Generator) -> Color:
    """A plausible body colour: often white, silver, grey or black, otherwise any hue."""
    if rng.random() < 0.45:
        grey = int(np.clip(rng.choice([245, 200, 150, 90, 35]) + rng.normal(0, 8), 0, 255))
        tint = rng.integers(-6, 7, 3)
        return tuple(int(np.clip(grey + t, 0, 255)) for t in tint)  # type: ignore[return-value]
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
    return tuple(int(c * factor) for c in color)  # type: ignore[return-value]


HEADLIGHT, TAILLIGHT = (200, 240, 255), (30, 30, 210)


def _car_side(c: _Canvas, look: VehicleLook) -> None:
    c.poly([(0, .50), (.05, .42), (.93, .44), (1, .54), (1, .80), (0, .80)], look.body)
    rear_top = .14 if look.variant else .32  # hatchback: the roof runs to the back
    c.poly([(rear_top - .12, .44), (rear_top, 0), (.68, 0), (.84, .44)], look.body)
    c.poly([(rear_top - .06, .42), (rear_top + .03, .08), (.49, .08), (.49, .42)], look.window, solid=False)
    c.poly([(.52, .42), (.52, .08), (.66, .08), (.78, .42)], look.window, solid=False)
    c.rect(.51, .44, .515, .76, _darker(look.body))
    if look.stripe:
        c.rect(0.02, .60, .98, .65, look.accent)
    c.rect(0, .72, 1, .80, (40, 40, 40))
    c.rect(.95, .52, 1, .60, HEADLIGHT)
    c.rect(0, .52, .03, .62, TAILLIGHT)
    c.wheel(.20, .24)
    c.wheel(.80, .24)


def _van_side(c: _Canvas, look: VehicleLook) -> None:
    c.poly([(0, .03), (.02, 0), (.72, 0), (.86, .32), (1, .46), (1, .84), (0, .84)], look.body)
    c.poly([(.62, .08), (.71, .08), (.83, .34), (.62, .36)], look.window, solid=False)
    if look.variant:  # windowed passenger van
        for x in (.06, .24, .42):
            c.rect(x, .08, x + .15, .34, look.window)
    else:
        c.rect(.10, .30, .50, .50, look.accent)  # a company logo panel
    if look.stripe:
        c.rect(0, .62, 1, .68, look.accent)
    c.rect(.58, .38, .585, .80, _darker(look.body))
    c.rect(0, .78, 1, .84, (40, 40, 40))
    c.rect(.96, .50, 1, .58, HEADLIGHT)
    c.rect(0, .50, .025, .62, TAILLIGHT)
    c.wheel(.17, .19)
    c.wheel(.83, .19)


def _truck_side(c: _Canvas, look: VehicleLook) -> None:
    c.rect(0, 0, .74, .80, look.accent, solid=True)  # cargo box
    for x in np.linspace(.06, .68, 6):
        c.rect(x, .04, x + .006, .76, _darker(look.accent, 0.8))
    if look.variant:
        c.rect(.20, .25, .54, .50, look.body)
    c.poly([(.76, .18), (.92, .18), (1, .40), (1, .84), (.76, .84)], look.body)  # cab
    c.poly([(.80, .24), (.91, .24), (.97, .42), (.80, .42)], look.window, solid=False)
    c.rect(.02, .80, .98, .86, (45, 45, 45), solid=True)  # chassis
    c.rect(.97, .56, 1, .64, HEADLIGHT)
    c.rect(0, .62, .02, .72, TAILLIGHT)
    c.wheel(.11, .15)
    c.wheel(.24, .15)
    c.wheel(.87, .15)


def _bus_side(c: _Canvas, look: VehicleLook) -> None:
    c.poly([(0, .04), (.02, 0), (.98, 0), (1, .05), (1, .88), (0, .88)], look.body)
    c.rect(.03, .12, .78, .48, look.window)
    for x in np.linspace(.12, .70, 6):  # window pillars
        c.rect(x, .12, x + .012, .48, look.body)
    c.rect(.80, .10, .89, .84, _darker(look.body, 0.5))  # door
    c.rect(.81, .13, .88, .46, look.window)
    c.rect(.91, .10, 1, .56, look.window)  # windscreen
    c.rect(.88, .02, .99, .08, (40, 170, 240))  # destination sign
    c.rect(0, .56, 1, .64 if look.stripe else .60, look.accent)
    c.rect(.97, .68, 1, .76, HEADLIGHT)
    c.rect(0, .66, .015, .78, TAILLIGHT)
    c.wheel(.16, .15)
    c.wheel(.83, .15)


def _end_view(c: _Canvas, cls: int, look: VehicleLook, front: bool) -> None:
    """A vehicle seen from behind (moving away) or from the front (coming closer)."""
    back_box = cls == TRUCK and not front
    panel = look.accent if back_box else look.body
    c.poly([(.08, .12), (.16, 0), (.84, 0), (.92, .12)], panel)  # roof
    c.rect(0, .12, 1, .86, panel, solid=True)
    if back_box:
        c.rect(.495, .14, .505, .84, _darker(panel))  # cargo doors
    else:
        c.rect(.10, .16, .90, .46 if cls != BUS else .52, look.window)
    light = HEADLIGHT if front else TAILLIGHT
    c.rect(.04, .56, .20, .66, light)
    c.rect(.80, .56, .96, .66, light)
    c.rect(.38, .66, .62, .74, (230, 230, 230))  # number plate
    c.rect(.06, .80, .26, 1, (25, 25, 25), solid=True)
    c.rect(.74, .80, .94, 1, (25, 25, 25), solid=True)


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
