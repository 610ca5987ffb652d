"""A detector scored on a split of a YOLO-txt dataset (validation during training, ``detector eval``).

The dataset format lives with training (:mod:`app.train.datasets`); the scoring is :mod:`app.evaluate.detection`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from app.config import DataConfig
from app.detect.detector import Detector
from app.evaluate.detection import GroundTruthBoxes, evaluate_detections
from app.train.datasets import YoloDataset, read_image
from app.values import Detections


def evaluate_detector(
    detector: Detector, data_yaml: Path | DataConfig, split: str = "val", batch_size: int = 8, progress: bool = False
) -> dict:
    """Run a loaded detector over a split of a YOLO-txt dataset and score it (:func:`evaluate_detections`).

    Detector classes are matched to the dataset's by name; classes the dataset lacks are dropped. For AP like
    YOLOv5's val, load the detector with a low confidence threshold (0.001) and IoU 0.6; at the paper's 0.5 the
    curves stop at that confidence.
    """
    dataset = YoloDataset(data_yaml, split)
    by_name = {n.lower(): i for i, n in enumerate(dataset.names)}
    to_dataset = np.array([by_name.get(n.lower(), -1) for n in detector.class_names] + [-1], np.int64)
    predictions, truth = [], []
    for start in tqdm(range(0, len(dataset), batch_size), desc=f"eval {split}", disable=not progress, leave=False):
        indices = range(start, min(start + batch_size, len(dataset)))
        images = [read_image(dataset.images[i]) for i in indices]
        for i, image, found in zip(indices, images, detector.detect(images)):
            cls = to_dataset[found.cls]  # unknown (-1) picks the trailing -1
            keep = cls >= 0
            predictions.append(Detections(found.xyxy[keep], found.conf[keep], cls[keep]))
            labels = dataset.labels[i]
            truth.append(GroundTruthBoxes.from_arrays(labels.xyxy(image.shape[1], image.shape[0]), labels.cls))
    return evaluate_detections(predictions, truth, dataset.names)
