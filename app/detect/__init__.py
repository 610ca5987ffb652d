"""Detection stage: frames -> Detections(xyxy, conf, cls), with YOLOv5 (+AIFI) written in this project.

Public API (import from the modules, so that ``app.detect.precomputed`` stays free of torch):

- :func:`app.detect.detector.load_detector` -> :class:`app.detect.detector.Detector` (``detect(images)``)
- :func:`app.detect.onnx_export.export_onnx` -> an ``.onnx`` file ONNX Runtime runs
- :func:`app.detect.source.detect_source` -> MOTChallenge det files for a video or image folder
- :func:`app.detect.checkpoint.read_weights` / :func:`~app.detect.checkpoint.save_checkpoint` (weights I/O)

Files, one concept each: ``blocks`` (Conv, C3, SPPF), ``aifi``, ``head`` (Detect), ``architectures`` (layer
tables), ``model`` (assembly), ``letterbox``, ``nms``, ``classmap``, ``checkpoint``, ``yolov5_import``,
``backends``, ``onnx_export``, ``detector``, ``source``, ``precomputed`` (det files instead of a model).
"""
