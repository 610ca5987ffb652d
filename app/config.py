"""The one typed configuration object, built once from the job file and the command line.

Stages receive the section they need (``TrackerConfig`` for the tracker, ...) and never read files or the
environment themselves. :func:`load_job` is the only reader of job files; every problem it finds is a
:class:`~app.errors.ConfigError` of one line naming the file, the field and what was wrong.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from app.errors import ConfigError
from app.executors import ScaleConfig


@dataclass(frozen=True)
class InputConfig:
    """Where the nightly videos are and how their names are read."""

    folders: tuple[Path, ...] = ()
    patterns: tuple[str, ...] = ("*.mp4", "*.avi", "*.mkv", "*.mov")
    recursive: bool = True
    camera_pattern: str = r"^(?P<camera>[A-Za-z0-9-]+(?:_[A-Za-z0-9-]+)*?)_(?P<start>\d{8}T\d{6})"
    """Regex on the file stem; group ``camera`` gives the camera id, group ``start`` the recording start."""
    start_format: str = "%Y%m%dT%H%M%S"
    """strptime format of the ``start`` group."""
    default_camera: str = "default"


@dataclass(frozen=True)
class VideoConfig:
    sample_fps: float | None = None
    """Target frames per second; None keeps the native rate."""
    keep_partial: bool = False
    """Keep what decoded when a video stops early (default: fail the video)."""


@dataclass(frozen=True)
class DetectorConfig:
    weights: Path | None = None
    detections_dir: Path | None = None
    """MOTChallenge det files, one per video named after it, used instead of running a detector."""
    conf_threshold: float = 0.5  # paper 5.1
    iou_threshold: float = 0.45
    img_size: int | None = None
    """Letterbox size (a multiple of 32); None uses the size the weights were trained or exported at."""
    batch_size: int = 8
    device: str = "cpu"
    backend: str = "torch"
    precision: str = "auto"
    """Arithmetic of the torch backend's network (the Detect head's outputs stay float32): ``float32``,
    ``bfloat16`` (CPUs with AVX-512 BF16 or AMX, and CUDA), ``float16`` (CUDA only), or ``auto``: float16 on
    CUDA, bfloat16 on a CPU with bf16 instructions, else float32. ONNX Runtime always runs float32."""


@dataclass(frozen=True)
class TrackerConfig:
    """DeepSORT parameters (paper section 4, defaults from 5.1)."""

    kf: str = "xywh"
    """Kalman state: ``xywh`` (width, the paper's change) or ``xyah`` (aspect ratio, original DeepSORT)."""
    min_conf: float = 0.5
    max_iou_distance: float = 0.5
    max_age: int = 30
    n_init: int = 6
    gating_chi2_quantile: float = 0.95
    appearance_weight_z: float = 0.5
    """``z`` of eq. 16: weight of the Mahalanobis term in the fused cost (1.0 = motion only)."""
    max_cosine_distance: float = 0.2
    nn_budget: int = 100
    reid: str = "none"
    reid_weights: Path | None = None
    reid_gating_chi2_quantile: float = 0.9999
    """Chi-square quantile gating the motion term of eq. 16 when an embedder is used (motion only keeps
    gating_chi2_quantile): a vehicle re-found after an occlusion is far from its prediction but looks the same."""
    reid_skip_iou: float = 0.0
    """Crop skipping (app.track.crop_skipping): IoU of a lone pair with a just-matched confirmed track that skips
    its crop; 0 = off."""
    reid_skip_other_iou: float = 0.1
    """Crop skipping: any other overlap above this makes the pair ambiguous."""
    reid_refresh_frames: int = 5
    """Crop skipping: embed a track's detection at least this often (frames)."""


@dataclass(frozen=True)
class AnalyticsConfig:
    min_crossing_distance_px: float = 3.0
    dwell_dropout_s: float = 2.0
    flow_interval_min: int = 15


@dataclass(frozen=True)
class JobConfig:
    """Everything one ``process`` run needs."""

    source: str = "<defaults>"
    """The job file this came from (for messages and the run record)."""
    database: Path = Path("traffic.duckdb")
    zones_dir: Path | None = None
    lock_timeout_s: float = 60.0
    """How long a run waits for another process that holds the database."""
    inputs: InputConfig = field(default_factory=InputConfig)
    video: VideoConfig = field(default_factory=VideoConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    analytics: AnalyticsConfig = field(default_factory=AnalyticsConfig)
    force: bool = False
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    """Who computes the videos ([scale], --workers/--executor/--address/--staging); never changes their rows,
    so it is left out of processing_hash."""

    def to_json(self) -> str:
        return json.dumps(_plain(self), sort_keys=True)

    def processing_hash(self, zones_hash: str = "") -> str:
        """Hash of everything that changes a video's rows: sampling, detector, tracker, analytics, zones.

        Input discovery, the database path and ``force`` are left out, so moving the archive or the database
        does not make a processed video look changed.
        """
        relevant = {
            "video": _plain(self.video),
            "detector": {k: v for k, v in _plain(self.detector).items() if k not in ("device", "batch_size", "precision")},
            "tracker": _plain(self.tracker),
            "analytics": _plain(self.analytics),
            "zones": zones_hash,
        }
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [_plain(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


# Job-file section name -> (JobConfig attribute, dataclass). [output] holds JobConfig's own scalar fields.
_SECTIONS: dict[str, tuple[str, type]] = {
    "input": ("inputs", InputConfig),
    "video": ("video", VideoConfig),
    "detector": ("detector", DetectorConfig),
    "tracker": ("tracker", TrackerConfig),
    "analytics": ("analytics", AnalyticsConfig),
    "scale": ("scale", ScaleConfig),
}
_OUTPUT_FIELDS = {"database": Path, "zones": Path | None, "lock_timeout_s": float}


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _unit(v: float) -> str | None:
    return None if 0.0 <= v <= 1.0 else "must be between 0 and 1"


def _one_of(*allowed: str) -> Callable[[str], str | None]:
    return lambda v: None if v in allowed else f"must be one of {', '.join(allowed)}"


def _regex(v: str) -> str | None:
    try:
        pattern = re.compile(v)
    except re.error as exc:
        return f"is not a valid regular expression ({exc})"
    return None if "camera" in pattern.groupindex or "start" in pattern.groupindex else (
        "needs a named group (?P<camera>...) or (?P<start>...)"
    )


def _reid(v: str) -> str | None:
    return None if v in ("none", "cnn", "resnet36") or v.startswith("onnx:") else (
        "must be none, cnn, resnet36 or onnx:PATH"
    )


_CHECKS: dict[str, Callable[[Any], str | None]] = {
    "video.sample_fps": lambda v: None if v is None else _positive(v),
    "detector.conf_threshold": _unit,
    "detector.iou_threshold": _unit,
    "detector.img_size": lambda v: None if v is None or (v >= 32 and v % 32 == 0) else "must be a positive multiple of 32",
    "detector.batch_size": _positive,
    "detector.backend": _one_of("torch", "onnx"),
    "detector.precision": _one_of("auto", "float32", "bfloat16", "float16"),
    "tracker.kf": _one_of("xywh", "xyah"),
    "tracker.min_conf": _unit,
    "tracker.max_iou_distance": _unit,
    "tracker.max_age": _positive,
    "tracker.n_init": _positive,
    "tracker.gating_chi2_quantile": lambda v: None if 0 < v < 1 else "must be between 0 and 1 (exclusive)",
    "tracker.appearance_weight_z": _unit,
    "tracker.max_cosine_distance": lambda v: None if 0 < v <= 2 else "must be in (0, 2]",
    "tracker.nn_budget": _positive,
    "tracker.reid": _reid,
    "tracker.reid_gating_chi2_quantile": lambda v: None if 0 < v < 1 else "must be between 0 and 1 (exclusive)",
    "tracker.reid_skip_iou": _unit,
    "tracker.reid_skip_other_iou": _unit,
    "tracker.reid_refresh_frames": _positive,
    "analytics.min_crossing_distance_px": lambda v: None if v >= 0 else "must be >= 0",
    "analytics.dwell_dropout_s": lambda v: None if v >= 0 else "must be >= 0",
    "analytics.flow_interval_min": _positive,
    "input.camera_pattern": _regex,
    "input.patterns": lambda v: None if v else "must list at least one pattern",
    "output.lock_timeout_s": lambda v: None if v >= 0 else "must be >= 0",
    "scale.executor": lambda v: None if v in ("local", "ray") else "must be local or ray",
    "scale.workers": lambda v: None if v is None or v >= 1 else "must be >= 1",
}


def _coerce(value: Any, annotation: Any, where: str, base_dir: Path) -> Any:
    """Check ``value`` from TOML against a field's type; resolve relative paths against ``base_dir``."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None or (isinstance(value, str) and value in ("native", "none", "")):
            if type(None) in args:
                return None
        inner = next(a for a in args if a is not type(None))
        return _coerce(value, inner, where, base_dir)
    if origin is tuple:
        if not isinstance(value, list):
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
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{where}: expected a path string, got {value!r}")
        path = Path(value).expanduser()
        return (path if path.is_absolute() else base_dir / path).resolve()
    raise TypeError(f"unsupported config field type {annotation!r} at {where}")


def _field_types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _build_section(cls: type, table: Any, section: str, source: str, base_dir: Path, base: Any) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [{section}]: expected a table, got {table!r}")
    types_ = _field_types(cls)
    values = {}
    for key, raw in table.items():
        where = f"{source}: {section}.{key}"
        if key not in types_:
            raise ConfigError(f"{where}: unknown key (known: {', '.join(sorted(types_))})")
        values[key] = _coerce(raw, types_[key], where, base_dir)
        check = _CHECKS.get(f"{section}.{key}")
        problem = check(values[key]) if check else None
        if problem:
            raise ConfigError(f"{where}: {raw!r} {problem}")
    return dataclasses.replace(base, **values)


def load_job(path: Path | None, overrides: dict[str, dict[str, Any]] | None = None) -> JobConfig:
    """Build the job configuration from a TOML job file (or the defaults) and command-line overrides.

    ``overrides`` maps a section name (``input``, ``output``, ``video``, ``detector``, ``tracker``,
    ``analytics``, or ``job`` for ``force``) to fields whose values came from the command line; ``None``
    values are ignored so unset options keep the file's value. Relative paths in the file are resolved against
    the file's folder, those from the command line against the working directory.
    """
    config = JobConfig()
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
        config = _apply(config, document, source, path.resolve().parent)
        config = dataclasses.replace(config, source=source)
    if overrides:
        cleaned = {s: {k: v for k, v in f.items() if v is not None} for s, f in overrides.items()}
        config = _apply(config, {s: f for s, f in cleaned.items() if f}, "command line", Path.cwd())
    return config


def _apply(config: JobConfig, document: dict[str, Any], source: str, base_dir: Path) -> JobConfig:
    for section, table in document.items():
        if section in _SECTIONS:
            attr, cls = _SECTIONS[section]
            config = dataclasses.replace(
                config, **{attr: _build_section(cls, table, section, source, base_dir, getattr(config, attr))}
            )
        elif section == "output":
            config = _apply_output(config, table, source, base_dir)
        elif section == "job" and source == "command line":
            config = dataclasses.replace(config, **table)
        else:
            known = ", ".join(sorted([*_SECTIONS, "output"]))
            raise ConfigError(f"{source}: [{section}]: unknown section (known: {known})")
    return config


def _apply_output(config: JobConfig, table: Any, source: str, base_dir: Path) -> JobConfig:
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: [output]: expected a table, got {table!r}")
    values = {}
    for key, raw in table.items():
        where = f"{source}: output.{key}"
        if key not in _OUTPUT_FIELDS:
            raise ConfigError(f"{where}: unknown key (known: {', '.join(sorted(_OUTPUT_FIELDS))})")
        value = _coerce(raw, _OUTPUT_FIELDS[key], where, base_dir)
        problem = _CHECKS.get(f"output.{key}", lambda v: None)(value)
        if problem:
            raise ConfigError(f"{where}: {raw!r} {problem}")
        values["zones_dir" if key == "zones" else key] = value
    if "database" in values and values["database"].is_dir():
        raise ConfigError(f"{source}: output.database: {values['database']} is a folder, expected a file path")
    if values.get("zones_dir") is not None and not values["zones_dir"].is_dir():
        raise ConfigError(f"{source}: output.zones: folder {values['zones_dir']} does not exist")
    return dataclasses.replace(config, **values)


def check_paths(config: JobConfig) -> None:
    """Check that files the job will read exist, before anything is written."""
    det = config.detector
    if det.weights is not None and not det.weights.is_file():
        raise ConfigError(f"{config.source}: detector.weights: file {det.weights} not found")
    if det.detections_dir is not None and not det.detections_dir.exists():
        raise ConfigError(f"{config.source}: detector.detections_dir: {det.detections_dir} not found")
    if det.weights is None and det.detections_dir is None:
        raise ConfigError(
            f"{config.source}: detector: neither weights nor detections_dir is set "
            "(give --weights W or --detections DIR)"
        )
    for i, folder in enumerate(config.inputs.folders):
        if not folder.exists():
            raise ConfigError(f"{config.source}: input.folders[{i}]: {folder} not found")
    reid = config.tracker.reid
    if reid.startswith("onnx:") and not Path(reid[len("onnx:"):]).expanduser().is_file():
        raise ConfigError(f"{config.source}: tracker.reid: ONNX embedder {reid[len('onnx:'):]} not found")
    if reid in ("cnn", "resnet36") and config.tracker.reid_weights is None:
        raise ConfigError(f"{config.source}: tracker.reid_weights: --reid {reid} needs an embedder checkpoint")
    if config.tracker.reid_weights is not None and not config.tracker.reid_weights.is_file():
        raise ConfigError(f"{config.source}: tracker.reid_weights: file {config.tracker.reid_weights} not found")
