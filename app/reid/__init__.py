"""Appearance features for the tracker (paper section 4.3): ReID nets, their checkpoints, embedders, training.

- :mod:`app.reid.resnet36` / :mod:`app.reid.deepsort_cnn`: the Table 3 and Table 2 nets, built by
  :mod:`app.reid.network` from their layer tables.
- :mod:`app.reid.checkpoint`: the embedder checkpoint format; :mod:`app.reid.onnx_export`: to ONNX.
- :mod:`app.reid.embedder`: :class:`TorchEmbedder`, :class:`OnnxEmbedder` and :func:`load_embedder`, the
  :class:`app.track.embedder.Embedder` implementations; :mod:`app.reid.crops`: the shared crop batching.
- :mod:`app.reid.dataset`, :mod:`app.reid.losses`, :mod:`app.reid.train`, :mod:`app.reid.evaluate`: training
  on crops grouped by identity and rank-1 / mAP evaluation; :mod:`app.reid.demo`: the demo embedders (Table 2
  and Table 3 nets, width 8, ``DEMO_WEIGHTS``).
"""

from app.reid.embedder import OnnxEmbedder, TorchEmbedder, load_embedder

__all__ = ["OnnxEmbedder", "TorchEmbedder", "load_embedder"]
