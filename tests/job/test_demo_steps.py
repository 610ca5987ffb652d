"""``traffic-job demo`` says each step as it starts (it is silent for long after its progress bar otherwise)."""

from __future__ import annotations

import re

from app.job.demo import run_demo


def _steps(stderr: str) -> list[str]:
    # not anchored: the progress bar leaves its carriage returns on the line before a step
    return [m.group(1) for m in re.finditer(r"demo \[\s*[\d.]+ s\] ([^\r\n]*)", stderr)]


def test_demo_announces_its_steps_in_order_and_only_with_progress(tmp_path, capsys):
    result = run_demo(tmp_path / "out", duration_s=4.0, detector="noisy-gt", progress=True)
    steps = _steps(capsys.readouterr().err)
    assert [s.split()[0] for s in steps] == ["rendering", "processing", "scoring", "counting", "done"]
    assert steps[0] == "rendering a 4 s synthetic clip (seed 2026)"
    assert result.detection_ap50 is None  # noisy ground truth: no detector to score, no such step
    run_demo(tmp_path / "quiet", duration_s=4.0, detector="noisy-gt", progress=False)
    assert _steps(capsys.readouterr().err) == []
