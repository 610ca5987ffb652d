"""The whole ``process`` against a reference pipeline on the real clips: frames per second, side by side.

    python tests/benchmarks/pipeline_speed.py                 # all 7 clips, native and 10 fps (about 40 min)
    python tests/benchmarks/pipeline_speed.py --quick         # 3 clips at 10 fps (about 8 min)
    python tests/benchmarks/pipeline_speed.py --json out.json --backend onnx

Ours is the job itself, :func:`app.job.driver.process_videos`, in this process, with the official YOLOv5n
weights from ../shared (imported), over one night's folder holding a copy of each clip of
../shared/data/videos (named for its camera, with a zones file holding one horizontal counting line at 55 %
of the frame height): decode, detect, track, line crossings and the DuckDB writes, everything a nightly run
does, timed from the call to its return (model loading and database setup included). It runs twice: in the
driver (the default), and with ``--workers 2`` (two worker processes of one torch thread each: frames of
two videos in flight, no OpenMP pool shared with the decoding thread).

The reference is what one assembles from the usual parts, as a plain loop over the same clips in this same
process and torch: OpenCV decoding, the ``yolov5`` package (fused yolov5n with the same tensors, its
letterbox, its ``non_max_suppression`` and ``scale_boxes``), a BoxMOT tracker, and a line counter on the same
line and box anchor (bottom centre). Its clock starts after the model is built (so it is timed warm, we are
not).

Two pairings, each at the same sampling (every frame, and 10 fps: the frame nearest each 0.1 s, the others
grabbed but not decoded, on both sides):

- motion only: ours (``--reid none``) against BoxMOT ByteTrack;
- with appearance: ours with the ResNet36 embedder (the demo weights) against BoxMOT StrongSORT with the
  OSNet-x0.25 ONNX from ../shared.

Both sides detect at confidence 0.25 and NMS IoU 0.45 (YOLOv5's defaults), vehicle classes only (COCO car,
bus, truck); the trackers then apply their own thresholds (ours keeps 0.5, paper section 5.1). Both sides
see the same frames. Speed-up = reference wall time / our wall time over the night. The machine must be
otherwise idle: with torch's two threads on two cores, any other process costs the side it overlaps far
more than its share (OpenMP threads spin-waiting for a descheduled partner).

Our time split comes from the job's own stage clocks (``process --json`` prints it as ``stage_seconds``).

``--before REV`` adds a before/after comparison of our own side: the tree of git revision REV (``git
archive``, nothing checked out) and the working tree each run ``traffic-job process`` over the night as a
fresh process, back to back, so both pay the same start-up (python and torch imports).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from bench_env import ROOT, SHARED, cpu_banner, cpu_facts, reexec_inside

VIDEOS = SHARED / "videos"
YOLOV5N = SHARED / "weights" / "yolov5n-coco" / "yolov5n.pt"
OSNET = SHARED / "weights" / "osnet-x0_25-msmt17" / "osnet_x0_25_msmt17.onnx"
RESNET36 = ROOT / "app" / "reid" / "weights" / "demo_resnet36.pt"
QUICK_CLIPS = (
    "saoyan_vehiclecounting/test.mp4",
    "intel_sample_videos/car-detection.mp4",
    "vehicle_detection_haarcascades/video2.avi",
)
LINE_AT = 0.55  # the counting line's height, as a fraction of the frame height
COCO_VEHICLES = [2, 5, 7]  # car, bus, truck
CONF, IOU = 0.25, 0.45
PAIRINGS = {"motion": ("none", "bytetrack"), "appearance": ("resnet36", "strongsort")}
LAUNCH_ENV = dict(os.environ)
"""The environment as the benchmark started: importing the reference's ``yolov5`` sets ``OMP_NUM_THREADS`` (to
cores - 1, so 1 on a 2-core machine) in ``os.environ``, which a new ``traffic-job process`` would inherit and obey
(ONNX Runtime's threads, :func:`app.detect.onnx_backend.default_threads`): our new processes get this instead."""


@dataclass(frozen=True)
class Clip:
    source: Path
    camera: str
    width: int
    height: int
    fps: float
    frames: int


def find_clips(quick: bool) -> list[Clip]:
    from app.video.reader import probe

    paths = (
        [VIDEOS / name for name in QUICK_CLIPS]
        if quick
        else sorted(VIDEOS.glob("*/*.avi")) + sorted(VIDEOS.glob("*/*.mp4"))
    )
    clips = []
    for path in paths:
        info = probe(path)
        camera = f"{path.parent.name}-{path.stem}".replace("_", "-")
        clips.append(Clip(path, camera, info.width, info.height, info.fps, info.frame_count))
    return clips


def stage_night(clips: list[Clip], folder: Path) -> tuple[Path, Path]:
    """One night's folder: a copy of each clip named for its camera, and a zones folder with each one's line."""
    videos, zones = folder / "videos", folder / "zones"
    videos.mkdir(parents=True)
    zones.mkdir()
    for clip in clips:
        shutil.copyfile(clip.source, videos / f"{clip.camera}_20260101T000000{clip.source.suffix}")
        y = round(LINE_AT * clip.height)
        (zones / f"{clip.camera}.yaml").write_text(
            f"camera: {clip.camera}\nframe_size: [{clip.width}, {clip.height}]\nanchor: bottom_center\n"
            f"lines:\n  - id: count\n    points: [[0, {y}], [{clip.width}, {y}]]\n    directions: [down, up]\n"
        )
    return videos, zones


# --------------------------------------------------------------------------- ours


def run_ours(
    clips: list[Clip], folder: Path, sample_fps: float | None, reid: str, backend: str, workers: int,
    precision: str = "auto",
) -> dict:  # fmt: skip
    """The night through :func:`app.job.driver.process_videos` in this process (``workers`` > 1: that many
    worker processes, each with cores / workers torch threads, as ``process --workers``)."""
    import duckdb

    from app.config import ScaleConfig, load_job
    from app.job.driver import process_videos

    videos, zones = stage_night(clips, folder)
    database = folder / "traffic.duckdb"
    overrides = {
        "output": {"database": str(database), "zones": str(zones)},
        "detector": {"weights": str(YOLOV5N), "conf_threshold": CONF, "iou_threshold": IOU, "backend": backend,
                     "precision": precision},
        "tracker": {"reid": reid, "reid_weights": str(RESNET36) if reid != "none" else None},
        "video": {"sample_fps": sample_fps},
    }  # fmt: skip
    config = replace(load_job(None, overrides), scale=ScaleConfig(workers=workers))
    messages: list[str] = []
    started = time.perf_counter()
    report = process_videos(config, [videos], ["pipeline_speed"], progress=False, log=messages.append)
    wall = time.perf_counter() - started
    ran = next((m.removeprefix("detector: ") for m in messages if m.startswith("detector: ")), "?")
    failed = [o for o in report.outcomes if o.status != "done"]
    if failed:
        raise SystemExit(f"our run failed: {failed[0].video.path}: {failed[0].error}")
    with contextlib.closing(duckdb.connect(str(database), read_only=True)) as con:
        crossings = con.execute("SELECT count(*) FROM line_crossings").fetchone()[0]
    frames = sum(o.video.frames_decoded or 0 for o in report.outcomes)
    return {"wall_s": wall, "frames": frames, "crossings": int(crossings),
            "seconds": report.stage_seconds(), "detector": ran}  # fmt: skip


def run_ours_cli(tree: Path, clips: list[Clip], folder: Path, sample_fps: float | None, reid: str) -> dict:
    """Our side as a user runs it: ``traffic-job process`` in a new process, with the code of ``tree``."""
    videos, zones = stage_night(clips, folder)
    job = folder / "job.toml"
    job.write_text(f"[detector]\nconf_threshold = {CONF}\niou_threshold = {IOU}\n")
    args = ["process", str(videos), "--db", str(folder / "traffic.duckdb"), "--zones", str(zones), "--job", str(job)]
    args += ["--weights", str(YOLOV5N), "--reid", reid, "--sample-fps", str(sample_fps or "native")]
    args += ["--json", "--quiet"]
    if reid != "none":
        args += ["--reid-weights", str(RESNET36)]
    env = {**LAUNCH_ENV, "PYTHONPATH": str(tree)}
    started = time.perf_counter()  # python -m app: what the console script runs, in any revision's tree
    done = subprocess.run([sys.executable, "-m", "app", *args], env=env, cwd=tree, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{tree}: process failed ({done.returncode}):\n{done.stderr[-2000:]}")
    frames = sum(v["frames"] for v in json.loads(done.stdout)["videos"])
    return {"wall_s": wall, "frames": frames}


def run_reference_cli(clips: list[Clip], sample_fps: float | None) -> dict:
    """The reference as its user runs it: a new process that imports torch, yolov5 and boxmot, builds the model
    and runs :meth:`Reference.run_night`; ``wall_s`` is the whole process, ``loop_s`` its frame loops."""
    names = [str(clip.source.relative_to(VIDEOS)) for clip in clips]
    code = ("import json; from pipeline_speed import Reference, find_named_clips; "
            f"got = Reference('bytetrack').run_night(find_named_clips({names!r}), {sample_fps!r}); "
            "print('\\n' + json.dumps(got))")  # fmt: skip
    env = {**LAUNCH_ENV, "PYTHONPATH": os.pathsep.join((str(Path(__file__).parent), str(ROOT)))}
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"the reference failed ({done.returncode}):\n{done.stderr[-2000:]}")
    got = json.loads(done.stdout.strip().splitlines()[-1])
    return {**got, "loop_s": got["wall_s"], "wall_s": wall}


def export_tree(revision: str, folder: Path) -> Path:
    """The files of git ``revision`` under ``folder`` (git archive: the repository's state is not touched)."""
    folder.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def run_before_after(revision: str, clips: list[Clip], samplings: tuple, tmp: Path) -> list[dict]:
    before = export_tree(revision, tmp / "before-tree")
    rows = []
    for pairing, (reid, _) in PAIRINGS.items():
        for sample_fps in samplings:
            got = {side: run_ours_cli(tree, clips, tmp / f"{side}-{pairing}-{sample_fps}", sample_fps, reid)
                   for side, tree in (("before", before), ("after", ROOT))}  # fmt: skip
            row = {"pairing": pairing, "sampling": sample_fps or "native", "revision": revision,
                   "before_fps": got["before"]["frames"] / got["before"]["wall_s"],
                   "after_fps": got["after"]["frames"] / got["after"]["wall_s"],
                   "speedup": got["before"]["wall_s"] / got["after"]["wall_s"]}  # fmt: skip
            print(f"  before/after {pairing:<10} {str(row['sampling']):>6}: {row['before_fps']:.1f} -> "
                  f"{row['after_fps']:.1f} fps ({row['speedup']:.2f}x)", flush=True)  # fmt: skip
            rows.append(row)
    return rows


# --------------------------------------------------------------------------- reference


class Reference:
    """YOLOv5 (pip package) + a BoxMOT tracker + a line counter, the way such a pipeline is usually written."""

    def __init__(self, tracker: str) -> None:
        import torch
        from detector_speed import our_models, reference_model

        logging.getLogger("yolov5").setLevel(logging.WARNING)
        state, _ = our_models(torch, "n")
        self.model = reference_model(torch, "n", state)
        self.tracker_kind = tracker

    def new_tracker(self, fps: float):
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            if self.tracker_kind == "bytetrack":
                from boxmot import ByteTrack

                return ByteTrack(frame_rate=round(fps))
            from boxmot import StrongSort
            from boxmot.reid.backends import dependencies

            # boxmot pins onnxruntime==1.24.3 for its ONNX ReID and pip-installs it at run time when another
            # release is there; both sides run on the one onnxruntime of the benchmarks' environment (bench_env),
            # so any release from boxmot's own minimum on will do
            dependencies.REID_BACKEND_REQUIREMENTS["onnx"] = (f"onnxruntime{dependencies.ONNX_RUNTIME_MIN_VERSION}",)
            return StrongSort(reid_weights=OSNET, device="cpu", half=False)

    def run_night(self, clips: list[Clip], sample_fps: float | None) -> dict:
        night = {"wall_s": 0.0, "frames": 0, "crossings": 0, "seconds": {}}
        for clip in clips:
            got = self.run(clip, sample_fps)
            for key in ("wall_s", "frames", "crossings"):
                night[key] += got[key]
            for stage, seconds in got["seconds"].items():
                night["seconds"][stage] = night["seconds"].get(stage, 0.0) + seconds
        return night

    def run(self, clip: Clip, sample_fps: float | None) -> dict:
        import cv2
        import numpy as np
        import torch
        from yolov5.utils.augmentations import letterbox
        from yolov5.utils.general import non_max_suppression, scale_boxes

        fps = sample_fps if sample_fps and sample_fps < clip.fps else clip.fps
        tracker = self.new_tracker(fps)
        line_y = LINE_AT * clip.height
        last_y: dict[int, float] = {}
        crossings = 0
        seconds = dict.fromkeys(("decode", "preprocess", "detector", "postprocess", "tracker", "counting"), 0.0)
        frames = 0
        started = time.perf_counter()
        capture = cv2.VideoCapture(str(clip.source))
        index, next_t = -1, 0.0
        while True:
            tick = time.perf_counter()
            if not capture.grab():
                break
            index += 1
            t = index / clip.fps
            if sample_fps and sample_fps < clip.fps and t + 0.5 / clip.fps < next_t:
                seconds["decode"] += time.perf_counter() - tick
                continue
            next_t += 1.0 / fps
            ok, image = capture.retrieve()
            if not ok:
                break
            now = time.perf_counter()
            seconds["decode"] += now - tick
            tick = now
            padded = letterbox(image, 640, stride=32, auto=True)[0]
            x = torch.from_numpy(np.ascontiguousarray(padded[:, :, ::-1].transpose(2, 0, 1))).float()[None] / 255
            now = time.perf_counter()
            seconds["preprocess"] += now - tick
            tick = now
            with torch.inference_mode():
                prediction = self.model(x)[0]
            now = time.perf_counter()
            seconds["detector"] += now - tick
            tick = now
            det = non_max_suppression(prediction, CONF, IOU, classes=COCO_VEHICLES)[0]
            det[:, :4] = scale_boxes(x.shape[2:], det[:, :4], image.shape).round()
            dets = det.numpy()
            now = time.perf_counter()
            seconds["postprocess"] += now - tick
            tick = now
            tracks = tracker.update(dets, image)
            now = time.perf_counter()
            seconds["tracker"] += now - tick
            tick = now
            for _, _, _, y2, track_id in tracks[:, :5]:
                before = last_y.get(int(track_id))
                if before is not None and (before < line_y) != (y2 < line_y):
                    crossings += 1
                last_y[int(track_id)] = y2
            seconds["counting"] += time.perf_counter() - tick
            frames += 1
        capture.release()
        return {"wall_s": time.perf_counter() - started, "frames": frames, "crossings": crossings, "seconds": seconds}


# --------------------------------------------------------------------------- the run


def run(
    quick: bool, backend: str = "auto", samplings: tuple | None = None, before: str | None = None,
    clips: list[str] | None = None, repeats: int = 1, pairings: list[str] | None = None, precision: str = "auto",
    workers2: bool = True,
) -> dict:  # fmt: skip
    """The night (every clip, or ``clips``) through ours, serial and with 2 workers, and the reference, at each
    sampling; ``repeats`` times each, alternating ours and the reference, ratios taken within each repeat."""
    import numpy as np
    import torch

    for path in (YOLOV5N, OSNET):
        if not path.is_file():
            raise SystemExit(f"needs {path} (../shared)")
    found = find_named_clips(clips) if clips else find_clips(quick)
    samplings = samplings or ((10.0,) if quick else (None, 10.0))
    results = {"torch": torch.__version__, "threads": torch.get_num_threads(), "backend": backend,
               "precision": precision, "repeats": repeats, "cpu_facts": cpu_facts(),
               "clips": [str(c.source.relative_to(VIDEOS)) for c in found], "rows": []}  # fmt: skip
    print(cpu_banner(results["cpu_facts"]), flush=True)
    chosen = {name: PAIRINGS[name] for name in (pairings or PAIRINGS)}
    references = {name: Reference(tracker) for name, (_, tracker) in chosen.items()}
    sides = ("ours", "ours_workers2", "reference") if workers2 else ("ours", "reference")
    with tempfile.TemporaryDirectory(prefix="pipeline-speed-") as tmp:
        for pairing, (reid, _) in chosen.items():
            for sample_fps in samplings:
                runs: dict[str, list[dict]] = {side: [] for side in sides}
                loads = [Path("/proc/loadavg").read_text().split()[0]]
                for repeat in range(repeats):
                    where = Path(tmp) / f"{pairing}-{sample_fps}-{repeat}"
                    runs["ours"].append(run_ours(found, where / "serial", sample_fps, reid, backend, 1, precision))
                    if workers2:
                        runs["ours_workers2"].append(
                            run_ours(found, where / "workers2", sample_fps, reid, backend, 2, precision)
                        )
                    runs["reference"].append(references[pairing].run_night(found, sample_fps))
                    loads.append(Path("/proc/loadavg").read_text().split()[0])
                row = {"pairing": pairing, "sampling": sample_fps or "native", "loadavg_1min": loads}
                for side in sides:
                    walls = [r["wall_s"] for r in runs[side]]
                    row[side] = dict(runs[side][int(np.argsort(walls)[len(walls) // 2])], walls=walls)
                    row[side]["fps"] = row[side]["frames"] / row[side]["wall_s"]
                ref_walls = np.array(row["reference"]["walls"])
                row["speedups"] = (ref_walls / np.array(row["ours"]["walls"])).tolist()
                row["speedup"] = float(np.median(row["speedups"]))
                if workers2:
                    row["speedup_workers2"] = float(np.median(ref_walls / np.array(row["ours_workers2"]["walls"])))
                results["rows"].append(row)
                print(_row_line(row), flush=True)
        if before:
            results["before_after"] = run_before_after(before, found, samplings, Path(tmp))
    return results


def find_named_clips(names: list[str]) -> list[Clip]:
    from app.video.reader import probe

    clips = []
    for name in names:
        path = VIDEOS / name
        if not path.is_file():
            raise SystemExit(f"no clip {path}")
        info = probe(path)
        camera = f"{path.parent.name}-{path.stem}".replace("_", "-")
        clips.append(Clip(path, camera, info.width, info.height, info.fps, info.frame_count))
    return clips


def _row_line(row: dict) -> str:
    o, w, r = row["ours"], row.get("ours_workers2"), row["reference"]
    workers = f", 2 workers {w['fps']:.1f} fps" if w else ""
    ratios = " ".join(f"{s:.2f}" for s in row["speedups"])
    return (
        f"  {row['pairing']:<10} {str(row['sampling']):>6}: ours [{o['detector']}] {o['frames']} frames "
        f"{o['fps']:.1f} fps ({o['crossings']} crossings){workers}, reference {r['frames']} frames {r['fps']:.1f} "
        f"fps ({r['crossings']} crossings): {row['speedup']:.2f}x (each repeat {ratios}; load average "
        f"{' -> '.join(row['loadavg_1min'])})"
    )


REFERENCE_STAGES = ("decode", "preprocess", "detector", "postprocess", "tracker", "counting")


def format_tables(results: dict) -> str:
    from app.common.stage_clock import STAGES

    names = {
        "motion": ("ours, no ReID", "YOLOv5 + ByteTrack"),
        "appearance": ("ours, ResNet36", "YOLOv5 + StrongSORT (OSNet)"),
    }
    lines = [
        f"End to end, {len(results['clips'])} clip(s) (torch {results['torch']}, {results['threads']} threads, our "
        f"detector backend {results['backend']}, precision {results['precision']}; {results['repeats']} repeat(s), "
        "ours and the reference alternating, speed-up = median of the per-repeat ratios):",
        "",
        "| pairing | sampling | ours ran | frames | reference fps | ours fps | speed-up | ours `--workers 2` fps "
        "| speed-up | crossings ours / ref | load average |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t in results["rows"]:
        ours_name, ref_name = names[t["pairing"]]
        o, w, r = t["ours"], t.get("ours_workers2"), t["reference"]
        two = f"{w['fps']:.1f} | {t['speedup_workers2']:.2f}x" if w else "- | -"
        lines.append(
            f"| {ours_name} vs {ref_name} | {t['sampling']} | {o['detector']} | {o['frames']} | {r['fps']:.1f} | "
            f"{o['fps']:.1f} | {t['speedup']:.2f}x | {two} | {o['crossings']} / {r['crossings']} | "
            f"{' -> '.join(t['loadavg_1min'])} |"
        )
    if results.get("before_after"):
        lines += [
            "",
            f"Ours before ({results['before_after'][0]['revision']}) and after, each `traffic-job process` "
            "as a new process:",
            "",
            "| pairing | sampling | before fps | after fps | speed-up |",
            "|---|---|---|---|---|",
        ]
        for r in results["before_after"]:
            lines.append(
                f"| {r['pairing']} | {r['sampling']} | {r['before_fps']:.1f} | {r['after_fps']:.1f} | "
                f"{r['speedup']:.2f}x |"
            )
    lines += ["", "Where the time goes (% of each side's wall time):", ""]
    lines.append("| pairing | sampling | side | " + " | ".join(STAGES) + " |")
    lines.append("|---|---|---|" + "---|" * len(STAGES))
    for t in results["rows"]:
        for side in ("ours", "reference"):
            wall = t[side]["wall_s"]
            seconds = dict(t[side]["seconds"])
            if side == "reference":
                seconds["analytics"] = seconds.pop("counting")
            cells = [f"{100 * seconds[s] / wall:.1f}" if s in seconds else "-" for s in STAGES]
            lines.append(f"| {t['pairing']} | {t['sampling']} | {side} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    reexec_inside(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 clips at 10 fps only")
    parser.add_argument("--backend", choices=["auto", "torch", "onnx"], default="auto", help="our detector backend")
    parser.add_argument("--precision", choices=["auto", "float32", "bfloat16"], default="auto", help="ours")
    parser.add_argument("--clips", nargs="+", metavar="DIR/FILE", help="these clips of ../shared/data/videos only")
    parser.add_argument("--native-only", action="store_true", help="only at the native rate")
    parser.add_argument("--pairings", nargs="+", choices=sorted(PAIRINGS), help="default: both")
    parser.add_argument("--repeats", type=int, default=1, help="alternating runs of each side")
    parser.add_argument("--no-workers2", action="store_true", help="skip our --workers 2 runs")
    parser.add_argument("--before", metavar="REV", help="also compare our side with git revision REV")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    if not VIDEOS.is_dir():
        sys.exit(f"needs the clips in {VIDEOS} (../shared)")
    results = run(args.quick, args.backend, (None,) if args.native_only else None, args.before, args.clips,
                  args.repeats, args.pairings, args.precision, not args.no_workers2)  # fmt: skip
    print("\n" + format_tables(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
