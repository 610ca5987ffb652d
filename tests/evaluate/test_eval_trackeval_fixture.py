"""Every metric on the motmetrics TUD fixture against TrackEval 1.3.0's figures (EXPECTED_METRICS.json)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.common.motfile import read_mot
from app.evaluate.mot import COMBINED, METRIC_KEYS, combine, evaluate_dirs, evaluate_sequence, score_sequence

SEQUENCES = ("TUD-Campus", "TUD-Stadtmitte")
JSON_KEY = {"HOTA": "HOTA(mean over alphas)"}


@pytest.fixture(scope="module")
def fixture_dir(shared_data: Path) -> Path:
    return shared_data / "motmetrics-fixture"


@pytest.fixture(scope="module")
def expected(fixture_dir: Path) -> dict:
    return json.loads((fixture_dir / "EXPECTED_METRICS.json").read_text())


def assert_matches(got: dict, want: dict) -> None:
    assert set(got) == set(METRIC_KEYS)
    # The json lists every key we report (HOTA under its long name); none may be skipped silently.
    assert {JSON_KEY.get(k, k) for k in METRIC_KEYS} == set(want)
    want = {k: want[JSON_KEY.get(k, k)] for k in METRIC_KEYS}
    wrong = {k: (got[k], want[k]) for k in METRIC_KEYS if abs(got[k] - want[k]) > 1e-3}
    assert not wrong, f"metric: (ours, TrackEval) {wrong}"


@pytest.mark.parametrize("sequence", SEQUENCES)
def test_sequence_matches_trackeval(fixture_dir: Path, expected: dict, sequence: str) -> None:
    got = evaluate_sequence(read_mot(fixture_dir / sequence / "gt.txt"), read_mot(fixture_dir / sequence / "test.txt"))
    assert_matches(got, expected[sequence])


def test_combined_matches_trackeval(fixture_dir: Path, expected: dict) -> None:
    parts = [
        score_sequence(read_mot(fixture_dir / s / "gt.txt"), read_mot(fixture_dir / s / "test.txt")) for s in SEQUENCES
    ]
    assert_matches(combine(parts), expected["COMBINED"])


def test_evaluate_dirs_on_fixture_folder(fixture_dir: Path, expected: dict) -> None:
    # The fixture folder also holds LICENSE/SOURCE .txt notes and an iotest/ folder without gt: neither is a sequence.
    results = evaluate_dirs(fixture_dir, fixture_dir)
    assert list(results) == [*SEQUENCES, COMBINED]
    for name in results:
        assert_matches(results[name], expected[name])
    # Counts stay ints, so that the CLI's --json prints 7, not 7.0.
    assert all(isinstance(results[COMBINED][k], int) for k in ("CLR_TP", "IDSW", "MT", "Frag", "IDTP"))
