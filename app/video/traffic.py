"""Vehicles of the synthetic scene and their motion: Poisson arrivals per lane, then car following.

Each vehicle drives its :class:`~app.video.scene.RoadPath` at its own desired speed, slowed for turns and for
a bus stop, and never closer to a vehicle ahead in its lane than half their lengths plus a gap (a Newell-style
rule: position = min(free motion, leader position - spacing)), so vehicles queue instead of passing through
each other. Motion is simulated on the frame grid, warm-up frames included, one vehicle at a time in arrival
order; a vehicle only reads the positions of vehicles that entered its lane before it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.video.scene import (
    CURB_LANE_EAST,
    CURB_LANE_WEST,
    LANE_ANCHOR_Y,
    REF_H,
    REF_W,
    RoadPath,
    SceneSpec,
    bus_stop_s,
    depth_scale,
    road_paths,
)

CAR, BUS, TRUCK, VAN = 0, 1, 2, 3
BODY_SIZE = {
    # class: ((length lo, hi), (height lo, hi), (width seen end-on lo, hi)) in reference px at depth scale 1
    CAR: ((64.0, 76.0), (37.0, 43.0), (34.0, 38.0)),
    BUS: ((146.0, 160.0), (66.0, 72.0), (46.0, 50.0)),
    TRUCK: ((128.0, 150.0), (64.0, 72.0), (44.0, 48.0)),
    VAN: ((76.0, 86.0), (52.0, 58.0), (38.0, 42.0)),
}
HEAVY_SPEED_SHARE = 0.7
"""Buses and trucks draw their desired speed from the lower 70 % of the speed range."""
GAP_PX = 14.0
"""Bumper-to-bumper gap kept to the vehicle ahead, reference px at depth scale 1."""
TURN_SPEED_PX_S = 60.0
"""Speed cap through a right turn (depth scale 1), so short side-road zones see several frames."""
TURN_SLOWDOWN_PX = 60.0
"""Distance before the turn where the cap starts."""
ACCEL_PX_S2, BRAKE_PX_S2 = 140.0, 220.0
FOLLOW_HORIZON = 6
"""How many earlier vehicles of the lane are checked as possible leaders."""


@dataclass(frozen=True)
class Vehicle:
    """One simulated vehicle. Sizes are image px at depth scale 1, speeds image px/s at depth scale 1 (the
    reference values of :data:`BODY_SIZE` and ``SceneSpec.speed_px_s`` scaled to the frame size).

    index: position in arrival order. cls: class id (car 0, bus 1, truck 2, van 3). path: the
    :class:`RoadPath` name. arrival_frame: frame (negative during warm-up) at which it starts the path.
    stop_frames: frames it stands at the bus stop (0: no stop). look_seed: seed of its colours and details.
    """

    index: int
    cls: int
    path: str
    arrival_frame: int
    speed: float
    stop_frames: int
    length: float
    height: float
    end_width: float
    look_seed: int


@dataclass(frozen=True)
class Motion:
    """Where every vehicle is on the output frames 0..N-1, one row per (vehicle, frame) it is on its path.

    vehicle: (M,) index into the vehicle list. frame: (M,) 0-based frame. anchor: (M, 2) bottom centre x, y in
    image px. heading: (M,) radians, 0 = moving right, pi/2 = moving down. Rows are sorted by vehicle, then
    frame.
    """

    vehicle: np.ndarray
    frame: np.ndarray
    anchor: np.ndarray
    heading: np.ndarray


def sample_vehicles(spec: SceneSpec, rng: np.random.Generator) -> list[Vehicle]:
    """Draw arrivals for every lane over warm-up + clip, and each vehicle's class, route, speed and size."""
    sx, sy = spec.width / REF_W, spec.height / REF_H
    warmup_frames = int(round(spec.warmup_s * spec.fps))
    share = np.asarray(spec.lane_share, np.float64) / sum(spec.lane_share)
    mix = np.asarray(spec.class_mix, np.float64) / sum(spec.class_mix)
    arrivals: list[tuple[float, int]] = []
    for lane in range(len(LANE_ANCHOR_Y)):
        rate_per_s = spec.arrivals_per_min / 60.0 * share[lane]
        t = -spec.warmup_s
        while rate_per_s > 0:
            t += rng.exponential(1.0 / rate_per_s)
            if t >= spec.duration_s:
                break
            arrivals.append((t, lane))
    arrivals.sort()
    vehicles = []
    for index, (t, lane) in enumerate(arrivals):
        cls = int(rng.choice(4, p=mix))
        turns = lane in (CURB_LANE_WEST, CURB_LANE_EAST) and rng.random() < spec.turn_fraction
        path = {
            0: "lane0_north" if turns else "lane0_west",
            1: "lane1_west",
            2: "lane2_east",
            3: "lane3_south" if turns else "lane3_east",
        }[lane]
        stop_p = min(1.0, spec.stop_fraction * (3.0 if cls == BUS else 1.0))
        stops = lane == CURB_LANE_EAST and rng.random() < stop_p
        stop_frames = int(round(rng.uniform(*spec.stop_s) * spec.fps)) if stops else 0
        lo, hi = spec.speed_px_s
        if cls in (BUS, TRUCK):
            hi = lo + HEAVY_SPEED_SHARE * (hi - lo)
        (l_lo, l_hi), (h_lo, h_hi), (w_lo, w_hi) = BODY_SIZE[cls]
        vehicles.append(
            Vehicle(
                index=index,
                cls=cls,
                path=path,
                arrival_frame=max(-warmup_frames, math.ceil(t * spec.fps)),
                speed=rng.uniform(lo, hi) * sx,
                stop_frames=stop_frames,
                length=rng.uniform(l_lo, l_hi) * sx,
                height=rng.uniform(h_lo, h_hi) * sy,
                end_width=rng.uniform(w_lo, w_hi) * sx,
                look_seed=int(rng.integers(2**31)),
            )
        )
    return vehicles


def _drive(
    vehicle: Vehicle, path: RoadPath, limit: np.ndarray, stop_at: float, fps: float, sx: float, sy: float
) -> np.ndarray:
    """Arc length per frame from arrival until the path ends (or the grid does).

    ``limit``: (G,) furthest arc length allowed by leaders on each grid frame, from arrival on.
    ``sx``, ``sy``: image px per reference px."""
    dt = 1.0 / fps
    turn_from = path.branch_s - TURN_SLOWDOWN_PX * sx
    s, v = 0.0, vehicle.speed * float(depth_scale(path.points[0, 1] / sy))
    stop_left = vehicle.stop_frames
    positions = []
    for lim in limit:
        scale = float(depth_scale(np.interp(s, path.s, path.points[:, 1]) / sy))
        cap = vehicle.speed * scale
        if s > turn_from:
            cap = min(cap, TURN_SPEED_PX_S * sx * scale)
        if stop_left and s >= stop_at - 0.5:  # standing: count down, then pull away
            s, v = stop_at, 0.0
            stop_left -= 1
        else:
            if stop_left:
                # Brake so the vehicle can halt at the stop: v^2 <= 2 b d.
                cap = min(cap, math.sqrt(2.0 * BRAKE_PX_S2 * sx * scale * max(stop_at - s, 0.0)))
                lim = min(lim, stop_at)
            v = min(cap, v + ACCEL_PX_S2 * sx * scale * dt)
            s_next = min(s + v * dt, max(s, lim))
            v = (s_next - s) / dt
            s = s_next
        positions.append(s)
        if s >= path.length:
            break
    return np.asarray(positions)


def simulate(spec: SceneSpec, rng: np.random.Generator) -> tuple[list[Vehicle], dict[str, RoadPath], Motion]:
    """Sample the vehicles and drive them; returns the vehicles, the paths and their motion on frames 0..N-1."""
    paths = road_paths(spec)
    vehicles = sample_vehicles(spec, rng)
    sx, sy = spec.width / REF_W, spec.height / REF_H
    first = -int(round(spec.warmup_s * spec.fps))
    grid = spec.frame_count - first  # grid frame g is clip frame g + first
    stop_at = bus_stop_s(spec)
    gap = GAP_PX * sx
    driven: list[tuple[int, np.ndarray]] = []  # (first grid frame, arc length on each frame from there)
    lane_members: dict[int, list[int]] = {}
    for vehicle in vehicles:
        path = paths[vehicle.path]
        lane_scale = float(depth_scale(path.points[0, 1] / sy))
        limit = np.full(grid, np.inf)
        members = lane_members.setdefault(path.lane, [])
        for p in members[-FOLLOW_HORIZON:]:
            leader = vehicles[p]
            g0, s_lead = driven[p]
            shared = math.inf if leader.path == vehicle.path else min(path.branch_s, paths[leader.path].branch_s)
            spacing = 0.5 * (leader.length + vehicle.length) * lane_scale + gap
            # The leader constrains only while its rear is still on the stretch both routes share.
            on_shared = s_lead - 0.5 * leader.length * lane_scale < shared
            seg = slice(g0, g0 + len(s_lead))
            limit[seg] = np.minimum(limit[seg], np.where(on_shared, s_lead - spacing, np.inf))
        g0 = vehicle.arrival_frame - first
        driven.append((g0, _drive(vehicle, path, limit[g0:], stop_at, spec.fps, sx, sy)))
        members.append(vehicle.index)
    rows = []
    for vehicle, (g0, s_path) in zip(vehicles, driven):
        frames = np.arange(g0, g0 + len(s_path)) + first
        on_clip = frames >= 0
        if not on_clip.any():
            continue
        x, y, heading = paths[vehicle.path].at(s_path[on_clip])
        rows.append((np.full(on_clip.sum(), vehicle.index), frames[on_clip], np.stack([x, y], 1), heading))
    if not rows:
        empty = np.zeros(0, np.int64)
        return vehicles, paths, Motion(empty, empty, np.zeros((0, 2)), np.zeros(0))
    return vehicles, paths, Motion(*(np.concatenate(parts) for parts in zip(*rows)))
