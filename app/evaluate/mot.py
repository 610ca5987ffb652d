"""Multi-object tracking evaluation: CLEAR-MOT, identity (IDF1) and HOTA for sequences and benchmark folders.

The definitions and the way sequences combine follow TrackEval (and agree with motmetrics and the MOTChallenge
devkit on the MOTA/IDF1 family); ``tests/evaluate`` checks them against TrackEval's figures to 1e-3.

Example::

    from app.common.motfile import read_mot
    from app.evaluate.mot import evaluate_sequence, score_sequence, combine

    evaluate_sequence(read_mot("gt.txt"), read_mot("tracks.txt"))["IDF1"]
    combine([score_sequence(gt, pred) for gt, pred in pairs])["HOTA"]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.common.motfile import MotRows, read_mot
from app.errors import InputFormatError
from app.evaluate.clear import ClearCounts, clear_counts
from app.evaluate.frames import pair_frames
from app.evaluate.hota import HotaCounts, hota_counts
from app.evaluate.identity import IdentityCounts, identity_counts
from app.evaluate.layout import gt_sequences, pred_sequences
from app.evaluate.preprocess import concat_rows, remove_distractor_matches, split_considered

METRIC_KEYS: tuple[str, ...] = (
    "MOTA", "MOTP", "CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag",
    "IDF1", "IDP", "IDR", "IDTP", "IDFN", "IDFP",
    "HOTA", "DetA", "AssA", "LocA", "HOTA@0.5",
)  # fmt: skip
"""Keys of every summary, in this order."""
COMBINED = "COMBINED"


@dataclass(frozen=True, eq=False)
class MotCounts:
    """Everything needed to report a sequence and to combine it with others.

    clear / identity: additive counts. hota: per-alpha (19,) arrays (see :class:`HotaCounts`).
    """

    clear: ClearCounts = field(default_factory=ClearCounts)
    identity: IdentityCounts = field(default_factory=IdentityCounts)
    hota: HotaCounts = field(default_factory=HotaCounts.empty)

    @classmethod
    def combine(cls, parts: list[MotCounts]) -> MotCounts:
        for p in parts:
            if not isinstance(p, MotCounts):
                raise TypeError(f"combine needs score_sequence() results (MotCounts), got {type(p).__name__}")
        return cls(
            ClearCounts.combine([p.clear for p in parts]),
            IdentityCounts.combine([p.identity for p in parts]),
            HotaCounts.combine([p.hota for p in parts]),
        )

    def summary(self) -> dict[str, float | int]:
        """The metrics under :data:`METRIC_KEYS`: scores as floats in [0, 1] (MOTA may be negative), counts as ints."""
        merged = {**self.clear.summary(), **self.identity.summary(), **self.hota.summary()}
        return {k: merged[k] for k in METRIC_KEYS}


def score_sequence(
    gt: MotRows, pred: MotRows, iou_threshold: float = 0.5, distractors: MotRows | None = None
) -> MotCounts:
    """Metrics of one sequence, kept combinable (see :func:`evaluate_sequence` for the arguments)."""
    scored_gt, ignored = split_considered(gt)
    if distractors is not None and len(distractors):
        ignored = concat_rows([ignored, distractors])
    pred = remove_distractor_matches(pred, scored_gt, ignored)
    seq = pair_frames(scored_gt, pred)
    return MotCounts(clear_counts(seq, iou_threshold), identity_counts(seq, iou_threshold), hota_counts(seq))


def evaluate_sequence(
    gt: MotRows, pred: MotRows, iou_threshold: float = 0.5, distractors: MotRows | None = None
) -> dict[str, float | int]:
    """CLEAR-MOT, identity and HOTA metrics of one sequence, keyed by :data:`METRIC_KEYS`.

    gt: ground-truth rows; those with score (the 'consider' flag, 7th column) 0 are ignored.
    pred: predicted track rows (ids are track ids; score and class are not used).
    iou_threshold: IoU at which a prediction matches a gt box for CLEAR-MOT and identity metrics (HOTA
    sweeps its own thresholds). distractors: boxes that should not count (e.g. KITTI DontCare, Van for Car);
    a prediction the per-frame assignment puts on one of them, or on an ignored gt box, is removed first.
    Raises InputFormatError if an id appears twice in one frame.
    """
    return score_sequence(gt, pred, iou_threshold, distractors).summary()


def combine(per_sequence: list[MotCounts]) -> dict[str, float | int]:
    """The summary over several sequences, as TrackEval's COMBINED row.

    per_sequence: :func:`score_sequence` results. Counts add up (MT/PT/ML too); MOTP is the TP-weighted mean
    IoU; HOTA is recomputed per alpha from the summed detection counts with TP-weighted AssA and LocA.
    """
    return MotCounts.combine(per_sequence).summary()


def empty_rows() -> MotRows:
    """A file with no rows (a sequence the tracker found nothing in)."""
    return MotRows(
        np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0)
    )


def evaluate_dirs(
    gt_dir: Path, pred_dir: Path, iou_threshold: float = 0.5, missing_as_empty: bool = False
) -> dict[str, dict[str, float | int]]:
    """Metrics of every sequence of a benchmark folder and their combination under ``"COMBINED"``.

    gt_dir: ``<seq>/gt/gt.txt``, ``<seq>/gt.txt`` or ``<seq>.txt`` per sequence. pred_dir: ``<seq>.txt`` or
    ``<seq>/test.txt``. A prediction for a sequence not in gt_dir, and a sequence of gt_dir without a prediction
    file, are an InputFormatError naming them (most likely a wrong folder, a typo or a tracker run that failed; a
    tracker that found nothing writes an empty file). With ``missing_as_empty`` a sequence without a file scores
    as if the tracker output nothing.
    """
    gt_files, pred_files = gt_sequences(Path(gt_dir)), pred_sequences(Path(pred_dir))
    unknown = sorted(set(pred_files) - set(gt_files))
    if unknown:
        raise InputFormatError(
            f"predictions for sequence(s) {', '.join(unknown)} in {pred_dir} have no ground truth in {gt_dir}"
        )
    missing = [name for name in gt_files if name not in pred_files]
    if missing and not missing_as_empty:
        raise InputFormatError(
            f"no predictions in {pred_dir} for sequence(s) {', '.join(missing)} of {gt_dir}: a tracker that found "
            "nothing writes an empty file (or score them as empty with --missing-as-empty)"
        )
    counts: dict[str, MotCounts] = {}
    for name, gt_path in gt_files.items():
        gt = read_mot(gt_path)
        pred_path = pred_files.get(name)
        pred = read_mot(pred_path) if pred_path is not None else empty_rows()
        try:
            counts[name] = score_sequence(gt, pred, iou_threshold)
        except InputFormatError as exc:
            raise InputFormatError(f"sequence {name} ({gt_path}, {pred_path}): {exc}") from exc
    results = {name: c.summary() for name, c in counts.items()}
    results[COMBINED] = combine(list(counts.values()))
    return results


TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("MOTA", "MOTA"), ("MOTP", "MOTP"), ("IDF1", "IDF1"), ("HOTA", "HOTA"), ("DetA", "DetA"), ("AssA", "AssA"),
    ("IDSW", "IDSW"), ("Frag", "Frag"), ("MT", "MT"), ("PT", "PT"), ("ML", "ML"), ("CLR_FP", "FP"),
    ("CLR_FN", "FN"),
)  # fmt: skip
"""(metric key, column header) of :func:`format_table`."""


def format_table(results: dict[str, dict[str, float | int]]) -> str:
    """An aligned text table, one row per sequence (COMBINED last), scores in percent, counts as integers."""
    names = [n for n in results if n != COMBINED] + ([COMBINED] if COMBINED in results else [])
    cells = [[n] + [_cell(results[n][key]) for key, _ in TABLE_COLUMNS] for n in names]
    header = ["sequence"] + [title for _, title in TABLE_COLUMNS]
    widths = [max(len(row[i]) for row in [header, *cells]) for i in range(len(header))]
    lines = [header[0].ljust(widths[0]) + "  " + "  ".join(h.rjust(w) for h, w in zip(header[1:], widths[1:]))]
    lines += [r[0].ljust(widths[0]) + "  " + "  ".join(c.rjust(w) for c, w in zip(r[1:], widths[1:])) for r in cells]
    return "\n".join(lines + ["(MOTA MOTP IDF1 HOTA DetA AssA in %; MOTP is the mean IoU of matches)"])


def _cell(value: float | int) -> str:
    # Scores are floats, counts ints: the type decides, so a score of exactly 1 still prints as 100.0.
    return str(value) if isinstance(value, (int, np.integer)) else f"{100 * value:.1f}"
