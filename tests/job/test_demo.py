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
