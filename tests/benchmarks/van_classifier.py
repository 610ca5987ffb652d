"""Issue 16's done-when check: vans on footage whose detector has no van class.

    python tests/benchmarks/van_classifier.py --out /tmp/vans            # about 4 CPU minutes
    python tests/benchmarks/van_classifier.py --out /tmp/vans --json

1. Two 120 s synthetic clips (seeds 11, 12; 40 % cars, 40 % vans, 10 % trucks, 10 % buses) are processed from
   COCO-like detections (ground truth with 5 % dropped, 1 px jitter, every van called a car) into ``train.duckdb``.
2. Tracks are labelled through the UI server's own JSON API (``GET /api/tracks``, ``POST /api/labels`` with the
   page's token, in the Flask test client), the label being the class of the ground-truth vehicle the track
   overlaps most: 30 tracks per class, or every track of a class that has fewer.
3. ``traffic-job classify train`` (its own held-out split: 25 % of each class's labelled tracks).
4. A third clip (seed 13), never labelled for training, is processed into ``heldout.duckdb``; every track gets its
   true class as a label (the truth to score against) and ``classify eval --all-labelled`` scores the classifier
   there: these are the held-out tracks the van precision and recall are reported on.
5. ``classify apply`` on ``heldout.duckdb``: van flows before and after, with the tracks' points and the videos
   rows unchanged (no re-detection), against the clip's true van crossings of ``count_line``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from datetime import datetime, timedelta
from pathlib import Path

import duckdb
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app.cli import main  # noqa: E402
from app.config import UiConfig  # noqa: E402
from app.ui.server import TOKEN_HEADER, create_app  # noqa: E402
from tests.classify.scene_db import scene_database  # noqa: E402

MIX = (0.4, 0.1, 0.1, 0.4)
PER_CLASS = 30


def _cli(*args) -> str:
    result = CliRunner().invoke(main, [str(a) for a in args])
    if result.exit_code != 0:
        raise SystemExit(f"traffic-job {' '.join(map(str, args))} failed:\n{result.output}")
    return result.output


def _query(database: Path, sql: str) -> list[tuple]:
    connection = duckdb.connect(str(database), read_only=True)
    try:
        return connection.execute(sql).fetchall()
    finally:
        connection.close()


def label_through_the_api(database: Path, zones_dir: Path, truth: dict[int, dict[int, str]], per_class: int) -> Counter:
    """Label up to ``per_class`` tracks of each true class, page by page, as the page does."""
    client = create_app(UiConfig(database, zones_dir, None, "benchmark", token="bench")).test_client()
    done: Counter = Counter()
    offset = 0
    while True:
        page = client.get(f"/api/tracks?labelled=all&offset={offset}&limit=50").get_json()
        if not page["cards"]:
            return done
        for card in page["cards"]:
            name = truth.get(int(card["video_id"]), {}).get(card["track_id"])
            if name is None or done[name] >= per_class:
                continue
            body = {"video_id": card["video_id"], "track_id": card["track_id"], "label": name}
            response = client.post("/api/labels", json=body, headers={TOKEN_HEADER: "bench"})
            assert response.status_code == 200, response.get_json()
            done[name] += 1
        offset += len(page["cards"])


def run(out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    train_db, heldout_db = out / "train.duckdb", out / "heldout.duckdb"
    for stale in (train_db, heldout_db):
        stale.unlink(missing_ok=True)
    truth: dict[int, dict[int, str]] = {}
    for i, seed in enumerate((11, 12)):
        scene = scene_database(out / f"train_{seed}", 120.0, seed, MIX, database=train_db,
                               start=datetime(2024, 1, 1, 8) + timedelta(hours=i))  # fmt: skip
        truth.update(scene.truth)
    labelled = label_through_the_api(train_db, scene.zones_dir, truth, PER_CLASS)
    model = out / "types.pt"
    train_text = _cli("classify", "train", "--db", train_db, "--out", model, "--epochs", "20")
    held = scene_database(out / "heldout_13", 120.0, 13, MIX, database=heldout_db)
    label_through_the_api(heldout_db, held.zones_dir, held.truth, 10**6)
    evaluation = json.loads(_cli("classify", "eval", "--db", heldout_db, "--model", model, "--all-labelled", "--json"))
    eval_text = _cli("classify", "eval", "--db", heldout_db, "--model", model, "--all-labelled")
    vans_sql = "SELECT count(*) FROM line_crossings WHERE class = 'van'"
    points_sql = "SELECT count(*), sum(x1 + y2), min(class), max(class) FROM track_points"
    videos_sql = "SELECT video_id, processed_at, run_id, config_hash FROM videos"
    before = {"van_crossings": _query(heldout_db, vans_sql)[0][0], "points": _query(heldout_db, points_sql),
              "videos": _query(heldout_db, videos_sql)}  # fmt: skip
    apply_text = _cli("classify", "apply", "--db", heldout_db, "--model", model, "--zones", held.zones_dir)
    after_vans = _query(heldout_db, vans_sql)[0][0]
    flows = out / "heldout_flows.csv"
    _cli("report", "flows", "--db", heldout_db, "--out", flows)
    truth_json = json.loads((out / "heldout_13" / "clip" / "truth.json").read_text())
    return {
        "labelled_for_training": dict(labelled),
        "train_output": train_text,
        "heldout_tracks": evaluation["tracks"],
        "heldout_evaluation": evaluation,
        "heldout_text": eval_text,
        "van_precision": evaluation["precision"]["van"],
        "van_recall": evaluation["recall"]["van"],
        "van_crossings_before_apply": before["van_crossings"],
        "van_crossings_after_apply": after_vans,
        "true_van_crossings": _true_van_crossings(truth_json),
        "points_unchanged": _query(heldout_db, points_sql) == before["points"],
        "videos_unchanged": _query(heldout_db, videos_sql) == before["videos"],
        "apply_output": apply_text,
        "flows_csv": flows.read_text(),
    }


def _true_van_crossings(truth: dict) -> int:
    return sum(1 for c in truth["line_crossings"] if c["class"] == "van")


def main_(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = run(args.out)
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(f"labelled for training (through the UI API): {result['labelled_for_training']}")
    print(result["train_output"])
    print(f"held-out clip (seed 13), every track labelled with its true class: {result['heldout_tracks']} tracks")
    print(result["heldout_text"])
    print(f"van precision {result['van_precision']}, recall {result['van_recall']}")
    print(f"van crossings: {result['van_crossings_before_apply']} before apply, {result['van_crossings_after_apply']} "
          f"after, {result['true_van_crossings']} true; points unchanged {result['points_unchanged']}, "
          f"videos unchanged {result['videos_unchanged']}")  # fmt: skip
    print(result["apply_output"])
    print(result["flows_csv"])


if __name__ == "__main__":
    main_()
