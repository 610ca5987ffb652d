"""Import official YOLOv5 v6/v7 ``.pt`` checkpoints without running code from them.

An official checkpoint is a torch zip file whose ``data.pkl`` pickles the whole ``models.yolo.Model`` object
tree. Instead of ``torch.load`` (which would import the yolov5 package and let the pickle call anything), a
restricted :class:`pickle.Unpickler` resolves only an allow-list of global names, each to an inert stand-in
that just records the state pickle gives it; tensor storages are read from the zip's ``data/`` entries through
``persistent_load``. Any other global (``os.system``, ``builtins.eval``, ...) stops the load with a
:class:`WeightsError`. The recorded module tree is then checked against our YOLOv5 layer table and its tensors
are mapped onto our state dict.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from app.common.files import file_sha256
from app.detect.architectures import SIZES, YOLOV5_LAYERS, Layer
from app.detect.blocks import BN_EPS
from app.detect.checkpoint import DetectorCheckpoint, build_model_from_checkpoint
from app.errors import WeightsError


class StandInModule:
    """Inert replacement for a pickled ``nn.Module``: keeps the pickled ``__dict__`` as ``state``, nothing else."""

    qualname = "?"

    def __init__(self, *args: object, **kwargs: object) -> None:
        self.state: dict = {}

    def __setstate__(self, state: object) -> None:
        self.state = state if isinstance(state, dict) else {}


class Inert:
    """Replacement for harmless metadata objects (numpy scalars in ``best_fitness``): ignores all it is given."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        pass

    def __setstate__(self, state: object) -> None:
        pass


class StorageType:
    """Stand-in for ``torch.HalfStorage`` and friends: only says which dtype the bytes hold."""

    def __init__(self, dtype: torch.dtype) -> None:
        self.dtype = dtype


_STORAGE_DTYPES = {
    "HalfStorage": torch.float16, "FloatStorage": torch.float32, "DoubleStorage": torch.float64,
    "BFloat16Storage": torch.bfloat16, "LongStorage": torch.int64, "IntStorage": torch.int32,
    "ShortStorage": torch.int16, "CharStorage": torch.int8, "ByteStorage": torch.uint8, "BoolStorage": torch.bool,
}  # fmt: skip

_YOLOV5_MODULES = {
    "models.yolo": ("Model", "DetectionModel", "Detect", "Segment", "SegmentationModel", "ClassificationModel"),
    "models.common": (
        "Conv", "DWConv", "Bottleneck", "BottleneckCSP", "C3", "C3TR", "C3SPP", "C3Ghost", "C3x", "SPP", "SPPF",
        "Focus", "Concat", "Contract", "Expand", "GhostConv", "GhostBottleneck", "CrossConv", "TransformerLayer",
        "TransformerBlock", "DWConvTranspose2d", "Proto", "Classify",
    ),
    "torch.nn.modules.conv": ("Conv2d", "ConvTranspose2d"),
    "torch.nn.modules.batchnorm": ("BatchNorm2d",),
    "torch.nn.modules.activation": ("SiLU", "ReLU", "LeakyReLU", "Hardswish", "Sigmoid", "MultiheadAttention"),
    "torch.nn.modules.pooling": ("MaxPool2d", "AdaptiveAvgPool2d"),
    "torch.nn.modules.upsampling": ("Upsample",),
    "torch.nn.modules.container": ("Sequential", "ModuleList"),
    "torch.nn.modules.linear": ("Linear", "Identity", "NonDynamicallyQuantizableLinear"),
    "torch.nn.modules.dropout": ("Dropout",),
    "torch.nn.modules.normalization": ("LayerNorm",),
}  # fmt: skip
"""Module classes of the YOLOv5 family that may appear in the tree; each becomes a :class:`StandInModule`."""


def _rebuild_tensor(storage, storage_offset, size, stride, requires_grad=False, backward_hooks=None, *extra):
    """Our own ``torch._utils._rebuild_tensor_v2``: a strided view into the storage's flat tensor."""
    if not isinstance(storage, torch.Tensor) or not all(isinstance(v, int) for v in (storage_offset, *size, *stride)):
        raise pickle.UnpicklingError("malformed tensor record")
    if len(size) and storage_offset + sum((s - 1) * st for s, st in zip(size, stride)) >= storage.numel():
        raise pickle.UnpicklingError("tensor reaches past the end of its storage")
    return torch.as_strided(storage, tuple(size), tuple(stride), storage_offset)


def _rebuild_parameter(data, requires_grad=False, backward_hooks=None, *extra):
    """``nn.Parameter`` is not needed to read weights: the tensor itself."""
    if not isinstance(data, torch.Tensor):
        raise pickle.UnpicklingError("malformed parameter record")
    return data


def _allow_list() -> dict[tuple[str, str], object]:
    allowed: dict[tuple[str, str], object] = {
        ("collections", "OrderedDict"): OrderedDict,
        ("builtins", "set"): set,
        ("__builtin__", "set"): set,
        ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
        ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
        ("numpy.core.multiarray", "scalar"): Inert,
        ("numpy._core.multiarray", "scalar"): Inert,
        ("numpy", "dtype"): Inert,
    }
    for name, dtype in _STORAGE_DTYPES.items():
        allowed[("torch", name)] = StorageType(dtype)
    for module, names in _YOLOV5_MODULES.items():
        for name in names:
            allowed[(module, name)] = type(name, (StandInModule,), {"qualname": f"{module}.{name}"})
    return allowed


_ALLOWED = _allow_list()


class RestrictedUnpickler(pickle.Unpickler):
    """Resolves only :data:`_ALLOWED` globals; storages come from ``<prefix>data/<key>`` entries of the zip."""

    def __init__(self, data: bytes, archive: zipfile.ZipFile, prefix: str) -> None:
        super().__init__(io.BytesIO(data))
        self.archive = archive
        self.prefix = prefix
        self.storages: dict[str, torch.Tensor] = {}

    def find_class(self, module: str, name: str) -> object:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a weights file") from None

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) >= 5 and pid[0] == "storage" and isinstance(pid[1], StorageType)):
            raise pickle.UnpicklingError(f"unexpected persistent id {str(pid)[:60]}")
        storage_type, key, numel = pid[1], str(pid[2]), pid[4]
        if key not in self.storages:
            raw = self.archive.read(f"{self.prefix}data/{key}")
            itemsize = torch.empty(0, dtype=storage_type.dtype).element_size()
            if not isinstance(numel, int) or len(raw) != numel * itemsize:
                raise pickle.UnpicklingError(f"storage {key} holds {len(raw)} bytes, expected {numel} x {itemsize}")
            flat = torch.frombuffer(bytearray(raw), dtype=torch.uint8) if raw else torch.empty(0, dtype=torch.uint8)
            self.storages[key] = flat.view(storage_type.dtype)
        return self.storages[key]


def unpickle_checkpoint(path: Path) -> dict:
    """The checkpoint dict with stand-ins for modules. WeightsError for unsafe, truncated or foreign files."""
    try:
        with zipfile.ZipFile(path) as archive:
            pickles = [n for n in archive.namelist() if n.endswith("data.pkl")]
            if len(pickles) != 1:
                raise WeightsError(f"{path}: not a PyTorch checkpoint (no single data.pkl inside)")
            prefix = pickles[0][: -len("data.pkl")]
            result = RestrictedUnpickler(archive.read(pickles[0]), archive, prefix).load()
    except WeightsError:
        raise
    except pickle.UnpicklingError as exc:
        raise WeightsError(f"{path}: refused to load: {exc}") from None
    except (zipfile.BadZipFile, KeyError, EOFError, OSError, ValueError, RuntimeError, TypeError) as exc:
        raise WeightsError(f"{path}: corrupt or truncated checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(result, dict):
        raise WeightsError(f"{path}: not a YOLOv5 checkpoint (top level is {type(result).__name__}, not a dict)")
    return result


def module_tensors(module: StandInModule, prefix: str = "") -> dict[str, torch.Tensor]:
    """``state_dict()`` of a stand-in tree: parameters and persistent buffers by dotted path."""
    state = module.state
    tensors: dict[str, torch.Tensor] = {}
    transient = state.get("_non_persistent_buffers_set") or set()
    for kind in ("_parameters", "_buffers"):
        for name, value in (state.get(kind) or {}).items():
            if isinstance(value, torch.Tensor) and name not in transient:
                tensors[prefix + name] = value
    for name, child in (state.get("_modules") or {}).items():
        if isinstance(child, StandInModule):
            tensors.update(module_tensors(child, f"{prefix}{name}."))
    return tensors


def batchnorm_eps(module: StandInModule) -> set[float | None]:
    """The distinct ``eps`` of every BatchNorm2d in a stand-in tree (YOLOv5 uses 1e-3 throughout; None for one
    saved without)."""
    found = {module.state.get("eps")} if module.qualname.endswith("BatchNorm2d") else set()
    for child in (module.state.get("_modules") or {}).values():
        if isinstance(child, StandInModule):
            found |= batchnorm_eps(child)
    return found


def _normalise_row(row: list[Any]) -> Layer:
    """A yaml row ``[from, number, module, args]`` in our table's terms, for comparison with ours."""
    source, repeats, block, args = row
    block = str(block).replace("nn.", "")
    source = tuple(source) if isinstance(source, list) else source
    if block == "Upsample":
        args = (int(args[1]),) if str(args[2]) == "nearest" else ("unsupported", *args)
    elif block == "Detect":
        args = ()
    return Layer(source, int(repeats), block, tuple(args))


def identify_architecture(yaml: dict, path: Path) -> str:
    """Name of our architecture the official yaml describes; WeightsError for any other network."""
    try:
        rows = [_normalise_row(r) for r in (*yaml["backbone"], *yaml["head"])]
        depth, width = float(yaml["depth_multiple"]), float(yaml["width_multiple"])
    except (KeyError, TypeError, ValueError, IndexError):
        raise WeightsError(f"{path}: model has no readable YOLOv5 layer table") from None
    for i, (theirs, ours) in enumerate(zip(rows, YOLOV5_LAYERS)):
        if theirs != ours:
            raise WeightsError(
                f"{path}: unsupported architecture: layer {i} is {theirs.block}{list(theirs.args)}, "
                f"YOLOv5 v6/v7 has {ours.block}{list(ours.args)}"
            )
    if len(rows) != len(YOLOV5_LAYERS):
        raise WeightsError(
            f"{path}: unsupported architecture: {len(rows)} layers, YOLOv5 v6/v7 has {len(YOLOV5_LAYERS)}"
        )
    for size, multiples in SIZES.items():
        if np.allclose(multiples, (depth, width)):
            return f"yolov5{size}"
    raise WeightsError(f"{path}: unsupported YOLOv5 size: depth {depth}, width {width} (known: n, s, m, l, x)")


def import_yolov5(path: Path) -> DetectorCheckpoint:
    """Read an official YOLOv5 v6/v7 checkpoint into our format (float32, unfused, anchors in pixels)."""
    path = Path(path)
    checkpoint = unpickle_checkpoint(path)
    model = checkpoint.get("ema") or checkpoint.get("model")
    if not isinstance(model, StandInModule) or not model.qualname.startswith("models.yolo."):
        raise WeightsError(f"{path}: no YOLOv5 model inside (keys: {', '.join(map(str, checkpoint))})")
    yaml = model.state.get("yaml")
    if not isinstance(yaml, dict):
        raise WeightsError(f"{path}: model has no layer table (yaml)")
    arch = identify_architecture(yaml, path)
    names = model.state.get("names")
    names = [names[k] for k in sorted(names)] if isinstance(names, dict) else names
    nc = model.state.get("nc", yaml.get("nc"))
    if not isinstance(names, (list, tuple)) or len(names) != nc:
        raise WeightsError(f"{path}: class names do not match the model's {nc} classes")
    stride = model.state.get("stride")
    if not isinstance(stride, torch.Tensor) or stride.float().tolist() != [8.0, 16.0, 32.0]:
        raise WeightsError(f"{path}: unsupported YOLOv5 strides {stride} (P3-P5 models have 8, 16, 32)")
    if batchnorm_eps(model) - {BN_EPS}:
        raise WeightsError(f"{path}: BatchNorm eps {sorted(map(str, batchnorm_eps(model)))}, YOLOv5 uses {BN_EPS}")
    state = _map_state(module_tensors(model), stride.float(), path)
    imported = DetectorCheckpoint(
        arch, tuple(str(n) for n in names), 640, state,
        {"source": "yolov5", "source_file": path.name, "source_sha256": file_sha256(path),
         "source_date": str(checkpoint.get("date") or "")},
    )  # fmt: skip
    build_model_from_checkpoint(imported, path)  # raises WeightsError when a tensor does not fit
    return imported


def _map_state(theirs: dict[str, torch.Tensor], strides: torch.Tensor, path: Path) -> dict[str, torch.Tensor]:
    """``model.<i>.<rest>`` -> ``layers.<i>.<rest>`` in float32; Detect anchors from grid units to pixels."""
    detect = len(YOLOV5_LAYERS) - 1
    ours: dict[str, torch.Tensor] = {}
    for key, tensor in theirs.items():
        if not key.startswith("model.") or key.endswith(("anchor_grid", ".grid")):
            continue  # cached grids of old versions are recomputed
        tensor = tensor.float() if tensor.is_floating_point() else tensor.clone()
        if key == f"model.{detect}.anchors":
            if tensor.shape != (3, 3, 2):
                raise WeightsError(f"{path}: Detect anchors have shape {tuple(tensor.shape)}, expected (3, 3, 2)")
            tensor = tensor * strides.view(-1, 1, 1)  # YOLOv5 stores anchors divided by each level's stride
        ours["layers." + key[len("model.") :]] = tensor
    return ours
