"""ONNX Runtime in lanes: a detector loaded for two batches at once splits its threads between them, and two
threads detecting at once get exactly what one thread gets alone."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import app.detect.detector as detector_module
import app.detect.onnx_backend as onnx_backend
from app.config import DetectorConfig
from app.detect.detector import load_detector
from tests.detect.test_detect_onnx_cache import tiny_weights

ONNX = DetectorConfig(backend="onnx", conf_threshold=0.01)


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TRAFFIC_JOB_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(detector_module, "_EXPORTS", {})


def test_lanes_split_the_threads_and_one_lane_keeps_them(tmp_path, monkeypatch):
    monkeypatch.setattr(onnx_backend, "default_threads", lambda: 4)
    weights = tiny_weights(tmp_path / "tiny.pt", 5)
    two = load_detector(weights, ONNX, lanes=2)
    one = load_detector(weights, ONNX)
    assert two.lanes == 2 and two.backend.session.get_session_options().intra_op_num_threads == 2
    assert one.lanes == 1 and one.backend.session.get_session_options().intra_op_num_threads == 4
    monkeypatch.setattr(onnx_backend, "default_threads", lambda: 1)
    assert load_detector(weights, ONNX, lanes=2).lanes == 1  # one thread: nothing to split


def test_two_threads_detecting_at_once_get_what_one_thread_gets(tmp_path):
    weights = tiny_weights(tmp_path / "tiny.pt", 7)
    rng = np.random.default_rng(3)
    batches = [[rng.integers(0, 255, (96, 160, 3), dtype=np.uint8) for _ in range(2)] for _ in range(6)]
    serial = load_detector(weights, ONNX)
    expected = [serial.detect(batch) for batch in batches]
    lanes = load_detector(weights, ONNX, lanes=2)
    got: dict[int, list] = {}
    start = threading.Barrier(2)

    def lane(first: int) -> None:
        start.wait()
        for i in range(first, len(batches), 2):
            got[i] = lanes.detect(batches[i])

    threads = [threading.Thread(target=lane, args=(k,)) for k in (0, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sum(len(d.conf) for batch in expected for d in batch) > 0
    for i, batch in enumerate(expected):
        for want, have in zip(batch, got[i]):
            np.testing.assert_array_equal(have.xyxy, want.xyxy)
            np.testing.assert_array_equal(have.conf, want.conf)
            np.testing.assert_array_equal(have.cls, want.cls)
