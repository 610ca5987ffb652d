"""Shared fixtures. Tests that need the third-party data in ../shared skip with a reason when it is absent."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
TESTS = Path(__file__).resolve().parent

WHOLE_RUNS = (
    "reliability/test_rel_bad_config.py",
    "reliability/test_rel_bad_files.py",
    "reliability/test_rel_bad_inputs.py",
    "reliability/test_rel_concurrency.py",
    "reliability/test_rel_disk_full.py",
    "reliability/test_rel_kill.py",
    "reliability/test_rel_nightly_wrapper.py",
    "reliability/test_rel_signals.py",
    "reliability/test_rel_status.py",
    "reliability/test_rel_workers.py",
    "scale/test_scale_executors.py",
    "classify/test_classify_flow.py",
    "job/test_reanalysis.py",
    "ui/test_ui_browser.py",
)
"""Modules whose tests run whole jobs in subprocesses (kills, signals, a Ray cluster, re-analysis) or drive a
browser: about 7 of the suite's 14 serial minutes. They are marked ``slow`` with the detector training: CI runs
them, the development loop (``pytest -m "not slow"``) does not."""


FIRST = "train/test_train_slow.py"
"""The longest test (about two minutes of one worker) runs first, so that under ``-n 2 --dist worksteal`` the
other worker has the rest of the suite to work through meanwhile instead of waiting for it at the end."""


def _relative(item: pytest.Item) -> str:
    return item.path.relative_to(TESTS).as_posix() if item.path.is_relative_to(TESTS) else ""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if _relative(item) in WHOLE_RUNS:
            item.add_marker(pytest.mark.slow)
    items.sort(key=lambda item: _relative(item) != FIRST)


@pytest.fixture(scope="session", autouse=True)
def onnx_cache_dir(tmp_path_factory: pytest.TempPathFactory):
    """ONNX exports (app.detect.onnx_cache) go to a folder of this session, never to the user's ~/.cache; the
    subprocesses tests start inherit it."""
    with pytest.MonkeyPatch.context() as patch:
        folder = tmp_path_factory.mktemp("cache")
        patch.setenv("TRAFFIC_JOB_CACHE_DIR", str(folder))
        yield folder


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The read-only ../shared folder beside the checkout (skips the test when absent)."""
    if not (SHARED / "data").is_dir():
        pytest.skip(f"needs the shared test data at {SHARED} (not part of a user checkout)")
    return SHARED


@pytest.fixture(scope="session")
def shared_data(shared_dir: Path) -> Path:
    return shared_dir / "data"
