"""Sequence API, combination, folder layouts and the table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mot_builders import mot_rows as rows

from app.common.motfile import MotRows, write_mot
from app.errors import InputFormatError
from app.evaluate.mot import (
    COMBINED,
    METRIC_KEYS,
    combine,
    evaluate_dirs,
    evaluate_sequence,
    format_table,
    score_sequence,
)

BOX = (0, 0, 10, 10)


def write(path: Path, r: MotRows) -> None:
    write_mot(path, r.frame, r.ids, r.xyxy, np.ones(len(r)), r.cls)


@pytest.fixture
def perfect() -> MotRows:
    return rows([(f, 1, *BOX) for f in range(1, 5)])


@pytest.fixture
def switching() -> MotRows:
    return rows([(f, 7 if f <= 2 else 8, *BOX) for f in range(1, 5)])


def test_summary_keys_and_types(perfect) -> None:
    m = evaluate_sequence(perfect, perfect)
    assert list(m) == list(METRIC_KEYS)
    assert all(isinstance(m[k], int) for k in ("CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag"))
    assert all(isinstance(m[k], float) for k in ("MOTA", "MOTP", "IDF1", "HOTA", "HOTA@0.5"))


def test_empty_sequence() -> None:
    m = evaluate_sequence(rows([]), rows([]))
    assert (m["MOTA"], m["CLR_TP"], m["IDF1"], m["HOTA"], m["MT"]) == (0.0, 0, 0.0, 0.0, 0)


def test_combine_one_is_identity_and_counts_add(perfect, switching) -> None:
    one = score_sequence(perfect, switching)
    assert combine([one]) == pytest.approx(one.summary())
    both = combine([score_sequence(perfect, perfect), one])
    assert (both["CLR_TP"], both["IDSW"], both["IDTP"], both["MT"]) == (8, 1, 6, 2)
    assert both["MOTA"] == pytest.approx((8 - 1) / 8)
    assert both["IDF1"] == pytest.approx(6 / (6 + 1 + 1))
    # AssA: TP-weighted mean of 1 (4 TPs) and 0.5 (4 TPs); DetA perfect.
    assert both["AssA"] == pytest.approx(0.75)
    assert both["HOTA"] == pytest.approx(np.sqrt(0.75))


def test_combine_rejects_summaries(perfect) -> None:
    with pytest.raises(TypeError, match="score_sequence"):
        combine([evaluate_sequence(perfect, perfect)])


def test_evaluate_dirs_mot_layout(tmp_path: Path, perfect, switching) -> None:
    write(tmp_path / "gt" / "seq-a" / "gt" / "gt.txt", perfect)
    write(tmp_path / "gt" / "seq-b" / "gt" / "gt.txt", perfect)
    (tmp_path / "gt" / "seq-a" / "img1").mkdir()
    write(tmp_path / "pred" / "seq-a.txt", switching)  # seq-b has no predictions: refused, or all misses if asked
    with pytest.raises(InputFormatError, match="no predictions in .* for sequence.s. seq-b of"):
        evaluate_dirs(tmp_path / "gt", tmp_path / "pred")
    results = evaluate_dirs(tmp_path / "gt", tmp_path / "pred", missing_as_empty=True)
    assert list(results) == ["seq-a", "seq-b", COMBINED]
    assert results["seq-a"]["IDSW"] == 1
    assert (results["seq-b"]["CLR_TP"], results["seq-b"]["CLR_FN"], results["seq-b"]["ML"]) == (0, 4, 1)
    assert (results[COMBINED]["CLR_TP"], results[COMBINED]["CLR_FN"]) == (4, 4)


def test_evaluate_dirs_flat_and_folder_layouts(tmp_path: Path, perfect) -> None:
    write(tmp_path / "gt" / "s1.txt", perfect)
    write(tmp_path / "pred" / "s1" / "test.txt", perfect)
    results = evaluate_dirs(tmp_path / "gt", tmp_path / "pred")
    assert list(results) == ["s1", COMBINED]
    assert results["s1"]["MOTA"] == 1.0
    write(tmp_path / "gt2" / "s1" / "gt.txt", perfect)
    assert evaluate_dirs(tmp_path / "gt2", tmp_path / "pred")[COMBINED]["HOTA"] == pytest.approx(1.0)


def test_prediction_without_gt_is_an_error(tmp_path: Path, perfect) -> None:
    write(tmp_path / "gt" / "s1.txt", perfect)
    write(tmp_path / "pred" / "s1.txt", perfect)
    write(tmp_path / "pred" / "typo.txt", perfect)
    with pytest.raises(InputFormatError, match="typo"):
        evaluate_dirs(tmp_path / "gt", tmp_path / "pred")


def test_empty_gt_folder_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "gt").mkdir()
    with pytest.raises(InputFormatError, match="holds no sequence"):
        evaluate_dirs(tmp_path / "gt", tmp_path)


def test_format_table(perfect, switching) -> None:
    results = {
        "seq-long-name": evaluate_sequence(perfect, switching),
        COMBINED: combine([score_sequence(perfect, switching)]),
    }
    table = format_table(results).splitlines()
    header, first, last = table[0], table[1], table[2]
    assert header.split()[:5] == ["sequence", "MOTA", "MOTP", "IDF1", "HOTA"]
    assert first.startswith("seq-long-name") and last.startswith(COMBINED)
    assert len(header) == len(first) == len(last)  # aligned columns
    cells = dict(zip(header.split(), first.split()))
    assert (cells["MOTA"], cells["IDF1"], cells["IDSW"], cells["MT"]) == ("75.0", "50.0", "1", "1")


def test_eval_mot_refuses_a_sequence_without_predictions_unless_asked(tmp_path: Path, perfect) -> None:
    from click.testing import CliRunner

    from app.cli import main

    write(tmp_path / "gt" / "s1.txt", perfect)
    write(tmp_path / "gt" / "s2.txt", perfect)
    write(tmp_path / "pred" / "s1.txt", perfect)
    args = ["eval", "mot", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred"), "--json"]
    refused = CliRunner().invoke(main, args)
    assert refused.exit_code == 2 and "for sequence(s) s2 of" in refused.output
    scored = CliRunner().invoke(main, [*args, "--missing-as-empty"])
    assert scored.exit_code == 0 and '"COMBINED"' in scored.output
