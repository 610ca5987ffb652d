"""The one typed configuration object, built once from the job file and the command line.

Stages receive the section they need (``TrackerConfig`` for the tracker, ...) and never read files or the
environment themselves. :func:`load_job` is the only reader of job files; every problem it finds is a
:class:`~app.errors.ConfigError` of one line naming the file, the field and what was wrong. The command line
hands it the same shape, typed (:data:`Settings`: Path, float, None for the native sampling rate), which one
function applies after the job file's tables, so an option and a job-file key are one setting with one rule.
Text becomes a value only where it enters: the job file here (``"native"``, :data:`NONE_SPELLINGS`), options in
:mod:`app.cli_common`.

A setting is one field: its type, default and rule live together, ``field(default=..., metadata={"check": rule})``
where ``rule(value)`` returns None or what is wrong (``"must be > 0"``). ``metadata={"rows": False}`` marks a
setting that never changes a video's rows (a device, a batch size, a setting nothing reads): it is left out of
the hashes that decide re-detection (:meth:`JobConfig.tracking_hash`) and re-analysis
(:meth:`AnalyticsConfig.rows_hash`). A section is a field of :class:`JobConfig`
with ``metadata={"section": "<name in the job file>"}``; ``[output]`` keys are JobConfig's own fields with
``metadata={"output": "<key>"}``. The settings of the commands around the job (the page, the training
commands) are dataclasses here too, built from their options. This module imports nothing of the project but its
errors.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import secrets
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from app.errors import ConfigError


def _positive(v: float) -> str | None:
    return None if 0 < v < math.inf else "must be > 0" if not v > 0 else "must be finite"


def _positive_or_none(v: float | None) -> str | None:
    return None if v is None else _positive(v)


def _non_negative(v: float) -> str | None:
    return None if 0 <= v < math.inf else "must be >= 0" if not v >= 0 else "must be finite"


def _at_most(limit: float, unit: str, base: Callable[[float], str | None] = _positive) -> Callable[[float], str | None]:
    """``base`` (> 0) and at most ``limit`` (a bound past which no track could ever be confirmed)."""
    return lambda v: base(v) or (None if v is None or v <= limit else f"must be at most {limit:g} {unit}")


MAX_CONFIRM_HITS = 1000
"""The most hits ``n_init`` may ask for before a track is confirmed (over a minute of frames at 15 fps)."""
MAX_CONFIRM_S = 60.0
"""The most seconds of hits ``confirm_s`` may ask for: a vehicle seldom stays longer in view while moving."""


def _unit(v: float) -> str | None:
    return None if 0.0 <= v <= 1.0 else "must be between 0 and 1"


def _open_unit(v: float) -> str | None:
    return None if 0 < v < 1 else "must be between 0 and 1 (exclusive)"


def _one_of(*allowed: str) -> Callable[[str], str | None]:
    return lambda v: None if v in allowed else f"must be one of {', '.join(allowed)}"


def _regex(v: str) -> str | None:
    try:
        pattern = re.compile(v)
    except re.error as exc:
        return f"is not a valid regular expression ({exc})"
    return (
        None
        if "camera" in pattern.groupindex or "start" in pattern.groupindex
        else ("needs a named group (?P<camera>...) or (?P<start>...)")
    )


def _reid(v: str) -> str | None:
    return (
        None
        if v in ("none", "cnn", "resnet36") or v.startswith("onnx:")
        else ("must be none, cnn, resnet36 or onnx:PATH")
    )


CAMERA_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")
"""Camera ids name files (``zones/<camera>.yaml``): no separators, no leading dot."""


def camera_id_problem(v: str) -> str | None:
    """Why ``v`` cannot be a camera id, or None."""
    return (
        None
        if CAMERA_ID.fullmatch(v)
        else ("is not a valid camera id (letters, digits, '_', '-', '.'; not starting with '.', '-' or '_')")
    )


def _patterns(v: tuple[str, ...]) -> str | None:
    if not v:
        return "must list at least one pattern"
    if not all(v):
        return "must not hold an empty pattern"
    if any(p.startswith(("/", "~")) or "\0" in p for p in v):
        return "must hold file-name patterns relative to the input folders (like *.mp4), not absolute paths"
    if any(".." in re.split(r"[/\\]", p) for p in v):
        return "must match files inside the input folders (no '..' in a pattern)"
    return None


def _start_format(v: str) -> str | None:
    if "%" not in v:
        return "must hold strptime directives such as %Y%m%dT%H%M%S"
    try:
        datetime.strptime(datetime(2024, 3, 5, 6, 45, 30, tzinfo=UTC).strftime(v), v)
    except ValueError as exc:
        return f"is not a strptime format ({exc})"
    return None


MIN_SAMPLE_FPS = 0.001
"""One frame every 1000 s: below this, a sampled clip has no frames to track."""

MAX_FPS = 1000.0
"""Frame rates above this (and sampling rates) are not plausible for a road camera."""


def _sample_fps(v: float | None) -> str | None:
    if v is None:
        return None
    return _positive(v) or (
        None
        if MIN_SAMPLE_FPS <= v <= MAX_FPS
        else (f"must be between {MIN_SAMPLE_FPS} and {MAX_FPS:g} frames per second")
    )


def img_size_problem(v: int | None) -> str | None:
    """What is wrong with a letterbox size, or None: the one check of the job file, ``detector train`` and
    ``detector export-onnx``."""
    if v is None or (v >= 32 and v % 32 == 0):
        return None
    return "must be a positive multiple of 32 (the network's largest stride)"


@dataclass(frozen=True)
class InputConfig:
    """Where the nightly videos are and how their names are read."""

    folders: tuple[Path, ...] = ()
    patterns: tuple[str, ...] = field(default=("*.mp4", "*.avi", "*.mkv", "*.mov"), metadata={"check": _patterns})
    recursive: bool = True
    camera_pattern: str = field(
        default=r"^(?P<camera>[A-Za-z0-9-]+(?:_[A-Za-z0-9-]+)*?)_(?P<start>\d{8}T\d{6})", metadata={"check": _regex}
    )
    """Regex on the file stem; group ``camera`` gives the camera id, group ``start`` the recording start."""
    start_format: str = field(default="%Y%m%dT%H%M%S", metadata={"check": _start_format})
    """strptime format of the ``start`` group."""
    default_camera: str = field(default="default", metadata={"check": camera_id_problem})


@dataclass(frozen=True)
class VideoConfig:
    sample_fps: float | None = field(default=None, metadata={"check": _sample_fps})
    """Target frames per second; None keeps the native rate."""
    keep_partial: bool = False
    """Keep what decoded when a video stops early (default: fail the video)."""


@dataclass(frozen=True)
class DetectorConfig:
    weights: Path | None = None
    detections_dir: Path | None = None
    """MOTChallenge det files, one per video named after it, used instead of running a detector."""
    conf_threshold: float = field(default=0.5, metadata={"check": _unit})  # paper 5.1
    iou_threshold: float = field(default=0.45, metadata={"check": _unit})
    img_size: int | None = field(default=None, metadata={"check": img_size_problem})
    """Letterbox size (a multiple of 32); None uses the size the weights were trained or exported at."""
    own_size: bool = field(default=False, metadata={"unhashed_at": False})
    """Also run the network on each frame at the video's own size (its longer side rounded up to a multiple of 32)
    where that is smaller than ``img_size``, and keep one box of a vehicle both sizes found: for a low-resolution
    camera, whose vehicles the enlarged picture may score low (video2, 320 x 240: docs/count-errors.md). Costs
    the extra network pass (a quarter of the pixels for 320 against 640). In the tracking hash when true, for
    every video, also those it leaves unchanged (frames at or over ``img_size``)."""
    batch_size: int = field(default=8, metadata={"check": _positive, "rows": False})
    device: str = field(default="cpu", metadata={"rows": False})
    backend: str = field(default="auto", metadata={"check": _one_of("auto", "torch", "onnx"), "rows": False})
    """What runs the network: ``torch``, ``onnx`` (ONNX Runtime, float32), or ``auto``: torch where the
    precision needs it (bfloat16 on a CPU that has it, CUDA), else ONNX Runtime when installed
    (app.detect.runtime). ``process`` prints which ran. Out of the tracking hash, like device and precision:
    backends differ only in float rounding."""
    precision: str = field(
        default="auto", metadata={"check": _one_of("auto", "float32", "bfloat16", "float16"), "rows": False}
    )
    """Arithmetic of the torch backend's network (the Detect head's outputs stay float32): ``float32``,
    ``bfloat16`` (CPUs with AVX-512 BF16 or AMX, and CUDA), ``float16`` (CUDA only), or ``auto``: float16 on
    CUDA, bfloat16 on a CPU with bf16 instructions, else float32. ONNX Runtime always runs float32. Left out of
    the tracking hash, as the device is, so upgrading does not reprocess the archive."""
    roi: str = field(default="full", metadata={"check": _one_of("zones", "full"), "rows": False})
    """``full``: detect on the whole frame; ``zones``: where the camera has a zones file, only inside the bounding
    box of its lines and polygons plus ``roi_margin`` (fewer pixels through the network). Off by default: on the
    shared real clips a region around a mid-frame line (margin 0.25) found 92 % of the whole-frame boxes near
    the line at IoU 0.5, as big vehicles are cut at its edge (docs/performance.md). The region a video was
    detected in is part of its tracking hash (:meth:`JobConfig.tracking_hash`), so a camera file that moves it
    re-detects instead of re-analysing (``traffic-job analyze`` does not know it: re-run ``process``)."""
    roi_margin: float = field(default=0.25, metadata={"check": _non_negative, "rows": False})
    """Margin around the zones' bounding box, as a fraction of the frame's shorter side, on every side: room
    for a vehicle's box above its anchor and for its track to form before it reaches a line."""
    van_from: str | None = None
    """A class of the model that counts as van (``--van-from``; COCO has no van: e.g. ``truck`` splits nothing, so
    most users leave it unset and get zero vans, which ``process`` then says once)."""
    extra_classes: tuple[str, ...] = field(
        default=(),
        metadata={
            "check": lambda v: None if set(v) <= {"motorcycle", "bicycle"} else ("may list only motorcycle and bicycle")
        },
    )
    """Two-wheelers to keep as their own classes (stored as ``motorcycle`` / ``bicycle``) instead of dropping
    them like the model's other non-vehicle classes."""


@dataclass(frozen=True)
class LifecycleConfig:
    """When a track is confirmed and when it dies (:mod:`app.track.lifecycle`)."""

    max_age: int = field(default=30, metadata={"check": _positive})
    """Missed frames a confirmed track survives (paper), when ``max_age_s`` is None."""
    n_init: int = field(default=6, metadata={"check": _at_most(MAX_CONFIRM_HITS, "hits")})
    """Hits in a row that confirm a tentative track (paper)."""
    confirm_s: float | None = field(
        default=None, metadata={"check": _at_most(MAX_CONFIRM_S, "seconds", _positive_or_none)}
    )
    """Seconds of hits that confirm a track (at least ``n_init`` hits); None: ``n_init`` hits in a row (paper)."""
    fast_confirm_conf: float = field(default=1.0, metadata={"check": _unit})
    """A tentative track whose detections average at least this confidence is confirmed after ``n_init`` hits
    whatever ``confirm_s`` asks."""
    crowded_n_init: int = field(default=0, metadata={"check": _at_most(MAX_CONFIRM_HITS, "hits", _non_negative)})
    """Hits a tentative track needs (at least, whatever the other rules ask) once one of its detections was
    crowded: another detection at or above ``min_conf`` had its centre within ``crowd_radius`` of that
    detection's height. In a row of parked cars passing a moving camera at 5 fps, a young track, which knows
    nothing of its speed yet, takes its neighbour's box as often as its own; more consistent hits in a row
    before it counts keep those hops out. Counted in hits, not seconds: it is a number of association
    decisions. 0 turns it off."""
    crowd_radius: float = field(default=1.0, metadata={"check": _positive})
    """Box heights between the centres of two detections within which each crowds the other
    (``crowded_n_init``)."""
    tentative_max_gap_s: float = field(default=0.0, metadata={"check": _non_negative})
    """How long a tentative track survives without a hit; 0: it dies at its first miss (paper)."""
    max_age_s: float | None = field(default=None, metadata={"check": _positive_or_none})
    """Seconds a confirmed track lives unseen; None: ``max_age`` frames (paper)."""
    parked_max_age_s: float = field(default=0.0, metadata={"check": _non_negative})
    """Seconds a confirmed track that was standing still when last seen lives unseen (a parked vehicle behind a
    passing bus keeps its id), when longer than the moving tracks' ``max_age_s``."""
    parked_speed: float = field(default=0.2, metadata={"check": _non_negative})
    """Below this speed, in box heights per second over its last second of hits, a track is standing still."""
    max_coast_s: float | None = field(default=None, metadata={"check": _positive_or_none})
    """Seconds a lost track's Kalman state is extrapolated; then it stays where it was predicted last (a
    constant-velocity guess is worth little after that); None: no limit (paper)."""


@dataclass(frozen=True)
class AssociationConfig:
    """Which detections take part and how they are matched to tracks (:mod:`app.track.association`)."""

    strategy: str = field(
        default="cascade", metadata={"key": "association", "check": _one_of("cascade", "observation")}
    )
    """``[tracker] association``. ``cascade``: DeepSORT's matching cascade on the gated cost of eq. 16, then IoU
    (the paper). ``observation``: IoU against the predicted boxes (fused with appearance when ReID is on),
    ByteTrack's second pass over low-confidence boxes, then recovery of lost tracks against their last observed
    box (OC-SORT), see :mod:`app.track.observation_matching`."""
    min_conf: float = field(default=0.5, metadata={"check": _unit})
    """Detections at or above this start tracks and take part in every stage (paper 5.1)."""
    low_conf: float = field(default=1.0, metadata={"check": _unit})
    """Detections from ``low_conf`` up to ``min_conf`` only continue existing tracks (ByteTrack's second pass;
    ``observation`` association); at or above ``min_conf`` turns the pass off."""
    duplicate_iou: float = field(default=0.0, metadata={"check": _unit, "unhashed_at": 0.0})
    """Two detections of one frame whose IoU exceeds this are one vehicle, whatever their classes: the lower-scored
    is dropped before tracking (greedy, best score first, so the vehicle keeps the best box's class). A det file made
    with class-aware NMS can give one vehicle a car and a truck box, and the second would start a second track;
    0 turns it off."""
    max_iou_distance: float = field(default=0.5, metadata={"check": _unit})
    low_max_iou_distance: float = field(default=0.5, metadata={"check": _unit})
    """1 - the IoU a low-confidence box needs with a track's predicted box."""
    gating_chi2_quantile: float = field(default=0.95, metadata={"check": _open_unit})
    """Chi-square quantile gating the Mahalanobis distance (eq. 12), motion only."""
    birth_reach: float = field(default=8.0, metadata={"check": _non_negative})
    """``observation``: how far a track born in the previous frame may reach for its next detection when IoU finds
    none, in box sizes per second between frames (1.6 boxes at 5 fps, 0.27 at 30 fps)."""
    track_reach: float = field(default=8.0, metadata={"check": _non_negative})
    """``observation``: the same reach for older tracks (seen in one of the last two frames): their velocity is
    known, so a smaller reach around their prediction does."""
    direction_weight: float = field(default=0.0, metadata={"check": _non_negative})
    """``observation``: weight of the heading term in the first stage's cost (OC-SORT's velocity direction
    consistency): the angle, over 180 degrees, between a track's heading over its last hits and the step to a
    detection; 0 = off."""
    reach_max_angle_deg: float = field(
        default=180.0, metadata={"check": lambda v: None if 0 <= v <= 180 else "must be in [0, 180]"}
    )
    """``observation``: an older track reaches (``track_reach``) only for detections within this angle of its
    heading; 180 = in any direction."""
    recovery_iou: float = field(default=0.0, metadata={"check": _unit})
    """``observation``: IoU with a lost track's last observed box that recovers it; 0 turns recovery off."""


@dataclass(frozen=True)
class AppearanceConfig:
    """The appearance embedder, its galleries and its part in the cost (:mod:`app.track.appearance`)."""

    reid: str = field(default="none", metadata={"check": _reid})
    """The embedder (:func:`app.reid.embedder.load_embedder`): ``none`` (motion only), ``cnn``, ``resnet36`` or
    ``onnx:PATH``."""
    reid_weights: Path | None = None
    appearance_weight_z: float = field(default=0.5, metadata={"check": _unit})
    """``z`` of eq. 16: weight of the Mahalanobis term in the fused cost (1.0 = motion only)."""
    max_cosine_distance: float = field(
        default=0.2, metadata={"check": lambda v: None if 0 < v <= 2 else "must be in (0, 2]"}
    )
    nn_budget: int = field(default=100, metadata={"check": _positive})
    """Features a track's gallery keeps (its newest)."""
    reid_gating_chi2_quantile: float = field(default=0.9999, metadata={"check": _open_unit})
    """Chi-square quantile gating the motion term of eq. 16 when an embedder is used (motion only keeps
    gating_chi2_quantile): a vehicle re-found after an occlusion is far from its prediction but looks the same."""
    reid_skip_iou: float = field(default=0.0, metadata={"check": _unit})
    """Crop skipping (app.track.crop_skipping): IoU of a lone pair with a just-matched confirmed track that skips
    its crop; 0 = off."""
    reid_skip_other_iou: float = field(default=0.1, metadata={"check": _unit})
    """Crop skipping: any other overlap above this makes the pair ambiguous."""
    reid_refresh_frames: int = field(default=5, metadata={"check": _positive})
    """Crop skipping: embed a track's detection at least this often (frames)."""


@dataclass(frozen=True)
class RefinementConfig:
    """Batch refinement after the online pass (:mod:`app.track.refine`): link fragments of one vehicle and fill
    gaps by interpolation."""

    enabled: bool = field(default=False, metadata={"key": "refine"})
    """``[tracker] refine``: whether the online pass's tracks are refined at all."""
    link_max_gap_s: float = field(default=2.0, metadata={"check": _non_negative})
    """Longest gap between the end of one fragment and the start of the next that may be linked."""
    link_max_distance: float = field(default=1.0, metadata={"check": _positive})
    """How far apart (in box heights) the two fragments' extrapolations across the gap may be."""
    interpolate_max_gap_s: float = field(default=1.0, metadata={"check": _non_negative})
    """Gaps inside a track up to this long are filled (linked gaps always are)."""
    window_s: float = field(default=300.0, metadata={"key": "refine_window_s", "check": _positive, "rows": False})
    """``[tracker] refine_window_s``: seconds of video between two windows of the batch refinement. At each
    window's end the tracks nothing still to come can change are refined and handed on, the others wait
    (:mod:`app.track.refine`): the same points as one pass over the whole video, in memory bounded by the
    window, not the video."""
    rescue_min_hits: int = field(default=0, metadata={"check": _non_negative})
    """Batch birth: tentative tracks that die unconfirmed are kept as candidate fragments, and a chain of them
    that the linking joins into one path becomes a track when it has at least this many hits (a weak detector
    finds a vehicle in scattered frames, never often enough in a row); 0 drops them (online rule)."""
    rescue_min_s: float = field(default=0.0, metadata={"check": _non_negative})
    """Batch birth: and when its points span at least this many seconds (a false box seldom persists that long on
    a consistent path, a vehicle crossing the picture does)."""
    rescue_min_density: float = field(default=0.0, metadata={"check": _unit})
    """Batch birth: and when at least this fraction of the frames processed over its span hold one of its points.
    A weak detector still finds a vehicle in a steady share of frames (a third at recall 0.5 with a third of its
    boxes under ``min_conf``); the linking can also string a few false boxes seconds apart into a path, which
    then has one point in ten frames or fewer. 0: no such rule."""

    @property
    def rescues(self) -> bool:
        """Whether tracks that die unconfirmed are kept as candidates for the batch birth."""
        return self.enabled and self.rescue_min_hits > 0


TRACKER_PRESETS = ("counting", "moving", "paper")
"""The names ``[tracker] preset`` (``--preset``) takes: :func:`tracker_preset`."""


@dataclass(frozen=True)
class TrackerConfig:
    """DeepSORT parameters (paper section 4, defaults from 5.1), one section per concern of the tracker.

    The job file's ``[tracker]`` table holds the keys of every part flat (``n_init``, ``association``,
    ``refine``, ...): a part is a field marked ``metadata={"part": True}``, and a field's key is its name unless
    its ``metadata["key"]`` says otherwise.
    """

    preset: str = field(
        default="paper", metadata={"check": _one_of(*TRACKER_PRESETS), "preset": lambda name: tracker_preset(name)}
    )
    """Which preset the other fields started from (:func:`tracker_preset`); ``[tracker] preset = ...`` in a job
    file (``--preset``) starts from that preset, and the section's other keys then override it."""
    kf: str = field(default="xywh", metadata={"check": _one_of("xywh", "xyah")})
    """Kalman state: ``xywh`` (width, the paper's change) or ``xyah`` (aspect ratio, original DeepSORT)."""
    lifecycle: LifecycleConfig = field(default_factory=LifecycleConfig, metadata={"part": True})
    association: AssociationConfig = field(default_factory=AssociationConfig, metadata={"part": True})
    appearance: AppearanceConfig = field(default_factory=AppearanceConfig, metadata={"part": True})
    refinement: RefinementConfig = field(default_factory=RefinementConfig, metadata={"part": True})

    def with_keys(self, **keys: Any) -> TrackerConfig:
        """A copy with these ``[tracker]`` keys (by their job-file names, ``n_init=4``) replaced, each in its
        section, and checked by the key's rule; for sweeps over settings by name. A ValueError names an unknown
        key or a value its rule refuses."""
        known = _section_keys(TrackerConfig)
        values = {}
        for key, value in keys.items():
            if key not in known:
                raise ValueError(f"tracker.{key}: unknown key (known: {', '.join(sorted(known))})")
            path, spec, _ = known[key]
            problem = _problem(spec, value)
            if problem:
                raise ValueError(f"tracker.{key}: {value!r} {problem}")
            values[path] = value
        return _replaced(self, values)


def tracker_preset(name: str) -> TrackerConfig:
    """The tracker settings of a preset (one of :data:`TRACKER_PRESETS`).

    ``paper``: DeepSORT exactly as in paper 5.1 (detection confidence 0.5, max IoU distance 0.5, ``n_init`` 6,
    matching cascade, ``max_age`` 30 frames); ``TrackerConfig()`` is this preset. ``counting``: the tracker
    built for batch counting at any sampling rate (lifecycle in seconds, observation-centric association with a
    low-confidence pass, batch refinement); its values were chosen by ``tests/benchmarks/count_accuracy.py``.
    ``moving``: ``counting`` for a camera that moves (a dashcam, a drone): the whole scene slides through the
    image, so a false box on the background crosses count lines as a vehicle does, where on a fixed camera it stays
    put. A young track must be seen in every sampled frame (``tentative_max_gap_s`` 0.08 s) for a second
    (``confirm_s`` 1.0), and for 9 hits when crowded (more than a second's under 9 fps). Chosen
    leave-one-sequence-out on KITTI's line counts (docs/count-errors.md); on fixed cameras it loses real short
    tracks, so it is not their preset.
    """
    if name == "paper":
        return TrackerConfig()
    if name == "counting":
        return TrackerConfig(
            preset="counting",
            lifecycle=LifecycleConfig(
                n_init=3,
                confirm_s=0.6,
                crowded_n_init=5,
                tentative_max_gap_s=0.15,
                max_age_s=0.5,
                parked_max_age_s=300.0,
                max_coast_s=1.0,
            ),
            association=AssociationConfig(
                strategy="observation",
                min_conf=0.5,
                low_conf=0.1,
                max_iou_distance=0.7,
                low_max_iou_distance=0.4,
                birth_reach=6.0,
                track_reach=4.0,
                reach_max_angle_deg=45.0,
                direction_weight=0.3,
            ),
            refinement=RefinementConfig(enabled=True, interpolate_max_gap_s=0.0),
        )
    if name == "moving":
        counting = tracker_preset("counting")
        return dataclasses.replace(
            counting,
            preset="moving",
            lifecycle=dataclasses.replace(
                counting.lifecycle, confirm_s=1.0, crowded_n_init=9, tentative_max_gap_s=0.08
            ),
        )
    raise ValueError(f"unknown tracker preset {name!r}")


@dataclass(frozen=True)
class AnalyticsConfig:
    min_crossing_distance_px: float = field(default=3.0, metadata={"check": _non_negative})
    entry_lookback_s: float = field(default=0.4, metadata={"check": _non_negative})
    """A track first seen just past a count line counts when its start, carried back this many seconds along its
    initial velocity, lies across the line (:mod:`app.analytics.crossings`), and one first seen past an origin zone
    takes it as its origin (:mod:`app.analytics.movements`); 0 turns both off (before 0.2)."""
    dwell_dropout_s: float = field(default=2.0, metadata={"check": _non_negative})
    speed_window_s: float = field(default=1.0, metadata={"check": _positive})
    """Seconds of track a speed is smoothed over (app.analytics.speeds), calibrated cameras only."""
    max_speed_kmh: float = field(default=300.0, metadata={"check": _positive})
    """Physical bound on a measured speed: a crossing measured faster is stored with ``speed_kmh`` NULL and the
    measurement in ``dropped_speed_kmh`` (a calibration or a track gone wrong), a track faster on average has no
    ``track_speeds`` row; ``report speeds`` says how many crossings were dropped."""
    flow_interval_min: int = field(default=15, metadata={"check": _positive, "rows": False})
    """Not read by the job (reports take ``--interval``): accepted so that job files naming it stay valid."""

    def rows_hash(self, zones_hash: str = "") -> str:
        """Hash of what a video's events depend on besides its tracks: the camera file (``zones_hash``, its
        calibration included) and the analytics settings events are computed with. A change re-analyses stored
        tracks, it never re-detects."""
        relevant = {"analytics": _row_settings(self), "zones": zones_hash}
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class ClassifierConfig:
    """The vehicle-type classifier of :mod:`app.classify` (``[classifier]``, ``process --type-classifier``)."""

    type_classifier: Path | None = None
    """Checkpoint of ``classify train``; None keeps the detector's classes."""
    min_confidence: float = field(default=0.7, metadata={"check": _unit})
    """Vote of the track's crops below which the detector's class is kept."""


@dataclass(frozen=True)
class ScaleConfig:
    """How a run spreads its videos; none of it changes a video's rows (in neither hash)."""

    executor: str = field(default="local", metadata={"check": _one_of("local", "ray")})
    """``local`` (the driver, or ``workers`` local processes) or ``ray``."""
    workers: int | None = field(
        default=None, metadata={"check": lambda v: None if v is None or v >= 1 else "must be >= 1"}
    )
    """local: worker processes (None or 1: in the driver); ray: videos in flight (None: twice the cluster's CPUs)."""
    address: str | None = field(default=None, metadata={"requires": ("executor", "ray")})
    """Ray cluster address (``auto``, ``HOST:PORT``, ``ray://HOST:10001``); None starts a local one."""
    staging: str | None = None
    """Folder or pyarrow filesystem URI for result shards, seen by every node; None: ``<database>.staging``."""


# -- The settings of the commands around the job: the page, training. Built from their options, not the job file. --


@dataclass(frozen=True)
class UiConfig:
    """The labelling and review page (:func:`app.ui.server.create_app`, ``traffic-job ui``).

    database: the DuckDB file; zones_dir: folder of camera files (the only folder written); videos_dir: where
    the videos are now, if moved since processing (None: the stored paths); user: ``labelled_by`` of labels;
    allowed_hosts: host names a request may address (DNS-rebinding guard); own_addresses: also accept a ``Host``
    that is the IP address the request arrived at (for a server bound to every interface, 0.0.0.0 or ::);
    token: the per-run secret."""

    database: Path
    zones_dir: Path
    videos_dir: Path | None = None
    user: str = "unknown"
    allowed_hosts: tuple[str, ...] = ("127.0.0.1", "localhost", "[::1]", "::1")
    token: str = field(default_factory=lambda: secrets.token_urlsafe(32))
    own_addresses: bool = False


@dataclass(frozen=True)
class TypeTrainConfig:
    """Training of the vehicle-type classifier (:func:`app.classify.train.train_type_classifier`).

    epochs: passes of ``crops_per_class x classes`` crops; crops_per_class: None for the largest class's crop
    count; held_out: share of each class's tracks kept out of training (at least one track of a class with two or
    more); width: the net's first-block channels; lr, weight_decay: AdamW; batch: crops per step; threads: torch
    CPU threads (one: on a shared 2-core runner under load, a batch of 64 took 0.15 s with one thread and 1.9 s
    with two, for the reason :class:`app.reid.embedder.TorchEmbedder` gives)."""

    epochs: int = 20
    crops_per_class: int | None = None
    held_out: float = 0.25
    width: int = 16
    lr: float = 3e-3
    weight_decay: float = 1e-4
    batch: int = 64
    seed: int = 0
    threads: int | None = 1


@dataclass(frozen=True)
class ReidTrainConfig:
    """Training of an appearance embedder (:func:`app.reid.train.train_reid`, ``reid train``).

    arch: ``resnet36`` or ``cnn``. width: channels of the first row (32 = the paper's tables).
    dim: feature length (None: the architecture's, 512 / 128). epochs: passes; batches_per_epoch: PK batches
    per epoch (None: ``len(train) // (p * k)``). p, k: identities per batch and crops per identity.
    lr, weight_decay: Adam. margin: triplet margin on unit-feature Euclidean distances. ce_weight,
    triplet_weight: loss mix. min_frame_gap: evaluation junk window (see :mod:`app.reid.evaluate`).
    threads: torch CPU threads during training (None: leave torch's setting)."""

    arch: str = "resnet36"
    width: int = 32
    dim: int | None = None
    epochs: int = 10
    batches_per_epoch: int | None = None
    p: int = 8
    k: int = 4
    lr: float = 1e-3
    weight_decay: float = 5e-4
    margin: float = 0.3
    ce_weight: float = 1.0
    triplet_weight: float = 1.0
    min_frame_gap: int = 1
    seed: int = 0
    device: str = "cpu"
    threads: int | None = None
    progress: bool = True


@dataclass(frozen=True)
class DataConfig:
    """A YOLO-txt dataset's DATA.yaml, as :func:`app.train.datasets.read_data_yaml` read it.

    source: the file; root: the folder paths are relative to; splits: split name -> entries (image folders or
    list files, absolute); names: class names in id order."""

    source: Path
    root: Path
    splits: dict[str, tuple[Path, ...]]
    names: tuple[str, ...]

    @property
    def nc(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class AugmentConfig:
    """Detector training augmentation (:mod:`app.train.augment`).

    Strengths: hsv_* gains of hue, saturation, value; translate: fraction of the output size; scale:
    zoom range ``1 +- scale``; fliplr: probability of a left-right flip; mosaic: probability of a mosaic."""

    hsv_h: float = 0.015
    hsv_s: float = 0.7
    hsv_v: float = 0.4
    translate: float = 0.1
    scale: float = 0.5
    fliplr: float = 0.5
    mosaic: float = 1.0

    @classmethod
    def off(cls) -> AugmentConfig:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Hyper:
    """Detector training's optimiser settings (:func:`app.train.detector.train_detector`).

    YOLOv5 hyp.scratch-low: lr0 0.01 for SGD (AdamW: 0.001), lrf 0.01, momentum 0.937, weight_decay 5e-4,
    warmup_epochs 3 (at least ``min_warmup_iters`` iterations, or a quarter of the run when that is shorter),
    EMA decay 0.9999 with ramp tau 2000 updates."""

    optimizer: str = "SGD"
    lr0: float | None = None
    lrf: float = 0.01
    momentum: float = 0.937
    weight_decay: float = 5e-4
    warmup_epochs: float = 3.0
    min_warmup_iters: int = 100
    warmup_momentum: float = 0.8
    warmup_bias_lr: float = 0.1
    ema_decay: float = 0.9999
    ema_tau: float = 2000.0
    bn_momentum: float | None = None
    """BatchNorm momentum during training; None keeps YOLOv5's 0.03, which needs a few hundred iterations
    before the running statistics (used at validation) match the batches. Short runs want 0.1 or more."""

    @property
    def base_lr(self) -> float:
        return self.lr0 if self.lr0 is not None else (0.01 if self.optimizer == "SGD" else 0.001)


@dataclass(frozen=True)
class LossGains:
    """Detector training's loss gains (:class:`app.train.loss.YoloLoss`): YOLOv5 hyp.scratch-low (before
    :meth:`scaled`): box 0.05, obj 1.0, cls 0.5, anchor_t 4.0."""

    box: float = 0.05
    obj: float = 1.0
    cls: float = 0.5
    anchor_t: float = 4.0
    balance: tuple[float, ...] = (4.0, 1.0, 0.4)

    def scaled(self, nc: int, nl: int, img_size: int) -> LossGains:
        """YOLOv5's train.py scaling: box by 3 / layers, cls by classes / 80, obj by (img_size / 640)^2."""
        return LossGains(
            self.box * 3 / nl,
            self.obj * (img_size / 640) ** 2 * 3 / nl,
            self.cls * nc / 80 * 3 / nl,
            self.anchor_t,
            self.balance,
        )


@dataclass(frozen=True)
class JobConfig:
    """Everything one ``process`` run needs."""

    source: str = "command line"
    """The job file this came from (for messages and the run record); without one, every setting that is not a
    default came from the command line."""
    database: Path = field(default=Path("traffic.duckdb"), metadata={"output": "database"})
    zones_dir: Path | None = field(default=None, metadata={"output": "zones"})
    lock_timeout_s: float = field(default=60.0, metadata={"output": "lock_timeout_s", "check": _non_negative})
    """How long a run waits for another process that holds the database."""
    inputs: InputConfig = field(default_factory=InputConfig, metadata={"section": "input"})
    video: VideoConfig = field(default_factory=VideoConfig, metadata={"section": "video"})
    detector: DetectorConfig = field(default_factory=DetectorConfig, metadata={"section": "detector"})
    tracker: TrackerConfig = field(default_factory=lambda: tracker_preset("counting"), metadata={"section": "tracker"})
    """The job's tracker starts from the ``counting`` preset; ``[tracker] preset = "paper"`` gives the paper's."""
    analytics: AnalyticsConfig = field(default_factory=AnalyticsConfig, metadata={"section": "analytics"})
    force: bool = False
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig, metadata={"section": "classifier"})
    """Re-classes tracks after tracking; in the tracking hash only when a classifier is set, so enabling it
    re-classes by reprocessing (or ``classify apply`` without reprocessing)."""
    scale: ScaleConfig = field(default_factory=ScaleConfig, metadata={"section": "scale"})
    """Who computes the videos ([scale], --workers/--executor/--address/--staging); never changes their rows,
    so it is left out of both hashes."""

    def to_json(self) -> str:
        return json.dumps(_plain(self), sort_keys=True)

    def detector_for_tracker(self) -> DetectorConfig:
        """The detector settings the job runs: ``detector.conf_threshold`` lowered to ``tracker.low_conf`` when the
        tracker has a low-confidence pass (``observation`` association), so the detector hands it those boxes."""
        tracker = self.tracker.association
        if tracker.strategy == "observation" and tracker.low_conf < min(tracker.min_conf, self.detector.conf_threshold):
            return dataclasses.replace(self.detector, conf_threshold=tracker.low_conf)
        return self.detector

    def tracking_hash(self, detection_region: tuple[float, float, float, float] | None = None) -> str:
        """Hash of everything a video's tracks depend on: sampling, detector and tracker (``videos.config_hash``).

        A change re-detects. Camera files and analytics settings are not in it (they only re-analyse, see
        :meth:`AnalyticsConfig.rows_hash`), nor are input discovery, the database path, ``force``, or settings
        marked ``rows: False``, so moving the archive or the database does not make a video look changed.
        ``detection_region``: the part of the frame the detector ran on (x0, y0, x1, y1 fractions), when not
        the whole frame (``detector.roi``); the one way a camera file reaches this hash.
        """
        relevant: dict[str, Any] = {
            "video": _row_settings(self.video),
            "detector": _row_settings(self.detector),
            "tracker": _row_settings(self.tracker),
        }
        if detection_region is not None:
            relevant["detection_region"] = [round(v, 6) for v in detection_region]
        if self.classifier.type_classifier is not None:
            relevant["classifier"] = _row_settings(self.classifier)
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()

    def tracking_changes(self, stored: Mapping[str, Any]) -> list[str]:
        """The settings of :meth:`tracking_hash` that differ from those of ``stored`` (a run's ``config_json``,
        read), as ``section.key: old -> new``: why a video that run stored is detected again. Empty when none
        differs (the camera file's detection region changed, or the run's settings are not known)."""
        sections = ["video", "detector", "tracker"]
        if self.classifier.type_classifier is not None or (stored.get("classifier") or {}).get("type_classifier"):
            sections.append("classifier")
        changes = []
        for name in sections:
            section, before = getattr(self, name), stored.get(name) or {}
            for key, (path, spec, _) in _section_keys(type(section)).items():
                if not spec.metadata.get("rows", True):
                    continue
                new = _plain(_value_at(section, path))
                old = before.get(key, spec.metadata.get("unhashed_at", new))  # a key added since: its old behaviour
                if old != new:
                    changes.append(f"{name}.{key}: {_shown(old, key)} -> {_shown(new, key)}")
        return changes


def _shown(value: Any, key: str) -> str:
    """A setting's value as a job file would hold it (None: ``native`` for the sampling rate, else unset)."""
    if value is None:
        return '"native"' if key == "sample_fps" else "unset"
    return json.dumps(value)


def _row_settings(section: Any) -> dict[str, Any]:
    """A section's settings that can change a video's rows (fields not marked ``metadata={"rows": False}``).

    A setting added after videos were stored carries ``metadata={"unhashed_at": V}``, V being the value that
    behaves as before it existed: at V it is left out, so the hashes of the stored videos still match and an
    upgrade does not re-detect the archive; any other value enters the hash.
    """
    settings = {}
    for key, (path, spec, _) in _section_keys(type(section)).items():
        value = _value_at(section, path)
        if spec.metadata.get("rows", True) and not (
            "unhashed_at" in spec.metadata and value == spec.metadata["unhashed_at"]
        ):
            settings[key] = _plain(value)
    return settings


def _section_keys(cls: type) -> dict[str, tuple[tuple[str, ...], dataclasses.Field, Any]]:
    """A section's job-file keys -> (attribute path, field, type): its own fields by name (or
    ``metadata["key"]``), and in their place the keys of its parts, fields marked ``metadata={"part": True}``
    whose dataclass's keys the section's table holds flat (``[tracker] n_init`` is ``tracker.lifecycle.n_init``)."""
    hints = typing.get_type_hints(cls)
    keys: dict[str, tuple[tuple[str, ...], dataclasses.Field, Any]] = {}
    for spec in dataclasses.fields(cls):
        if spec.metadata.get("part"):
            for key, (path, inner, hint) in _section_keys(hints[spec.name]).items():
                keys[key] = ((spec.name, *path), inner, hint)
        else:
            keys[spec.metadata.get("key", spec.name)] = ((spec.name,), spec, hints[spec.name])
    return keys


def _value_at(section: Any, path: tuple[str, ...]) -> Any:
    for name in path:
        section = getattr(section, name)
    return section


def _replaced(section: Any, values: dict[tuple[str, ...], Any]) -> Any:
    """``section`` with the values at the given attribute paths replaced (parts rebuilt as needed)."""
    own = {path[0]: value for path, value in values.items() if len(path) == 1}
    parts: dict[str, dict[tuple[str, ...], Any]] = {}
    for path, value in values.items():
        if len(path) > 1:
            parts.setdefault(path[0], {})[path[1:]] = value
    own.update({name: _replaced(getattr(section, name), inner) for name, inner in parts.items()})
    return dataclasses.replace(section, **own)


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        if any(f.metadata.get("part") for f in dataclasses.fields(obj)):  # a section of parts: its keys, flat
            return {key: _plain(_value_at(obj, path)) for key, (path, _, _) in _section_keys(type(obj)).items()}
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [_plain(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


# Job-file section name -> (JobConfig attribute, dataclass); output key -> JobConfig field. Both from metadata.
_SECTIONS: dict[str, tuple[str, type]] = {
    f.metadata["section"]: (f.name, typing.get_type_hints(JobConfig)[f.name])
    for f in dataclasses.fields(JobConfig)
    if "section" in f.metadata
}
_OUTPUT_FIELDS: dict[str, dataclasses.Field] = {
    f.metadata["output"]: f for f in dataclasses.fields(JobConfig) if "output" in f.metadata
}


def _problem(spec: dataclasses.Field, value: Any) -> str | None:
    """What the field's own rule (``metadata["check"]``) finds wrong with ``value``, or None."""
    check = spec.metadata.get("check")
    return check(value) if check is not None else None


NONE_SPELLINGS = ("native", "none", "")
"""How a job file writes None (TOML has no null): ``"native"`` for the sampling rate, ``"none"`` or ``""`` for
any other setting that may be unset. Read here only; everywhere else an unset setting is None."""


def _coerce(value: Any, annotation: Any, where: str, base_dir: Path) -> Any:
    """Check ``value`` against a field's type; resolve relative paths against ``base_dir``.

    ``value`` is what a job file's table holds or what the command line typed (:data:`Settings`): a TOML list
    stands for a tuple, a TOML string for a path, and :data:`NONE_SPELLINGS` for None.
    """
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None or (isinstance(value, str) and value in NONE_SPELLINGS):
            if type(None) in args:
                return None
        inner = next(a for a in args if a is not type(None))
        return _coerce(value, inner, where, base_dir)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__} {value!r}")
        return tuple(_coerce(v, args[0], f"{where}[{i}]", base_dir) for i, v in enumerate(value))
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if annotation is Path:
        if not isinstance(value, (str, Path)) or not str(value):
            raise ConfigError(f"{where}: expected a path string, got {value!r}")
        path = Path(value).expanduser()
        return (path if path.is_absolute() else base_dir / path).resolve()
    raise TypeError(f"unsupported config field type {annotation!r} at {where}")


def _build_section(cls: type, table: Any, section: str, source: str, base_dir: Path, base: Any) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{section}]: expected a table, got {table!r}")
    keys = _section_keys(cls)
    values: dict[tuple[str, ...], Any] = {}
    # A preset key (``metadata["preset"]``) replaces the base first, whatever its place in the table.
    for key, raw in sorted(
        table.items(), key=lambda item: item[0] not in keys or "preset" not in keys[item[0]][1].metadata
    ):
        where = f"{source}: {section}.{key}"
        if key not in keys:
            raise ConfigError(f"{where}: unknown key (known: {', '.join(sorted(keys))})")
        path, spec, hint = keys[key]
        values[path] = _coerce(raw, hint, where, base_dir)
        problem = _problem(spec, values[path])
        if problem:
            raise ConfigError(f"{where}: {raw!r} {problem}")
        if "preset" in spec.metadata:
            base = spec.metadata["preset"](values[path])
    return _replaced(base, values)


def _check_requirements(config: JobConfig, set_by: dict[str, str]) -> None:
    """Fields that only mean something next to another setting (``metadata["requires"] = (field, value)``), and
    ``tracker.min_conf`` below ``tracker.low_conf`` (the low-confidence pass would silently be off; 1 turns it off)."""
    tracker = config.tracker.association
    if tracker.min_conf < tracker.low_conf < 1.0:
        which = (
            "tracker.low_conf"
            if "tracker.low_conf" in set_by and "tracker.min_conf" not in set_by
            else ("tracker.min_conf")
        )
        raise ConfigError(
            f"{set_by.get(which, config.source)}: {which}: min_conf {tracker.min_conf:g} is below low_conf "
            f"{tracker.low_conf:g}: low_conf must be at most min_conf (or 1 to turn the low-confidence pass off)"
        )
    for section, (attr, cls) in _SECTIONS.items():
        values = getattr(config, attr)
        for spec in dataclasses.fields(cls):
            if "requires" not in spec.metadata or getattr(values, spec.name) is None:
                continue
            other, wanted = spec.metadata["requires"]
            if getattr(values, other) != wanted:
                where = f"{section}.{spec.name}"
                raise ConfigError(
                    f"{set_by.get(where, config.source)}: {where}: only used with {section}.{other} = {wanted!r}"
                )


def ineffective_settings(config: JobConfig) -> list[str]:
    """Notes on tracker settings that hold another value than their default but do nothing next to the others:
    ``max_age`` (frames) while ``max_age_s`` is set, ``low_conf`` with the matching cascade, which has no
    low-confidence pass, ``reid_weights`` while ``reid`` is ``none`` or ``onnx:PATH``. Not errors: a job file may
    keep them for when the other setting changes."""
    lifecycle, association = config.tracker.lifecycle, config.tracker.association
    appearance = config.tracker.appearance
    notes = []
    if lifecycle.max_age_s is not None and lifecycle.max_age != LifecycleConfig().max_age:
        notes.append(
            f"tracker.max_age ({lifecycle.max_age} frames) has no effect while tracker.max_age_s is set "
            f"({lifecycle.max_age_s:g} s): a track's unseen life is counted in seconds"
        )
    if association.strategy != "observation" and association.low_conf != AssociationConfig().low_conf:
        notes.append(
            f"tracker.low_conf ({association.low_conf:g}) has no effect with tracker.association = "
            f"{association.strategy!r}: the matching cascade has no low-confidence pass"
        )
    unused_weights = appearance.reid_weights is not None and appearance.reid_weights.is_file()  # missing: an error
    if unused_weights and (appearance.reid == "none" or appearance.reid.startswith("onnx:")):
        unused = (
            "the tracker matches by motion only (give --reid resnet36 or cnn to use the checkpoint)"
            if appearance.reid == "none"
            else "the embedder is the ONNX file it names"
        )
        notes.append(
            f"tracker.reid_weights ({appearance.reid_weights}) is not used with tracker.reid = {appearance.reid!r}: "
            f"{unused}; it still enters the tracking settings, so setting or changing it re-detects stored videos"
        )
    return notes


Settings = Mapping[str, Mapping[str, Any]]
"""Settings by job-file section and key, as a job file's tables hold them once read: ``{"video": {"sample_fps":
None}, "output": {"database": Path("t.duckdb")}}`` (``[output]`` keys are JobConfig's own fields). A key that is
there sets its field, to None too (None is the native sampling rate); a key that is not keeps the value below."""


def load_job(path: Path | None, overrides: Settings | None = None, defaults: Settings | None = None) -> JobConfig:
    """Build the job configuration from the defaults, a TOML job file and command-line settings, in that order.

    ``overrides``: the settings the command line gave (:data:`Settings`), applied last, by the same function
    that applies the job file's tables; ``defaults``: a command's own defaults (``detect --backend torch``),
    applied before the job file, so that the file's settings win over them. Relative paths in the file are
    resolved against the file's folder, those from the command line against the working directory.
    """
    config = JobConfig()
    set_by: dict[str, str] = {}  # section.key -> who set it last, for messages about combinations of settings
    if defaults:
        config = _apply(config, defaults, "command line", Path.cwd())
        set_by.update(_keys_of(defaults, "command line"))
    if path is not None:
        path = Path(path)
        source = str(path)
        try:
            document = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{path}: job file not found") from None
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read job file: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from None
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: not a text file") from None
        except RecursionError:
            raise ConfigError(f"{path}: not valid TOML: nested too deeply") from None
        config = _apply(config, document, source, path.resolve().parent)
        config = dataclasses.replace(config, source=source)
        set_by.update(_keys_of(document, source))
    if overrides:
        config = _apply(config, overrides, "command line", Path.cwd())
        set_by.update(_keys_of(overrides, "command line"))
    _check_requirements(config, set_by)
    _check_zones_folder(config, set_by)
    return config


def _keys_of(document: Settings, source: str) -> dict[str, str]:
    return {f"{s}.{k}": source for s, table in document.items() if isinstance(table, dict) for k in table}


def _apply(config: JobConfig, document: Settings, source: str, base_dir: Path) -> JobConfig:
    """``config`` with the tables of ``document`` (a job file's, or :data:`Settings` from the command line)."""
    for section, table in document.items():
        if section in _SECTIONS:
            attr, cls = _SECTIONS[section]
            config = dataclasses.replace(
                config, **{attr: _build_section(cls, table, section, source, base_dir, getattr(config, attr))}
            )
        elif section == "output":
            config = _apply_output(config, table, source, base_dir)
        else:
            known = ", ".join(sorted([*_SECTIONS, "output"]))
            raise ConfigError(f"{source}: [{section}]: unknown section (known: {known})")
    return config


def _apply_output(config: JobConfig, table: Any, source: str, base_dir: Path) -> JobConfig:
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [output]: expected a table, got {table!r}")
    hints = typing.get_type_hints(JobConfig)
    values = {}
    for key, raw in table.items():
        where = f"{source}: output.{key}"
        if key not in _OUTPUT_FIELDS:
            raise ConfigError(f"{where}: unknown key (known: {', '.join(sorted(_OUTPUT_FIELDS))})")
        spec = _OUTPUT_FIELDS[key]
        value = _coerce(raw, hints[spec.name], where, base_dir)
        problem = _problem(spec, value)
        if problem:
            raise ConfigError(f"{where}: {raw!r} {problem}")
        values[spec.name] = value
    if "database" in values and values["database"].is_dir():
        raise ConfigError(f"{source}: output.database: {values['database']} is a folder, expected a file path")
    return dataclasses.replace(config, **values)


def _check_zones_folder(config: JobConfig, set_by: dict[str, str]) -> None:
    """``output.zones`` is a folder that exists, as whoever set it last (the job file, or ``--zones`` over it)."""
    folder = config.zones_dir
    where = f"{set_by.get('output.zones', config.source)}: output.zones"
    if folder is not None and folder.is_file():
        raise ConfigError(f"{where}: {folder} is a file; give the folder of camera files")
    if folder is not None and not folder.is_dir():
        raise ConfigError(f"{where}: folder {folder} does not exist")


def check_paths(config: JobConfig, given_videos: bool = False) -> None:
    """Check that files the job will read exist, before anything is written: not the weights when det files
    stand in for the detector, nor ``input.folders`` when the command line names the videos (``given_videos``)."""
    det = config.detector
    if det.weights is not None and det.detections_dir is None and not det.weights.is_file():
        raise ConfigError(f"{config.source}: detector.weights: file {det.weights} not found")
    if det.detections_dir is not None and not det.detections_dir.exists():
        raise ConfigError(f"{config.source}: detector.detections_dir: {det.detections_dir} not found")
    if det.weights is None and det.detections_dir is None:
        raise ConfigError(
            f"{config.source}: detector: neither weights nor detections_dir is set "
            "(give --weights W or --detections DIR)"
        )
    classifier = config.classifier.type_classifier
    if classifier is not None and not classifier.is_file():
        raise ConfigError(f"{config.source}: classifier.type_classifier: file {classifier} not found")
    for i, folder in enumerate(() if given_videos else config.inputs.folders):
        if not folder.exists():
            raise ConfigError(f"{config.source}: input.folders[{i}]: {folder} not found")
    appearance = config.tracker.appearance
    reid = appearance.reid
    if reid.startswith("onnx:") and not Path(reid[len("onnx:") :]).expanduser().is_file():
        raise ConfigError(f"{config.source}: tracker.reid: ONNX embedder {reid[len('onnx:') :]} not found")
    if reid in ("cnn", "resnet36") and appearance.reid_weights is None:
        raise ConfigError(f"{config.source}: tracker.reid_weights: --reid {reid} needs an embedder checkpoint")
    if appearance.reid_weights is not None and not appearance.reid_weights.is_file():
        raise ConfigError(f"{config.source}: tracker.reid_weights: file {appearance.reid_weights} not found")
