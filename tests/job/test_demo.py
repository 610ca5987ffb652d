"""``traffic-job demo --out DIR`` never deletes a folder it did not make."""

from __future__ import annotations

import pytest

from app.errors import ConfigError
from app.job.demo import MARKER, run_demo


def test_a_non_empty_folder_of_ones_own_is_refused_and_kept(tmp_path):
    (tmp_path / "thesis.tex").write_text("years of work")
    with pytest.raises(ConfigError, match=r"--out: .* is not empty and was not made by the demo"):
        run_demo(tmp_path, duration_s=1.0, detector="noisy-gt", progress=False)
    assert (tmp_path / "thesis.tex").read_text() == "years of work"
    assert not (tmp_path / MARKER).exists()


def test_an_earlier_demos_folder_is_replaced(tmp_path):
    out = tmp_path / "demo-out"
    first = run_demo(out, duration_s=1.0, detector="noisy-gt", progress=False)
    (out / "leftover.txt").write_text("from the first demo")
    second = run_demo(out, duration_s=1.0, detector="noisy-gt", progress=False)
    assert not (out / "leftover.txt").exists() and (out / MARKER).is_file()
    assert second.out_dir == first.out_dir == out


def test_the_demo_prints_its_turning_movements_against_the_truth(tmp_path):
    from app.job.demo import DemoResult, format_demo

    tracking = {"MOTA": 0.9, "IDF1": 0.9, "HOTA": 0.8, "IDSW": 1, "Frag": 2}
    line = {"l1": {"east": {"car": 4}}}
    result = DemoResult(
        tmp_path, tmp_path / "t.duckdb", "model", tracking, line, line, 0.0, 1.0,
        movements_true={"west": {"east": 3}}, movements_found={"west": {"east": 2, "west": 1}}, movement_error=2 / 3,
    )  # fmt: skip
    text = format_demo(result).splitlines()
    assert text[-3:] == [
        "west         east                   3      2",
        "west         west                   0      1",
        "turning-movement error: 66.7 % of 3 true movements",
    ]
