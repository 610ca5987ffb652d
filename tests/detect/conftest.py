"""Fixtures of the detector tests: the official YOLOv5n checkpoint and its reference outputs (from ../shared)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _few_threads():
    """The test machine is shared: two intra-op threads at most."""
    before = torch.get_num_threads()
    torch.set_num_threads(min(2, before))
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def yolov5n_dir(shared_data: Path) -> Path:
    folder = shared_data / "weights" / "yolov5n-coco"
    if not (folder / "yolov5n.pt").is_file():
        pytest.skip(f"needs {folder / 'yolov5n.pt'}")
    return folder


@pytest.fixture(scope="session")
def yolov5n_pt(yolov5n_dir: Path) -> Path:
    return yolov5n_dir / "yolov5n.pt"


@pytest.fixture(scope="session")
def vehicle_detector(yolov5n_pt: Path):
    """Imported YOLOv5n in vehicle mode (COCO car, bus, truck -> 0, 1, 2), confidence 0.25, batches of 2."""
    from app.config import DetectorConfig
    from app.detect.detector import load_detector

    return load_detector(yolov5n_pt, DetectorConfig(conf_threshold=0.25, batch_size=2, precision="float32"))


@pytest.fixture(scope="session")
def expected(yolov5n_dir: Path) -> dict:
    """expected_detections.json: per case (``bus_square640`` ...) the reference boxes after NMS."""
    return json.loads((yolov5n_dir / "reference" / "expected_detections.json").read_text())


@pytest.fixture(scope="session")
def cases(expected: dict) -> list[str]:
    names = [k for k, v in expected.items() if isinstance(v, dict) and "image" in v]
    assert len(names) == 6, names
    return names
