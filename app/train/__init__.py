"""Training stage: datasets -> detector weights (this package) and ReID weights (:mod:`app.reid.train`).

Public API:

- :func:`app.train.datasets.read_data_yaml` / :class:`~app.train.datasets.YoloDataset`: YOLO-txt datasets
- :func:`app.train.convert.convert`: Pascal VOC XML or VisDrone-DET -> a YOLO-txt dataset with its DATA.yaml
- :func:`app.train.synthetic.synthetic_dataset`: a YOLO-txt dataset cut from rendered synthetic clips
- :func:`app.train.detector.train_detector`: train (or fine-tune, or resume) a detector -> ``best.pt``
- :mod:`app.train.make_demo_model`: the script that reproduces ``app/detect/weights/demo_yolov5n_aifi.pt``

Files, one concept each: ``datasets`` (YOLO txt), ``voc``, ``visdrone``, ``convert``, ``synthetic``,
``augment`` (mosaic, HSV, flip), ``loss`` (anchor matching, CIoU, BCE), ``ema``, ``schedule``, ``detector``
(the training loop and its checkpoints), ``init`` (starting weights), ``make_demo_model``.
"""
