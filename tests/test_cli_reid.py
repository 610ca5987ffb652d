"""`traffic-job reid train|eval|export-onnx` and `traffic-job eval ablation` as a user types them.

The commands are invoked through their own click objects (app.cli_reid), which app.cli registers as
`traffic-job reid ...` and `traffic-job eval ablation`.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from app.cli_reid import eval_ablation, reid
from app.evaluate.ablation import APPEARANCE, KF_STATES, METRICS, AblationResult, AblationRow, format_ablation
from app.reid.checkpoint import read_checkpoint
from app.reid.embedder import OnnxEmbedder
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene


def _run(command, *args):
    return CliRunner().invoke(command, [str(a) for a in args])


def _one_line_error(result) -> str:
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.output
    assert "Traceback" not in result.output
    return lines[0]


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 6 s synthetic clip (seed 5) with its MOT ground truth."""
    return render_scene(SceneSpec(duration_s=6, seed=5), tmp_path_factory.mktemp("clip"))


@pytest.fixture(scope="module")
def trained(clip, tmp_path_factory) -> tuple[Path, dict]:
    """A tiny ResNet36 (width 4) trained for one short epoch on the clip's vehicles, with --held-out."""
    out = tmp_path_factory.mktemp("w") / "reid.pt"
    args = ["train", "--out", out, "--arch", "resnet36", "--width", "4", "--epochs", "1", "--batches-per-epoch", "1",
            "--mot", clip.video, clip.gt, "--per-id", "4", "--held-out", "0.3", "--json", "--quiet"]  # fmt: skip
    result = _run(reid, *args)
    assert result.exit_code == 0, result.output
    return out, json.loads(result.output)


def test_every_command_has_help():
    for args in (["--help"], ["train", "--help"], ["eval", "--help"], ["export-onnx", "--help"]):
        result = _run(reid, *args)
        assert result.exit_code == 0 and "Usage:" in result.output, args
    assert {"train", "eval", "export-onnx"} <= set(reid.commands)
    assert _run(eval_ablation, "--help").exit_code == 0


def test_train_writes_a_checkpoint_and_scores_the_held_out_identities(trained):
    out, payload = trained
    checkpoint = read_checkpoint(out)
    assert (checkpoint.arch, checkpoint.width, checkpoint.dim) == ("resnet36", 4, 512)
    assert payload["train_identities"] >= 4 and payload["train_crops"] >= 16
    last = payload["history"][-1]
    assert last["epoch"] == 1 and 0.0 <= last["mAP"] <= 1.0 and 0.0 <= last["rank1"] <= 1.0


def test_eval_prints_rank1_and_map(trained, clip):
    out, _ = trained
    text = _run(reid, "eval", "--reid", "resnet36", "--weights", out, "--mot", clip.video, clip.gt, "--per-id", "6")
    assert text.exit_code == 0, text.output
    assert "rank-1" in text.output and "mAP" in text.output


def test_export_onnx_then_eval_the_onnx_file(trained, clip, tmp_path):
    out, _ = trained
    onnx_path = tmp_path / "reid.onnx"
    result = _run(reid, "export-onnx", out, "--out", onnx_path)
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and OnnxEmbedder(onnx_path).dim == 512
    common = ["--mot", clip.video, clip.gt, "--per-id", "6", "--json"]
    onnx_scores = json.loads(_run(reid, "eval", "--reid", f"onnx:{onnx_path}", *common).output)
    torch_scores = json.loads(_run(reid, "eval", "--reid", "resnet36", "--weights", out, *common).output)
    assert onnx_scores["queries"] >= 5 and 0.0 <= onnx_scores["mAP"] <= 1.0 and 0.0 <= onnx_scores["rank1"] <= 1.0
    assert onnx_scores["mAP"] == pytest.approx(torch_scores["mAP"], abs=1e-3)
    both = _run(reid, "eval", "--reid", f"onnx:{onnx_path}", "--weights", out, *common)  # which would it score?
    assert both.exit_code == 2 and "--weights: onnx:" in both.output and "carries its own weights" in both.output


def test_train_on_tracks_stored_in_duckdb(clip, tmp_path):
    from app.config import load_job
    from app.job.driver import process_videos

    videos = tmp_path / "videos"
    videos.mkdir()
    video = shutil.copy(clip.video, videos / "cam_20260101T080000.avi")
    dets = tmp_path / "dets"
    noisy_detections(clip.gt, dets / f"{Path(video).stem}.txt", drop=0.0, jitter_px=0.0)
    db = tmp_path / "t.duckdb"
    config = load_job(None, {"output": {"database": str(db)}, "detector": {"detections_dir": str(dets)}})
    assert process_videos(config, [Path(video)], ["test"], progress=False).failed == 0

    out = tmp_path / "from_db.pt"
    args = ["train", "--out", out, "--arch", "cnn", "--width", "4", "--epochs", "1", "--batches-per-epoch", "2",
            "--db", db, "--min-points", "10", "--min-conf", "0.5", "--per-id", "4", "--json", "--quiet"]  # fmt: skip
    result = _run(reid, *args)
    assert result.exit_code == 0, result.output
    payload = json.loads(result.output)
    assert read_checkpoint(out).arch == "cnn" and payload["train_identities"] >= 4
    too_strict = _run(reid, "train", "--out", tmp_path / "x.pt", "--db", db, "--min-points", "100000", "--quiet")
    assert "at least 2 identities" in _one_line_error(too_strict)


def test_bad_input_is_one_line_and_exit_2(trained, clip, tmp_path):
    out, _ = trained
    assert "--mot VIDEO GT" in _one_line_error(_run(reid, "train", "--out", tmp_path / "a.pt"))
    assert _run(reid, "train", "--out", tmp_path / "a.pt", "--mot", tmp_path / "missing.avi", clip.gt).exit_code == 2
    assert "--weights" in _one_line_error(_run(reid, "eval", "--reid", "resnet36", "--mot", clip.video, clip.gt))
    assert "'osnet'" in _one_line_error(_run(reid, "eval", "--reid", "osnet", "--mot", clip.video, clip.gt))
    not_a_checkpoint = tmp_path / "junk.pt"
    not_a_checkpoint.write_text("hello")
    assert "junk.pt" in _one_line_error(_run(reid, "export-onnx", not_a_checkpoint, "--out", tmp_path / "x.onnx"))
    wrong_arch = _run(reid, "eval", "--reid", "cnn", "--weights", out, "--mot", clip.video, clip.gt)
    assert "resnet36" in _one_line_error(wrong_arch)
    broken_video = tmp_path / "broken.avi"
    broken_video.write_bytes(b"RIFF0000AVI junk")
    broken = _run(reid, "train", "--out", tmp_path / "b.pt", "--mot", broken_video, clip.gt)
    assert "broken.avi" in _one_line_error(broken)


def test_ablation_table_has_every_combination(clip, tmp_path):
    args = ["--duration", "4", "--seed", "6", "--mot", clip.video, clip.gt, "--work", tmp_path, "--json", "--quiet"]
    result = _run(eval_ablation, *args)
    assert result.exit_code == 0, result.output
    payload = json.loads(result.output)
    rows = payload["rows"]
    combos = {(r["sequence"], r["kf"], r["reid"]) for r in rows}
    sequences = {r["sequence"] for r in rows}
    assert sequences == {"synthetic-6", Path(clip.video).stem}
    assert combos == {(s, kf, reid) for s in sequences for kf in KF_STATES for reid in APPEARANCE}
    for r in rows:
        m = r["metrics"]
        assert set(m) == set(METRICS)
        assert 0.3 < m["MOTA"] <= 1.0 and 0.5 < m["MOTP"] <= 1.0, r
        assert 0.3 < m["IDF1"] <= 1.0 and 0.3 < m["HOTA"] <= 1.0, r
        assert isinstance(m["IDSW"], int) and isinstance(m["Frag"], int) and m["IDSW"] >= 0
    costs = payload["embedder_cost"]
    assert {(c["sequence"], c["reid"]) for c in costs} == {(s, k) for s in sequences for k in ("cnn", "resnet36")}
    assert all(c["crops"] > 0 and c["ms_per_crop"] > 0 for c in costs)
    text = format_ablation(AblationResult([AblationRow(**r) for r in rows]))
    assert "IDSW none" in text and "improved DeepSORT" in text and len(text.splitlines()) > len(rows)


def test_ablation_usage_error():
    assert "--mot" in _one_line_error(_run(eval_ablation, "--no-synthetic"))
