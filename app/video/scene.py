"""The synthetic road scene: its parameters, its geometry, and its zones file.

The scene is a four-lane road across the image seen from an elevated camera, so nearer lanes sit lower in the
image and vehicles there look bigger::

    y=0    ........|N|.........................................   north side road (right turns out of lane 0)
           ........|N|.........................................
    y=112  ==================================================   kerb
           <- lane 0  westbound (curb lane, anchors at y=150)
           <- lane 1  westbound                        (y=192)
           ==================================================   double yellow median
           -> lane 2  eastbound                        (y=234)
           -> lane 3  eastbound curb lane, bus stop     (y=278)
    y=282  ==================================================   kerb
           ........................................|S|.......  south side road (right turns out of lane 3)

Right-hand traffic: westbound vehicles turn right, up into the north road at x=150; eastbound vehicles turn
right, down into the south road at x=495; some eastbound curb-lane vehicles stop at the bus stop (x=250).

All geometry is defined on a 640 x 360 reference image and scaled to ``SceneSpec.width x height``.

Ground plane. The rendering is a pinhole view of a flat road: apparent sizes and speeds scale with
:func:`depth_scale`, which is linear in the image row, as ``1 / distance`` is for a plane seen by a camera without
roll. So a reference pixel at row ``y`` spans ``1 / (PX_PER_M * depth_scale(y))`` metres across the image, and
the row lies ``FOCAL_PX / (PX_PER_M * depth_scale(y))`` metres from the camera (:func:`ground_from_image`). A
vehicle's desired speed ``v`` px/s is then ``v / PX_PER_M`` m/s in every lane (80-240 px/s: 18-54 km/h), a car
is 4.0-4.75 m long and the lanes 2.8 m (near) to 5.3 m (far) wide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

REF_W, REF_H = 640.0, 360.0

ROAD_TOP, ROAD_BOTTOM = 112.0, 282.0
LANE_EDGES = (112.0, 154.0, 196.0, 238.0, 282.0)
"""Reference y of the lane boundaries, far (top) to near (bottom)."""
LANE_ANCHOR_Y = (150.0, 192.0, 234.0, 278.0)
"""Reference y where the wheels of a vehicle in each lane touch the road (the bottom of its box)."""
LANE_DIRECTION = (-1, -1, 1, 1)
"""+1 eastbound (moving right), -1 westbound (moving left)."""
NORTH_ROAD_X, NORTH_TURN_R = 150.0, 24.0
SOUTH_ROAD_X, SOUTH_TURN_R = 495.0, 28.0
SIDE_ROAD_HALF_W = (30.0, 40.0)
"""Half widths of the north and south side roads."""
BUS_STOP_X = 250.0
"""Reference x of the anchor of a vehicle stopped at the bus stop (lane 3)."""
OFFSCREEN_PX = 260.0
"""Paths start and end this far outside the image, so queued vehicles wait unseen and leave completely."""

CURB_LANE_WEST, CURB_LANE_EAST = 0, 3
PX_PER_M = 16.0
"""Reference pixels per metre across the image at depth scale 1 (lane 3)."""
FOCAL_PX = 440.0
"""Focal length of the scene's camera in reference pixels: with :data:`PX_PER_M` it sets the distances along
the view, so lane 3 is 27.5 m from the camera and lane 0 38.0 m."""
CALIBRATION_REF_POINTS = ((80.0, 112.0), (560.0, 112.0), (80.0, 282.0), (560.0, 282.0), (320.0, 196.0), (200.0, 238.0))
"""Reference pixels of the camera file's calibration points: kerb ends, the median and a lane line."""


def depth_scale(y_ref: np.ndarray | float) -> np.ndarray | float:
    """Apparent size of a vehicle whose anchor is at reference ``y_ref``, relative to the near lane (1.0).

    A linear perspective: 0.4 at the top edge, 1.0 on lane 3, about 1.18 at the bottom edge.
    """
    return 0.4 + 0.6 * np.asarray(y_ref, np.float64) / LANE_ANCHOR_Y[3]


@dataclass(frozen=True)
class SceneSpec:
    """Parameters of one synthetic clip. Lengths are reference pixels (640 x 360 image), times seconds.

    width, height: output frame size in pixels (geometry and vehicles scale with it).
    fps, duration_s: frame rate and length; the clip has ``round(duration_s * fps)`` frames.
    seed: everything random (arrivals, vehicles, looks, texture, noise) derives from it.
    arrivals_per_min: mean vehicles entering per minute, all four lanes together (Poisson arrivals).
    lane_share: share of the arrivals entering each lane, far to near: lanes 0 and 1 westbound, 2 and 3
        eastbound (a zero closes a lane).
    class_mix: probabilities of car, bus, truck, van (class ids 0-3).
    speed_px_s: range of desired speeds at depth scale 1 (lane 3); far lanes look proportionally slower.
        240 px/s at 10 fps is 24 px per frame.
    turn_fraction: share of curb-lane vehicles (lanes 0 and 3) that turn right into a side road.
    stop_fraction: share of lane-3 vehicles that stop at the bus stop (buses: three times as likely).
    stop_s: range of the time a stopping vehicle stands at the bus stop.
    warmup_s: traffic simulated before frame 0, so the road is busy from the first frame.
    noise_sigma: standard deviation of the per-frame sensor noise, in grey levels.
    """

    width: int = 640
    height: int = 360
    fps: float = 10.0
    duration_s: float = 60.0
    seed: int = 0
    arrivals_per_min: float = 60.0
    lane_share: tuple[float, float, float, float] = (0.25, 0.25, 0.25, 0.25)
    class_mix: tuple[float, float, float, float] = (0.62, 0.08, 0.12, 0.18)
    speed_px_s: tuple[float, float] = (80.0, 240.0)
    turn_fraction: float = 0.3
    stop_fraction: float = 0.3
    stop_s: tuple[float, float] = (3.0, 8.0)
    warmup_s: float = 8.0
    noise_sigma: float = 3.0

    def __post_init__(self) -> None:
        problems = []
        if self.width < 64 or self.height < 36:
            problems.append(f"frame {self.width}x{self.height} is too small")
        if not self.fps > 0 or not self.duration_s > 0:
            problems.append("fps and duration_s must be > 0")
        if self.arrivals_per_min < 0 or self.warmup_s < 0 or self.noise_sigma < 0:
            problems.append("arrivals_per_min, warmup_s and noise_sigma must be >= 0")
        if len(self.lane_share) != 4 or min(self.lane_share) < 0 or not sum(self.lane_share) > 0:
            problems.append("lane_share needs 4 non-negative weights (lanes 0-3) with a positive sum")
        if len(self.class_mix) != 4 or min(self.class_mix) < 0 or not sum(self.class_mix) > 0:
            problems.append("class_mix needs 4 non-negative weights (car, bus, truck, van) with a positive sum")
        if not 0 < self.speed_px_s[0] <= self.speed_px_s[1]:
            problems.append("speed_px_s must be (low, high) with 0 < low <= high")
        if not (0 <= self.turn_fraction <= 1 and 0 <= self.stop_fraction <= 1):
            problems.append("turn_fraction and stop_fraction must be in [0, 1]")
        if not 0 <= self.stop_s[0] <= self.stop_s[1]:
            problems.append("stop_s must be (low, high) with 0 <= low <= high")
        if problems:
            raise ValueError("SceneSpec: " + "; ".join(problems))

    @property
    def frame_count(self) -> int:
        return int(round(self.duration_s * self.fps))


@dataclass(frozen=True)
class RoadPath:
    """A route through the scene, densely sampled, in image pixels.

    points: (P, 2) anchor positions x, y. s: (P,) arc length from the start. heading: (P,) direction of travel
    in radians (image axes, y down: 0 = moving right, pi/2 = moving down). branch_s: arc length where the path
    leaves its lane (inf for a straight path). lane: the lane it starts in. exit: 'east', 'west', 'north' or
    'south'.
    """

    name: str
    points: np.ndarray
    s: np.ndarray
    heading: np.ndarray
    branch_s: float
    lane: int
    exit: str

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Anchor x, y and heading at arc lengths ``s`` (any shape)."""
        return (
            np.interp(s, self.s, self.points[:, 0]),
            np.interp(s, self.s, self.points[:, 1]),
            np.interp(s, self.s, self.heading),
        )


def _build_path(
    name: str, lane: int, exit: str, pieces: list[np.ndarray], branch_index: int | None, sx: float, sy: float
) -> RoadPath:
    """Join reference-coordinate polyline pieces, scale them to the image and measure arc length."""
    points = np.concatenate(pieces) * (sx, sy)
    seg = np.hypot(*np.diff(points, axis=0).T)
    s_all = np.concatenate([[0.0], np.cumsum(seg)])
    branch_s = math.inf if branch_index is None else float(s_all[branch_index])
    keep = np.concatenate([[True], seg > 1e-6])  # drop repeated joints between pieces: they have no heading
    points, s = points[keep], s_all[keep]
    steps = np.diff(points, axis=0)
    heading = np.unwrap(np.arctan2(steps[:, 1], steps[:, 0]))
    heading = np.concatenate([heading, heading[-1:]])
    return RoadPath(name, points, s, heading, branch_s, lane, exit)


def _line(p0: tuple[float, float], p1: tuple[float, float], step: float = 4.0) -> np.ndarray:
    n = max(2, int(math.hypot(p1[0] - p0[0], p1[1] - p0[1]) / step) + 1)
    return np.linspace(p0, p1, n)


def _arc(center: tuple[float, float], r: float, phi0: float, phi1: float, n: int = 24) -> np.ndarray:
    phi = np.linspace(phi0, phi1, n)
    return np.stack([center[0] + r * np.cos(phi), center[1] + r * np.sin(phi)], axis=1)


def road_paths(spec: SceneSpec) -> dict[str, RoadPath]:
    """The six routes: straight through each lane, plus a right turn out of each curb lane."""
    sx, sy = spec.width / REF_W, spec.height / REF_H
    west, east = -OFFSCREEN_PX, REF_W + OFFSCREEN_PX
    y0, y1, y2, y3 = LANE_ANCHOR_Y
    paths = [
        _build_path("lane0_west", 0, "west", [_line((east, y0), (west, y0))], None, sx, sy),
        _build_path("lane1_west", 1, "west", [_line((east, y1), (west, y1))], None, sx, sy),
        _build_path("lane2_east", 2, "east", [_line((west, y2), (east, y2))], None, sx, sy),
        _build_path("lane3_east", 3, "east", [_line((west, y3), (east, y3))], None, sx, sy),
    ]
    # Westbound right turn: leave lane 0 with a quarter circle up into the north road.
    r = NORTH_TURN_R
    into_arc = _line((east, y0), (NORTH_ROAD_X + r, y0))
    paths.append(
        _build_path(
            "lane0_north",
            0,
            "north",
            [
                into_arc,
                _arc((NORTH_ROAD_X + r, y0 - r), r, math.pi / 2, math.pi),
                _line((NORTH_ROAD_X, y0 - r), (NORTH_ROAD_X, -30.0)),
            ],
            len(into_arc) - 1,
            sx,
            sy,
        )
    )
    # Eastbound right turn: leave lane 3 with a quarter circle down into the south road.
    r = SOUTH_TURN_R
    into_arc = _line((west, y3), (SOUTH_ROAD_X - r, y3))
    paths.append(
        _build_path(
            "lane3_south",
            3,
            "south",
            [
                into_arc,
                _arc((SOUTH_ROAD_X - r, y3 + r), r, -math.pi / 2, 0.0),
                _line((SOUTH_ROAD_X, y3 + r), (SOUTH_ROAD_X, REF_H + 110.0)),
            ],
            len(into_arc) - 1,
            sx,
            sy,
        )
    )
    return {p.name: p for p in paths}


def bus_stop_s(spec: SceneSpec) -> float:
    """Arc length along the lane-3 paths where a stopping vehicle's anchor stands."""
    return (BUS_STOP_X + OFFSCREEN_PX) * spec.width / REF_W


def ground_from_image(spec: SceneSpec, xy: np.ndarray) -> np.ndarray:
    """The scene's exact ground plane: image pixels (N, 2) of a ``spec`` frame -> metres (N, 2).

    x: metres to the right of the image's centre column; y: metres from the camera along the view (see the
    module docstring).
    """
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    xr, yr = xy[:, 0] * REF_W / spec.width, xy[:, 1] * REF_H / spec.height
    scale = PX_PER_M * depth_scale(yr)
    return np.stack([(xr - REF_W / 2) / scale, FOCAL_PX / scale], axis=1)


def zones_config(spec: SceneSpec, camera: str) -> dict:
    """The camera file (SPEC section 6 format) for the scene, in image pixels, calibrated from
    :func:`ground_from_image` at :data:`CALIBRATION_REF_POINTS` (ground rounded to centimetres, as a survey is).

    Direction names follow the SPEC rule: the first name is a crossing from the line's left side to its right
    side, "left" as seen on the image walking from the first point to the last. ``count_line`` is drawn from
    the bottom up, so its left is the image's left and moving right (eastbound) is the first name; the exit
    lines are drawn left to right, so their left is the upper side and moving down (southbound) comes first.
    """
    sx, sy = spec.width / REF_W, spec.height / REF_H
    right, bottom = REF_W - 1.0, REF_H - 1.0  # keep every point on a pixel of the image

    def pts(*ref: tuple[float, float]) -> list[list[float]]:
        return [[round(x * sx, 1), round(y * sy, 1)] for x, y in ref]

    def rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
        return pts((x0, y0), (x1, y0), (x1, y1), (x0, y1))

    return {
        "camera": camera,
        "frame_size": [spec.width, spec.height],
        "anchor": "bottom_center",
        "lines": [
            {
                "id": "count_line",
                "points": pts((320.0, 300.0), (320.0, 100.0)),
                "directions": ["eastbound", "westbound"],
            },
            {
                "id": "north_exit",
                "points": pts((112.0, 70.0), (188.0, 70.0)),
                "directions": ["southbound", "northbound"],
            },
            {
                "id": "south_exit",
                "points": pts((447.0, 330.0), (543.0, 330.0)),
                "directions": ["southbound", "northbound"],
            },
        ],
        "polygons": [
            {"id": "bus_stop", "points": rect(170.0, 258.0, 310.0, 292.0), "roles": ["dwell"]},
            {"id": "west_end", "points": rect(0.0, ROAD_TOP, 50.0, ROAD_BOTTOM), "roles": ["origin", "destination"]},
            {
                "id": "east_end",
                "points": rect(right - 50.0, ROAD_TOP, right, ROAD_BOTTOM),
                "roles": ["origin", "destination"],
            },
            {"id": "north_road", "points": rect(115.0, 0.0, 185.0, 50.0), "roles": ["destination"]},
            {"id": "south_road", "points": rect(450.0, 318.0, 540.0, bottom), "roles": ["destination"]},
        ],
        "calibration": {
            "points": [
                {"image": image, "ground": [round(float(v), 2) for v in ground_from_image(spec, np.array(image))[0]]}
                for image in pts(*CALIBRATION_REF_POINTS)
            ]
        },
    }
