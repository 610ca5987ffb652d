"""Issue 27's class benchmark on real footage: vans, trucks and buses on the five labelled shared clips,
leave-one-clip-out.

    python tests/benchmarks/real_class_benchmark.py --out /tmp/realclass            # about 5 CPU minutes
    python tests/benchmarks/real_class_benchmark.py --out /tmp/realclass --json

1. The clips (``../shared/data/videos``: haarcascades video1.avi and video2.avi, bgslibrary video03.avi,
   saoyan test.mp4) are processed with the reference yolov5n COCO detections shipped beside them (the same
   boxes the official weights give, without running the network here) into ``OUT/real.duckdb``; so is CDnet's
   highway (``../shared/data/cdnet-highway``, 1,700 JPEG frames), made once into a lossless video under ``OUT``
   and detected there with the official weights at the det files' settings (:data:`FRAME_CLIPS`).
2. Each row of ``tests/data/real_class_labels.csv`` (a box at a frame, labelled by eye; see docs/classifier.md)
   is matched to the stored track whose point at that frame overlaps it most (IoU >= 0.5), so the labels survive
   tracker changes. Rows labelled ``other`` (unsure, two vehicles in one box) are not scored.
3. Every track's crops are cut once (8 per track, 128 px letterboxes with 10 % context) and their features
   computed once with the official yolov5n (``--weights``), with their size residuals and their tracks' detector
   calls, as ``classify train --features`` does.
4. Scored per labelled track, leave-one-clip-out (the classifier is fitted on the other four clips' labels,
   classes with at least ``--min-tracks`` of them, and never sees the clip it is scored on):
   - ``coco``: the detector's class (the track's vote over its detections);
   - ``van-from-truck``: the same with truck counted as van (``--van-from truck``);
   - ``features``: the trained classifier's decision (:func:`decide_classes`, at ``--min-confidence``, with each
     track's box area against its clip's perspective fit for the bus-size rule);
   - ``features_no_bus_size``: the same without that rule (a detector's "bus" the classifier never learnt stays).
   Per-class precision and recall, and ``heavy_false``: labelled vehicles counted in a heavy class (bus, truck,
   van) that is not their own. Issue 27's bars: van recall >= 0.7, car recall >= 0.97, heavy_false <= 1.
   ``issue_clips``: ``coco`` and ``features`` scored on the issue's four clips only (highway still trains).
5. The learning curve: the classifier fitted on at most 5, 10, 20 or all labelled tracks of each class of the
   other clips (a review shows the few heavy vehicles first, so a reviewer's first labels cover every class),
   ``--draws`` random draws each, mean scores; and the classifier at a few other ``--min-tracks`` and
   ``--min-confidence`` settings, to show how much the result hangs on them.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app import CLASS_NAMES  # noqa: E402
from app.classify.classifier import (  # noqa: E402
    TrackCrops,
    decide_classes,
    median_vote,
    track_areas,
    video_track_crops,
)
from app.classify.features import (  # noqa: E402
    FEATURE_INPUT_SIZE,
    FEATURE_MARGIN,
    DetectorFeatures,
    crop_features,
    fit_linear_head,
    head_inputs,
)  # fmt: skip
from app.cli import main  # noqa: E402
from app.common.boxes import box_iou  # noqa: E402
from app.common.motfile import read_mot  # noqa: E402
from app.config import DetectorConfig  # noqa: E402
from app.detect.detector import load_detector  # noqa: E402
from app.detect.source import detect_source  # noqa: E402
from app.detect.weights_file import read_weights  # noqa: E402
from app.store import labels as label_store  # noqa: E402
from app.store import results  # noqa: E402
from app.store.database import Database  # noqa: E402
from app.track.mot_tracking import detections_per_frame  # noqa: E402
from app.values import Detections, TrackPoints  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data"
CLIPS = ("vehicle_detection_haarcascades/video1.avi", "vehicle_detection_haarcascades/video2.avi",
         "bgslibrary/video03.avi", "saoyan_vehiclecounting/test.mp4")  # fmt: skip
FRAME_CLIPS = {"highway.avi": ("cdnet-highway/highway/input", 30.0)}
"""Labelled clips shared as image sequences without a det file: written to a lossless video (FFV1) under
``OUT`` at the given frame rate (CDnet states none; it only scales the tracker's time settings) and detected
there with ``--weights`` at the reference det files' settings, beside which it is named the same way."""
REFERENCE_DETECTOR = DetectorConfig(conf_threshold=0.25, iou_threshold=0.45, img_size=640, backend="torch")
LABELS = ROOT / "tests" / "data" / "real_class_labels.csv"
SCORED = ("car", "bus", "truck", "van")
HEAVY = ("bus", "truck", "van")
MATCH_REACH_S = 1.0
"""How far (seconds) a label is followed along its vehicle's det-file boxes to reach the vehicle's stored track."""


def process(out: Path, weights: Path) -> Path:
    """The clips, tracked from their reference detections, in ``out/real.duckdb``."""
    videos, dets = out / "videos", out / "dets"
    for folder in (videos, dets):
        folder.mkdir(parents=True, exist_ok=True)
    for source in [SHARED / "videos" / clip for clip in CLIPS] + _frame_clips(out / "built", weights):
        for link, target in (
            (videos / source.name, source),
            (dets / f"{source.stem}.det.txt", source.with_name(f"{source.stem}.yolov5n.det.txt")),
        ):
            if not link.exists():
                link.symlink_to(target)
    database = out / "real.duckdb"
    database.unlink(missing_ok=True)
    args = ["process", str(videos), "--db", str(database), "--detections", str(dets), "--quiet"]
    result = CliRunner().invoke(main, args)
    if result.exit_code != 0:
        raise SystemExit(f"process failed:\n{result.output}")
    return database


def _frame_clips(folder: Path, weights: Path) -> list[Path]:
    """:data:`FRAME_CLIPS` as videos in ``folder``, each with its det file beside it (made once)."""
    folder.mkdir(parents=True, exist_ok=True)
    made = []
    for name, (frames, fps) in FRAME_CLIPS.items():
        video = folder / name
        det_file = video.with_name(f"{video.stem}.yolov5n.det.txt")
        if not det_file.exists():
            images = sorted((SHARED / frames).glob("*.jpg"))
            first = cv2.imread(str(images[0]))
            writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), fps, first.shape[1::-1])
            for image in images:
                writer.write(cv2.imread(str(image)))
            writer.release()
            detected = detect_source(video, load_detector(weights, REFERENCE_DETECTOR), folder / "dets")
            detected[0].det_file.rename(det_file)
        made.append(video)
    return made


def matched_tracks(database: Path) -> tuple[TrackCrops, list[str], list[str], np.ndarray]:
    """Crops of every labelled track, their labels, clip names and detector class ids (in crops.keys order)."""
    db = Database(database)
    with db.transaction() as connection:
        videos = {Path(v["path"]).name: v for v in label_store.video_rows(connection)}
    with LABELS.open() as handle:
        rows = list(csv.DictReader(handle))
    parts, labels, clips, detector = [], [], [], []
    for name, video in videos.items():
        points = db.run(results.read_track_points, video["video_id"])
        summary = db.run(results.read_track_summary, video["video_id"])
        boxes = _det_boxes(Path(video["path"]))
        reach = int(round(MATCH_REACH_S * video["fps"]))
        label_of: dict[int, str] = {}
        for row in (r for r in rows if r["video"] == name and r["class"] in SCORED):
            box = np.array([float(row[k]) for k in ("x1", "y1", "x2", "y2")])
            track = _labelled_track(points, boxes, int(row["frame"]), box, reach)
            if track is not None:
                label_of[track] = row["class"]
        frame_size = (video["width"], video["height"])
        crops = video_track_crops(Path(video["path"]), video["video_id"], points, frame_size, FEATURE_INPUT_SIZE,
                                  track_ids=np.array(sorted(label_of)), margin=FEATURE_MARGIN)  # fmt: skip
        parts.append(crops)
        for _, track_id in crops.keys:
            labels.append(label_of[track_id])
            clips.append(name)
            detector.append(int(summary.cls[np.searchsorted(summary.track_id, track_id)]))
    return TrackCrops.concatenate(parts, FEATURE_INPUT_SIZE), labels, clips, np.array(detector, np.int64)


def _det_boxes(video: Path) -> list[Detections]:
    """The reference det file's detections of ``video``, item i for 0-based frame i."""
    source = video.resolve()  # the shared clip, beside its det file
    rows = read_mot(source.with_name(f"{source.stem}.yolov5n.det.txt"))
    return detections_per_frame(rows, int(rows.frame.max(initial=0)))


def _labelled_track(
    points: TrackPoints, boxes: list[Detections], frame: int, box: np.ndarray, reach: int
) -> int | None:
    """The stored track of the vehicle labelled with ``box`` at ``frame``: the track whose point at that frame
    overlaps it most (IoU >= 0.5); where no point does (the track starts or ends a few frames off, as a tracker
    change can make it), the vehicle's det-file boxes are followed frame by frame (each the box overlapping the
    last most, IoU >= 0.5), forward and back, for up to ``reach`` frames, and the first stored point that
    overlaps one of them names the track."""
    found = _point_track(points, frame, box)
    for step in (1, -1):
        current = box
        for offset in range(1, reach + 1):
            if found is not None:
                return found
            at = frame + step * offset
            nearby = boxes[at].xyxy if 0 <= at < len(boxes) else np.zeros((0, 4))
            follow = box_iou(current, nearby)[0]
            if not len(nearby) or follow.max() < 0.5:
                break
            current = nearby[follow.argmax()]
            found = _point_track(points, at, current)
    return found


def _point_track(points: TrackPoints, frame: int, box: np.ndarray) -> int | None:
    """The track whose point at ``frame`` overlaps ``box`` most, if by IoU >= 0.5."""
    at = np.flatnonzero(points.frame == frame)
    overlap = box_iou(box, points.xyxy[at])[0]
    return int(points.track_id[at[overlap.argmax()]]) if len(at) and overlap.max() >= 0.5 else None


def scores(labels: list[str], predicted: list[str]) -> dict:
    """Per-class precision and recall over the scored labels, and the heavy-class false count."""
    out: dict = {"precision": {}, "recall": {}, "tracks": Counter(labels)}
    for name in SCORED:
        truth = np.array([label == name for label in labels])
        said = np.array([p == name for p in predicted])
        out["precision"][name] = round(float((truth & said).sum() / said.sum()), 3) if said.any() else None
        out["recall"][name] = round(float((truth & said).sum() / truth.sum()), 3) if truth.any() else None
    out["heavy_false"] = int(sum(p in HEAVY and p != t for t, p in zip(labels, predicted)))
    out["confusion"] = {f"{t}->{p}": n for (t, p), n in sorted(Counter(zip(labels, predicted)).items())}
    return out


def loco(
    features: np.ndarray,
    crops: TrackCrops,
    labels: list[str],
    clips: list[str],
    detector: np.ndarray,
    min_tracks: int,
    min_confidence: float,
    per_class: int | None = None,
    rng: np.random.Generator | None = None,
    bus_size: bool = True,
) -> list[str]:
    """Leave-one-clip-out decisions for every labelled track; ``per_class``: at most that many training tracks of
    each class, drawn with ``rng``; ``bus_size``: with the bus-size rule of :func:`decide_classes`."""
    labels_a, clips_a = np.array(labels), np.array(clips)
    areas = track_areas(crops) if bus_size else np.full(len(labels), np.nan)  # each clip has >= 12 boxes
    predicted = [""] * len(labels)
    for clip in sorted(set(clips)):
        train = np.flatnonzero(clips_a != clip)
        if per_class is not None:
            train = np.concatenate([rng.permutation(train[labels_a[train] == c])[:per_class] for c in SCORED])
        counts = Counter(labels_a[train])
        classes = tuple(c for c in SCORED if counts[c] >= min_tracks)
        train = train[np.isin(labels_a[train], classes)]
        rows = np.flatnonzero(np.isin(crops.track, train))
        target = np.array([classes.index(labels[t]) for t in crops.track[rows]])
        head = fit_linear_head(features[rows], target, len(classes))
        test = np.flatnonzero(clips_a == clip)
        test_rows = np.flatnonzero(np.isin(crops.track, test))
        vote = median_vote(head.probabilities(features[test_rows]), np.searchsorted(test, crops.track[test_rows]),
                           len(test))  # fmt: skip
        decided = decide_classes(classes, vote, detector[test], min_confidence, areas[test])
        for i, cls in zip(test, decided):
            predicted[i] = CLASS_NAMES[cls]
    return predicted


def run(out: Path, weights: Path, min_tracks: int, min_confidence: float, draws: int) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    database = process(out, weights)
    crops, labels, clips, detector = matched_tracks(database)
    extractor = DetectorFeatures.from_checkpoint(read_weights(weights))
    features = head_inputs(crop_features(extractor, crops.crops), crops.size, crops.calls)
    coco = [CLASS_NAMES[c] for c in detector]
    van_from_truck = ["van" if c == "truck" else c for c in coco]
    trained = loco(features, crops, labels, clips, detector, min_tracks, min_confidence)
    no_size_rule = loco(features, crops, labels, clips, detector, min_tracks, min_confidence, bus_size=False)
    sensitivity = {
        f"min_tracks {t}, min_confidence {c}": scores(labels, loco(features, crops, labels, clips, detector, t, c))
        for t, c in ((2, 0.5), (2, 0.7), (3, 0.5), (3, 0.7), (3, 0.9), (5, 0.7))
    }
    curve = {}
    for per_class in (5, 10, 20, None):
        runs = [scores(labels, loco(features, crops, labels, clips, detector, min_tracks, min_confidence, per_class,
                                    np.random.default_rng(seed)))
                for seed in range(draws if per_class is not None else 1)]  # fmt: skip
        curve[str(per_class or "all")] = {
            "van_recall": round(float(np.mean([r["recall"]["van"] for r in runs])), 3),
            "car_recall": round(float(np.mean([r["recall"]["car"] for r in runs])), 3),
            "heavy_false": round(float(np.mean([r["heavy_false"] for r in runs])), 2),
        }
    issue = [i for i, clip in enumerate(clips) if clip in {Path(c).name for c in CLIPS}]
    on_issue_clips = lambda predicted: scores([labels[i] for i in issue], [predicted[i] for i in issue])  # noqa: E731
    return {
        "labelled_tracks": dict(Counter(labels)),
        "per_clip": {c: dict(Counter(label for label, k in zip(labels, clips) if k == c)) for c in sorted(set(clips))},
        "crops": len(crops.crops),
        "coco": scores(labels, coco),
        "van_from_truck": scores(labels, van_from_truck),
        "features": scores(labels, trained),
        "features_no_bus_size": scores(labels, no_size_rule),
        "issue_clips": {"coco": on_issue_clips(coco), "features": on_issue_clips(trained)},
        "learning_curve": curve,
        "sensitivity": sensitivity,
        "settings": {"min_tracks": min_tracks, "min_confidence": min_confidence, "draws": draws},
    }


def main_(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--weights", type=Path, default=SHARED / "weights" / "yolov5n-coco" / "yolov5n.pt")
    parser.add_argument("--min-tracks", type=int, default=3)
    parser.add_argument("--min-confidence", type=float, default=0.7)
    parser.add_argument("--draws", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if not (SHARED / "videos").is_dir():
        raise SystemExit(f"needs the shared clips at {SHARED / 'videos'}")
    result = run(args.out, args.weights, args.min_tracks, args.min_confidence, args.draws)
    if args.json:
        print(json.dumps(result, indent=1, default=dict))
        return
    print(f"labelled tracks: {result['labelled_tracks']}  per clip: {result['per_clip']}  ({result['crops']} crops)")
    print(f"{'method':<22}" + "".join(f"{c + ' P/R':>14}" for c in SCORED) + f"{'heavy false':>13}")
    for method in ("coco", "van_from_truck", "features", "features_no_bus_size"):
        r = result[method]
        cells = "".join(f"{_pr(r['precision'][c], r['recall'][c]):>14}" for c in SCORED)
        print(f"{method:<22}{cells}{r['heavy_false']:>13}")
    for method in ("coco", "van_from_truck", "features"):
        print(f"{method} confusion (label->counted): {result[method]['confusion']}")
    for method, r in result["issue_clips"].items():
        print(
            f"{method} on the issue's four clips only (van recall, car recall, heavy false): "
            f"{r['recall']['van']}, {r['recall']['car']}, {r['heavy_false']}   {r['confusion']}"
        )
    print("the feature classifier at other settings (van recall, car recall, heavy false):")
    for name, r in result["sensitivity"].items():
        print(f"  {name}: {r['recall']['van']}, {r['recall']['car']}, {r['heavy_false']}   {r['confusion']}")
    print("learning curve (at most N labelled tracks per class from the other clips; mean of draws):")
    for n, r in result["learning_curve"].items():
        print(
            f"  {n:>4}: van recall {r['van_recall']:.3f}  car recall {r['car_recall']:.3f}  "
            f"heavy false {r['heavy_false']}"
        )


def _pr(p: float | None, r: float | None) -> str:
    shown = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
    return f"{shown(p)}/{shown(r)}"


if __name__ == "__main__":
    main_()
