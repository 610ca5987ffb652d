"""The detector as the job sees it: BGR frames of any size in, vehicle :class:`Detections` in source pixels out.

    detector = load_detector(Path("yolov5s-aifi.pt"), DetectorConfig(conf_threshold=0.5))
    dets = detector.detect([frame_bgr])[0]   # Detections(xyxy (N, 4), conf (N,), cls (N,))

Per batch: letterbox every image (rect, multiple of 32, pad 114), stack images of the same input shape, run the
backend (torch or ONNX Runtime) to the head's raw maps, decode the rows whose objectness is above the
confidence threshold (:mod:`app.detect.decode`), keep those whose best class maps to a vehicle, class-aware
NMS, boxes back to source pixels.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from app.common.files import file_sha256
from app.common.stage_clock import StageClock
from app.config import DetectorConfig
from app.detect.classmap import ClassMap
from app.detect.decode import HeadGeometry, candidate_rows
from app.detect.letterbox import InputWindow, Letterbox, Region
from app.detect.nms import Boxes, merge_sizes, suppress
from app.detect.onnx_backend import OnnxBackend
from app.detect.runtime import Runtime, choose_runtime
from app.detect.weights_check import check_weights_file
from app.errors import ConfigError, WeightsError
from app.values import Detections

if TYPE_CHECKING:  # torch is imported only where it runs the network or builds the model to export
    import torch

    from app.detect.backends import TorchBackend

STRIDE = 32


class Detector:
    """A loaded detector. ``class_names``: names of the output class ids; ``model_sha256``: hash of the weights
    file (the job's idempotence key); ``backend``: :class:`TorchBackend` or :class:`OnnxBackend`; ``runtime``:
    which backend and arithmetic were chosen, and why; ``clock``: seconds spent in preprocess (letterbox),
    detector (the network) and postprocess (NMS, boxes back to source pixels)."""

    def __init__(
        self,
        backend: TorchBackend | OnnxBackend,
        class_map: ClassMap,
        model_sha256: str,
        config: DetectorConfig,
        rect: bool = True,
        runtime: Runtime | None = None,
    ) -> None:
        if config.img_size is None:
            raise ValueError("Detector needs config.img_size (load_detector sets the weights' own)")
        if backend.geometry is None:
            raise ValueError("Detector needs a backend that knows the Detect head's geometry")
        self.backend = backend
        self.img_size: int = config.img_size
        self.geometry: HeadGeometry = backend.geometry
        self.class_map = class_map
        self.model_sha256 = model_sha256
        self.config = config
        self.rect = rect
        self.runtime = runtime
        self._to_output = class_map.to_output
        self.clock = StageClock()

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.class_map.names

    @property
    def lanes(self) -> int:
        """How many calls of :meth:`detect` may run at once (the backend's ``lanes``; torch's own threads are the
        whole process's, so one with torch)."""
        return int(getattr(self.backend, "lanes", 1))

    def detect(self, images: list[np.ndarray], region: Region | None = None) -> list[Detections]:
        """Detections of each ``(H, W, 3)`` uint8 BGR image (sizes may differ), class ids in ``class_names``.

        ``region`` (fractions of each image, :class:`app.detect.letterbox.Region`): run the network on that part
        of the letterboxed input only, widened to the stride grid (:meth:`Letterbox.window`), so an object inside
        it meets the same pixels at the same scale as in the whole input; boxes come back in source pixels.
        With ``own_size`` an image smaller than ``img_size`` is also run at its own size (:func:`own_size`): each
        size's boxes after its own NMS, then one box of a vehicle both sizes found (:func:`app.detect.nms.merge_sizes`).
        """
        found = self._candidates(images, [self.img_size] * len(images), region)
        extra = {}
        if self.config.own_size:
            sizes = {i: own_size(im.shape[:2]) for i, im in enumerate(images)}
            smaller = [i for i, size in sizes.items() if size < self.img_size]
            again = self._candidates([images[i] for i in smaller], [sizes[i] for i in smaller], region)
            extra = dict(zip(smaller, again))
        results = []
        with self.clock("postprocess"):
            for i, (candidates, box, window) in enumerate(found):
                if i in extra:
                    results.append(self._merged([(candidates, box, window), extra[i]]))
                else:
                    results.append(self._postprocess(candidates, box, window))
        return results

    def _candidates(
        self, images: list[np.ndarray], sizes: list[int], region: Region | None
    ) -> list[tuple[np.ndarray, Letterbox, InputWindow]]:
        """Per image: its decoded rows above the confidence threshold (window pixels) at its letterbox size, that
        letterbox and the window of it the network ran on; images of one input shape run as batches."""
        boxes = [Letterbox.fit(im.shape[:2], size, STRIDE, self.rect) for im, size in zip(images, sizes)]
        windows = [box.window(region, STRIDE) for box in boxes]
        groups: dict[InputWindow, list[int]] = defaultdict(list)
        for i, window in enumerate(windows):
            groups[window].append(i)
        results: dict[int, tuple[np.ndarray, Letterbox, InputWindow]] = {}
        step = max(1, self.config.batch_size)
        for window, indices in groups.items():
            for start in range(0, len(indices), step):
                chunk = indices[start : start + step]
                with self.clock("preprocess"):
                    batch = np.stack([window.crop(boxes[i].apply(images[i])) for i in chunk])
                with self.clock("detector"):
                    maps = self.backend(batch)
                with self.clock("postprocess"):
                    rows = candidate_rows(maps, self.geometry, self.config.conf_threshold)
                    for candidates, i in zip(rows, chunk):
                        results[i] = (candidates, boxes[i], window)
        return [results[i] for i in range(len(images))]

    def _postprocess(self, candidates: np.ndarray, box: Letterbox, window: InputWindow) -> Detections:
        found = self._source_boxes(candidates, box, window)
        return Detections.from_arrays(found.xyxy, found.conf, self._to_output[found.cls])

    def _source_boxes(self, candidates: np.ndarray, box: Letterbox, window: InputWindow) -> Boxes:
        """One image's boxes at one letterbox size after NMS, in source pixels."""
        found = suppress(candidates, self.config.conf_threshold, self.config.iou_threshold, self.class_map.kept)
        return Boxes(box.boxes_to_source(window.to_input(found.xyxy)), found.conf, found.cls)

    def _merged(self, sizes: list[tuple[np.ndarray, Letterbox, InputWindow]]) -> Detections:
        """One image's boxes at several letterbox sizes, each size's after its NMS, as one set
        (:func:`app.detect.nms.merge_sizes`)."""
        found = merge_sizes([self._source_boxes(*size) for size in sizes], self.config.iou_threshold)
        return Detections.from_arrays(found.xyxy, found.conf, self._to_output[found.cls])

    def raw(self, inputs: np.ndarray) -> np.ndarray:
        """The raw Detect output ``(B, N, 5 + nc)`` for a ``(B, 3, H, W)`` float32 network input (RGB in [0, 1])."""
        return self.backend.raw(inputs)


def own_size(shape: tuple[int, int]) -> int:
    """The letterbox size of an ``(H, W)`` image at about its own scale: its longer side rounded up to the stride
    (320 x 240 runs at scale 1, 330 x 250 is enlarged 1.07 times)."""
    return int(np.ceil(max(shape) / STRIDE)) * STRIDE


def resolve_device(config: DetectorConfig) -> torch.device:
    """The torch device ``config.device`` names; ConfigError when it is not one, or is CUDA where there is none."""
    import torch

    try:
        device = torch.device(config.device)
    except RuntimeError:
        raise ConfigError(f"detector.device: {config.device!r} is not a torch device (cpu, cuda, cuda:1)") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"detector.device: {config.device!r} asked for, but CUDA is not available here")
    return device


def load_detector(
    weights: Path,
    config: DetectorConfig,
    *,
    raw_classes: bool = False,
    van_from: str | None = None,
    rect: bool = True,
    channels_last: bool | None = None,
    lanes: int = 1,
) -> Detector:
    """Load ``weights`` (our checkpoint, an official YOLOv5 ``.pt``, or an exported ``.onnx``) for inference.

    config.backend and config.precision pick what runs the network (:func:`app.detect.runtime.choose_runtime`;
    ``auto``: bfloat16 torch on a CPU that has it, else float32 ONNX Runtime where installed); a ``.pt`` is
    exported for ONNX Runtime once and then taken from the disk cache (:mod:`app.detect.onnx_cache`), an
    ``.onnx`` file always runs on it. ``raw_classes`` keeps the model's own classes instead of
    mapping them to vehicles; ``van_from`` names the model class counted as van (default ``config.van_from``,
    and ``config.extra_classes`` keeps two-wheelers); ``rect=False`` letterboxes to
    the full square; ``channels_last`` defaults to True on CPU; ``lanes``: batches the caller will detect at once
    from that many threads (ONNX Runtime on a CPU splits its threads among them, see
    :data:`app.detect.onnx_backend.LANES`; 1 for a caller that detects one batch at a time). Raises WeightsError
    naming the file.
    """
    if weights is None:
        raise ConfigError("detector.weights: no weights file given")
    weights = Path(weights)
    device = _CPU if config.device == "cpu" else resolve_device(config)
    runtime = choose_runtime(config, device, onnx_file=weights.suffix == ".onnx")
    check_weights_file(weights)
    model_sha256 = file_sha256(weights)
    backend: TorchBackend | OnnxBackend
    if weights.suffix == ".onnx":
        backend, names = _onnx_file_backend(weights, device, lanes)
        config = _at_trained_size(config, int(backend.metadata.get("img_size", 640)))
    elif runtime.backend == "onnx":
        backend = OnnxBackend(_exported(weights, model_sha256, config.img_size), device, lanes=lanes)
        names = backend.class_names
        config = _at_trained_size(config, int(backend.metadata["img_size"]))
    else:
        from app.detect.backends import TorchBackend
        from app.detect.checkpoint import build_model_from_checkpoint
        from app.detect.weights_file import read_weights

        checkpoint = read_weights(weights)
        model = build_model_from_checkpoint(checkpoint, weights)
        names = checkpoint.class_names
        config = _at_trained_size(config, int(checkpoint.img_size))
        nhwc = device.type == "cpu" if channels_last is None else channels_last
        backend = TorchBackend(model, resolve_device(config), nhwc, dtype=runtime.dtype)
    try:
        class_map = (
            ClassMap.identity(names)
            if raw_classes
            else ClassMap.vehicles(
                names, van_from if van_from is not None else config.van_from, tuple(config.extra_classes)
            )
        )
    except ValueError as exc:
        raise WeightsError(f"{weights}: {exc}") from None
    return Detector(backend, class_map, model_sha256, config, rect, runtime)


_EXPORTS: dict[tuple[str, int | None], bytes] = {}
"""This process's exported graphs by (weights sha256, input size asked for), before the disk cache
(:mod:`app.detect.onnx_cache`): tests and benchmarks load the same weights many times."""


def _exported(weights: Path, weights_sha256: str, img_size: int | None) -> bytes:
    """The ONNX graph of ``weights`` at ``img_size`` (None: the size they were trained at), from the disk cache
    when an earlier run exported it; otherwise read, built and exported here (seconds), and stored."""
    from app.detect.onnx_cache import cached_graph, export_key

    def export() -> bytes:  # torch and onnx are imported only here, on a cache miss
        from app.detect.checkpoint import build_model_from_checkpoint
        from app.detect.onnx_export import export_model_onnx, onnx_metadata
        from app.detect.weights_file import read_weights

        checkpoint = read_weights(weights)
        model = build_model_from_checkpoint(checkpoint, weights)
        size = img_size if img_size is not None else int(checkpoint.img_size)
        meta = onnx_metadata(checkpoint.architecture, checkpoint.class_names, size, weights_sha256)
        return export_model_onnx(model.fuse(), size, meta)

    key = (weights_sha256, img_size)
    if key not in _EXPORTS:
        if len(_EXPORTS) >= 4:
            _EXPORTS.pop(next(iter(_EXPORTS)))
        _EXPORTS[key] = cached_graph(export_key(weights_sha256, img_size), export)
    return _EXPORTS[key]


def _at_trained_size(config: DetectorConfig, trained_size: int) -> DetectorConfig:
    """``config`` with the weights' own input size when the job set none: a model letterboxed far from its
    training size finds little (the 256 px demo model at 640: AP50 0.05)."""
    return config if config.img_size is not None else dataclasses.replace(config, img_size=trained_size)


class _Cpu:
    """``torch.device("cpu")`` as far as choosing a runtime and ONNX Runtime look at it (its ``type``), so that a
    detector on ONNX Runtime is loaded without importing torch; the torch backend resolves the real device."""

    type = "cpu"


_CPU = _Cpu()


def _onnx_file_backend(path: Path, device: torch.device | _Cpu, lanes: int = 1) -> tuple[OnnxBackend, tuple[str, ...]]:
    if not path.is_file():
        raise WeightsError(f"{path}: weights file not found")
    try:
        backend = OnnxBackend(path, device, lanes=lanes)
        names = backend.class_names
    except KeyError:
        raise WeightsError(f"{path}: ONNX file lacks traffic-job metadata (export it with export-onnx)") from None
    except Exception as exc:  # onnxruntime raises its own exception types for unreadable graphs
        raise WeightsError(f"{path}: cannot load ONNX graph ({type(exc).__name__}: {str(exc)[:160]})") from None
    if backend.geometry is None:
        raise WeightsError(f"{path}: exported by an earlier traffic-job, whose graph decoded the boxes; export it "
                           "again with `traffic-job export-onnx`")  # fmt: skip
    return backend, names
