"""Inference backends: the fused torch model (CPU or CUDA) here, ONNX Runtime on an exported graph in
:mod:`app.detect.onnx_backend` (which needs no torch).

A backend maps a letterboxed batch ``(B, H, W, 3)`` uint8 BGR (numpy) to the Detect head's raw map of each
level, ``(B, na * (5 + nc), ny, nx)`` float32 numpy (see :class:`app.detect.head.Detect`), which
:mod:`app.detect.decode` turns into boxes with the backend's ``geometry``; conversion to RGB in [0, 1] happens
inside, where it is cheapest. ``raw`` gives the whole decoded Detect output, for comparisons.
"""

from __future__ import annotations

import numpy as np
import torch

from app.detect.decode import HeadGeometry, decode_all
from app.detect.model import YoloV5
from app.detect.onednn import use_onednn


def bgr_batch_to_input(batch: np.ndarray, device: torch.device | str = "cpu") -> torch.Tensor:
    """``(B, H, W, 3)`` uint8 BGR -> ``(B, 3, H, W)`` float32 RGB / 255, laid out channels-last in memory."""
    x = torch.from_numpy(batch).to(device, non_blocking=True)
    return x.flip(-1).permute(0, 3, 1, 2).float().div_(255.0)


class TorchBackend:
    """The model, BatchNorm folded, in eval mode on ``device``.

    ``channels_last`` stores activations NHWC (no layout reorders around oneDNN convolutions on CPU);
    ``onednn`` runs each Conv-SiLU as one oneDNN kernel with weights reordered once per input shape (CPU only,
    :mod:`app.detect.onednn`; float32 only). ``dtype`` bfloat16 or float16 runs the network in that type but the
    Detect head's 1x1 convolutions and box decoding in float32, so box coordinates keep float32 resolution
    (bfloat16 alone would round a 600 px coordinate to 4 px).
    """

    name = "torch"

    def __init__(
        self,
        model: YoloV5,
        device: torch.device,
        channels_last: bool = True,
        onednn: bool = True,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        if dtype == torch.float16 and device.type != "cuda":
            raise ValueError("float16 inference needs a CUDA device")
        self.device = device
        self.channels_last = channels_last
        self.dtype = dtype
        model = model.fuse().to(device, dtype)
        model.layers[-1].float()  # the Detect head
        # Module.to takes memory_format (its docstring says so); torch's overloads of it leave the keyword out.
        self.model = model.to(memory_format=torch.channels_last) if channels_last else model  # type: ignore[call-overload]
        self.geometry = HeadGeometry.of(model.head)
        if onednn and device.type == "cpu" and dtype == torch.float32:
            use_onednn(self.model)

    def __call__(self, batch: np.ndarray) -> list[np.ndarray]:
        return self._run(bgr_batch_to_input(batch, self.device))

    def maps(self, inputs: np.ndarray) -> list[np.ndarray]:
        """``(B, 3, H, W)`` float32 network input (RGB in [0, 1]) -> the head's raw maps."""
        return self._run(torch.from_numpy(np.ascontiguousarray(inputs, np.float32)).to(self.device))

    def raw(self, inputs: np.ndarray) -> np.ndarray:
        """``(B, 3, H, W)`` float32 network input -> ``(B, N, 5 + nc)`` numpy."""
        return decode_all(self.maps(inputs), self.geometry)

    @torch.inference_mode()
    def _run(self, x: torch.Tensor) -> list[np.ndarray]:
        x = x.to(self.dtype).contiguous(
            memory_format=torch.channels_last if self.channels_last else torch.contiguous_format
        )
        return [m.float().cpu().numpy() for m in self.model(x)]
