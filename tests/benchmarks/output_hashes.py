"""Hashes of what the job outputs, to show that a refactor changed nothing (issue 26's "same outputs").

    python tests/benchmarks/output_hashes.py [--only kitti saoyan demo clip] [--json out.json]

Runs only the command line (no internal API), so the same script scores the code before and after a restructuring:

- ``kitti``: the 10 KITTI tracking sequences' PointRCNN detections (``../shared/data/kitti-tracking``), written as
  MOTChallenge det files (score as a probability, boxes >= 0.1), tracked by ``traffic-job track`` at 10 fps with
  each preset (``--conf 0.731``, counting and moving ``--low-conf 0.1``); the hash of every output track file.
- ``saoyan``: ``traffic-job process`` over the shared saoyan clip with its YOLOv5n det file and the shared camera
  file, at native, 10 and 5 fps, both presets; the counts per line and the hash of the stored ``line_crossings``
  and ``track_points`` (ordered, every column but the video id).
- ``demo``: ``traffic-job demo --json --quiet``; its printed figures and the hash of its stored tracks.
- ``clip``: ``traffic-job process`` with the official YOLOv5n COCO weights (imported by ``detector import``) on
  ``vehicle_detection_haarcascades/video1.avi`` at native rate, detector included; the hash of the stored tracks,
  and under ``own_size`` the same with ``--own-size`` (video1 is 320 x 240).

Prints one JSON object; two runs agree exactly where the outputs did not change.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_env import ROOT, SHARED, cpu_banner  # noqa: E402

SEQUENCES = ("0000", "0002", "0003", "0004", "0005", "0007", "0009", "0011", "0017", "0020")
HIGH = 1.0 / (1.0 + math.exp(-1.0))
TABLE_ORDER = {
    "line_crossings": "track_id, line_id, frame",
    "track_points": "track_id, frame",
    "tracks": "track_id",
}


def traffic_job(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "app", *args], check=True, cwd=ROOT, capture_output=True, text=True)
    return done.stdout


def digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def table_hash(db: Path, table: str) -> str:
    import duckdb

    con = duckdb.connect(str(db), read_only=True)
    columns = [row[0] for row in con.sql(f"DESCRIBE {table}").fetchall() if row[0] != "video_id"]
    rows = con.sql(f"SELECT {', '.join(columns)} FROM {table} ORDER BY {TABLE_ORDER[table]}").fetchall()
    con.close()
    return digest(repr(rows).encode())


def pointrcnn_as_mot(source: Path, target: Path) -> None:
    """PointRCNN KITTI lines ``frame,type,x1,y1,x2,y2,score,...`` (score a logit) as MOTChallenge det lines."""
    lines = []
    for line in source.read_text().splitlines():
        parts = line.split(",")
        frame, (x1, y1, x2, y2), logit = int(parts[0]), map(float, parts[2:6]), float(parts[6])
        score = 1.0 / (1.0 + math.exp(-logit))
        if score >= 0.1:
            lines.append(f"{frame + 1},-1,{x1:.4f},{y1:.4f},{x2 - x1:.4f},{y2 - y1:.4f},{score:.6f},2,-1,-1")
    target.write_text("\n".join(lines) + "\n")


def kitti(tmp: Path) -> dict:
    dets = tmp / "kitti-dets"
    dets.mkdir()
    for seq in SEQUENCES:
        pointrcnn_as_mot(SHARED / "kitti-tracking" / "det_pointrcnn_car" / f"{seq}.txt", dets / f"{seq}.txt")
    result = {}
    for preset in ("paper", "counting", "moving"):
        out = tmp / f"kitti-{preset}"
        extra = ["--low-conf", "0.1"] if preset != "paper" else []
        traffic_job(
            "track",
            "--detections",
            str(dets),
            "--out",
            str(out),
            "--fps",
            "10",
            "--preset",
            preset,
            "--conf",
            f"{HIGH:.6f}",
            *extra,
        )
        result[preset] = {seq: digest((out / f"{seq}.txt").read_bytes()) for seq in SEQUENCES}
        result[preset]["all"] = digest("".join(result[preset][seq] for seq in SEQUENCES).encode())
    return result


def saoyan(tmp: Path) -> dict:
    import duckdb

    clip, counts = SHARED / "videos" / "saoyan_vehiclecounting", SHARED / "counts"
    videos, zones = tmp / "saoyan-videos", tmp / "saoyan-zones"
    videos.mkdir()
    zones.mkdir()
    (videos / "saoyan_20261212T060000.mp4").symlink_to(clip / "test.mp4")
    (videos / "saoyan_20261212T060000.yolov5n.det.txt").symlink_to(clip / "test.yolov5n.det.txt")
    (zones / "saoyan.yaml").write_text((counts / "saoyan.yaml").read_text())
    result = {}
    for preset in ("paper", "counting"):
        for rate in ("native", "10", "5"):
            run = tmp / f"saoyan-{preset}-{rate}"
            run.mkdir()
            value = '"native"' if rate == "native" else rate
            (run / "job.toml").write_text(f'[video]\nsample_fps = {value}\n[tracker]\npreset = "{preset}"\n')
            db = run / "t.duckdb"
            traffic_job(
                "process",
                str(videos),
                "--job",
                str(run / "job.toml"),
                "--db",
                str(db),
                "--zones",
                str(zones),
                "--detections",
                str(videos),
                "--quiet",
            )
            con = duckdb.connect(str(db), read_only=True)
            found = con.sql("SELECT line_id, count(DISTINCT track_id) FROM line_crossings GROUP BY 1 ORDER BY 1")
            per_line = {line: int(n) for line, n in found.fetchall()}
            con.close()
            result[f"{preset} {rate}"] = {
                "counts": per_line,
                "line_crossings": table_hash(db, "line_crossings"),
                "track_points": table_hash(db, "track_points"),
            }
    return result


def demo(tmp: Path) -> dict:
    out = tmp / "demo"
    figures = json.loads(traffic_job("demo", "--out", str(out), "--json", "--quiet"))
    for volatile in ("database", "out_dir", "wall_s"):
        figures.pop(volatile, None)
    return {
        "figures": figures,
        "tracks": table_hash(out / "traffic.duckdb", "tracks"),
        "track_points": table_hash(out / "traffic.duckdb", "track_points"),
    }


def clip(tmp: Path) -> dict:
    weights = tmp / "yolov5n.tj.pt"
    traffic_job("detector", "import", str(SHARED / "weights" / "yolov5n-coco" / "yolov5n.pt"), "--out", str(weights))
    videos = tmp / "clip-videos"
    videos.mkdir()
    (videos / "video1_20261212T060000.avi").symlink_to(
        SHARED / "videos" / "vehicle_detection_haarcascades" / "video1.avi"
    )
    (tmp / "clip.toml").write_text(f'[video]\nsample_fps = "native"\n[detector]\nweights = "{weights}"\n')
    result = {}
    for name, extra in (("", []), ("own_size", ["--own-size"])):
        db = tmp / f"clip{name}.duckdb"
        traffic_job("process", str(videos), "--job", str(tmp / "clip.toml"), "--db", str(db), "--quiet", *extra)
        hashes = {"tracks": table_hash(db, "tracks"), "track_points": table_hash(db, "track_points")}
        result.update(hashes if not name else {name: hashes})
    return result


SECTIONS = {"kitti": kitti, "saoyan": saoyan, "demo": demo, "clip": clip}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="+", choices=sorted(SECTIONS), default=list(SECTIONS))
    parser.add_argument("--json", type=Path, help="Also write the result here.")
    args = parser.parse_args()
    print(cpu_banner(), file=sys.stderr, flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout
    result: dict = {"commit": commit.strip()}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.only:
            (Path(tmp) / name).mkdir()
            result[name] = SECTIONS[name](Path(tmp) / name)
            print(f"{name}: done", file=sys.stderr, flush=True)
    text = json.dumps(result, indent=1, sort_keys=True)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
