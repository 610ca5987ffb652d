"""How ``traffic-job process`` scales: time against video length with memory flat, and detector cost against input size.

    python tests/benchmarks/process_scaling.py --quick      # 1- and 5-minute clips, 5 detector repeats (~70 s)
    python tests/benchmarks/process_scaling.py              # adds the 30-minute clip (~5 min)
    python tests/benchmarks/process_scaling.py --json out.json --keep --threads 0

Runs with any python that can import ``app`` (the project venv or the benchmark venv); it does not re-exec.

1. Length. Synthetic clips (:func:`app.video.synthetic.render_scene`, 320 x 180 at 10 fps) of 5 s (the fixed
   start-up cost, processed 3 times, median kept), 1, 5 and 30 minutes (quick: no 30). Each is rendered in a
   child process and processed by the real job in another: ``traffic-job process CLIP --db D --weights
   demo_yolov5n_aifi.pt --zones Z --json --quiet`` (the console script beside this python). The parent
   waits with ``os.wait4``, so the child's own rusage gives its CPU time; its peak RSS is the last ``VmHWM``
   read from ``/proc/PID/status`` (``ru_maxrss`` would report the forking parent's size when that is
   larger, as under perf_suite.py). Its RSS is also sampled from ``/proc/PID/statm`` while it runs, to tell
   growth while frames stream from the spike when the results are stored. Seconds per video-minute =
   (wall(L) - wall(5 s)) / (L - 5 s) in minutes: the marginal cost, start-up (imports, model load, database)
   taken out. Linear when the longest clip's figure is within 15 % of the 1-minute one; memory flat when its
   peak RSS is within 15 % of the 1-minute one. Verdicts are printed, never asserted.
2. Resolution. The official YOLOv5n (../shared/data/weights/yolov5n-coco/yolov5n.pt, imported by
   ``load_detector``) at img_size 320, 480, 640 and 960, batch 1, torch and ONNX Runtime backends: median wall
   and CPU time of a whole ``Detector.detect([frame])`` on a 1280 x 720 frame (frame 300 of a shared video,
   upscaled), ms per megapixel of the letterboxed network input, and a line fixed_ms + slope x MP through
   the sizes. Skipped when ../shared is absent.

Torch runs on 1 thread by default (``--threads``): on this shared 2-core machine torch's default of 2 made
``process`` 5x slower (600 frames: 45 s instead of 9 s) and one 640 px forward 760 ms instead of 45 ms, from
OpenMP threads spin-waiting for a descheduled partner, so lengths measured minutes apart were not comparable.

Measured (2 cores, other benchmarks running alongside, load 2.5-4), project venv, full run 285 s:

    clip    frames  wall s  CPU s  frames/s  s/video-min  x 1 min  peak RSS MiB  streaming RSS MiB  render peak MiB
    5 s         50     3.8    3.3      13.3            -        -           497                  -               70
    1 min      600     8.8    8.1      68.3         5.48     1.00           496          477 -> 478               75
    5 min     3000    31.4   30.7      95.4         5.63     1.03           509          479 -> 480              102
    30 min   18000   180.2  180.0      99.9         5.90     1.08           552          482 -> 497              286

    linear: yes (1.08, CPU 1.14); peak RSS 30 min / 1 min = 1.11, RSS while streaming 1.04.
    Two earlier full runs: x 1 min at 30 min 1.08 and 1.30 (the 1-minute marginal time is ~4 s, so start-up
    noise moves it); 5 -> 30 min stayed within 5 % in all three.

    detect() ms, 1280x720 frame   320x192  480x288  640x384  960x544   fit
    torch                            20.3     29.9     49.2     99.7   7.3 ms + 175 ms/MP
    onnx                             11.2     24.3     41.8     79.3   3.7 ms + 146 ms/MP

Quick run in the benchmark venv (torch 2.14.1): 67 s; 1 and 5 min at 5.19 and 5.10 s per video-minute; peak
RSS 913-917 MiB there (the same job takes ~500 MiB in the project venv: the import footprint differs).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))  # the detector part imports app in this process, as soak.py does
SHARED = ROOT.parent / "shared" / "data"
YOLOV5N = SHARED / "weights" / "yolov5n-coco" / "yolov5n.pt"
FRAME_VIDEO = SHARED / "videos" / "saoyan_vehiclecounting" / "test.mp4"
DEMO_WEIGHTS = ROOT / "app" / "detect" / "weights" / "demo_yolov5n_aifi.pt"

CAMERA = "scaling"
FRAME_SIZE = (320, 180)  # width, height of the synthetic clips
FPS = 10.0
STARTUP_S = 5.0
STARTUP_REPEATS = 3
"""The start-up clip is processed this often and its median run kept: it is subtracted from every length, so
its noise (about 0.5 s here) would otherwise be 10-15 % of the 1-minute clip's marginal time."""
LENGTHS_MIN = {True: (1, 5), False: (1, 5, 30)}  # by quick
IMG_SIZES = (320, 480, 640, 960)
BACKENDS = ("torch", "onnx")
SOURCE_SHAPE = (720, 1280)  # height, width of the frame given to detect()
LINEAR_TOLERANCE = 0.15
FLAT_TOLERANCE = 0.15
RSS_POLL_S = 0.25
DEFAULT_THREADS = 1
"""One torch thread: on a shared 2-core machine two OpenMP threads spin-wait whenever the other is descheduled,
which made the same forward 5-10x slower in wall and CPU time from one run to the next (measured here)."""
PAGE = os.sysconf("SC_PAGE_SIZE")

RENDER_CHILD = """
import sys
from datetime import datetime
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from app.video.scene import SceneSpec
from app.video.synthetic import render_scene
render_scene(SceneSpec(width=int(sys.argv[4]), height=int(sys.argv[5]), fps=float(sys.argv[6]),
                       duration_s=float(sys.argv[3]), seed=int(sys.argv[7])),
             Path(sys.argv[2]), camera=sys.argv[8], start=datetime(2024, 3, 1, 6, 0, 0))
"""


def _progress(message: str) -> None:
    print(f"[process_scaling] {message}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- child processes


def _rss_mib(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/statm") as statm:
            return int(statm.read().split()[1]) * PAGE / 2**20
    except (OSError, IndexError, ValueError):
        return None


def _hiwater_mib(pid: int) -> float | None:
    """The process's peak RSS so far (VmHWM) in MiB: that of its current program only, unlike ``ru_maxrss``,
    which keeps the size of the parent it was forked from (a big benchmark parent would hide the job's own)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except (OSError, IndexError, ValueError):
        return None
    return None


def run_child(command: list[str], stdout_path: Path, stderr_path: Path, env: dict[str, str] | None = None) -> dict:
    """Run ``command`` to its end; wall seconds, exit code, the child's own peak RSS (its last VmHWM reading;
    ``wait4``'s ``ru_maxrss`` when none was read) and CPU seconds (from ``wait4``) and its RSS sampled every
    RSS_POLL_S as (seconds since start, MiB) pairs."""
    samples: list[tuple[float, float]] = []
    hiwater = None
    with stdout_path.open("wb") as out, stderr_path.open("wb") as err:
        start = time.perf_counter()
        child = subprocess.Popen(command, stdout=out, stderr=err, cwd=ROOT, env=env)
        while True:
            pid, status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            rss = _rss_mib(child.pid)
            if rss is not None:
                samples.append((time.perf_counter() - start, rss))
            hiwater = _hiwater_mib(child.pid) or hiwater
            time.sleep(RSS_POLL_S)
        wall = time.perf_counter() - start
    child.returncode = os.waitstatus_to_exitcode(status)  # reaped here, so Popen must not wait for it again
    return {
        "wall_s": wall,
        "exit_code": child.returncode,
        "peak_rss_mib": hiwater if hiwater is not None else usage.ru_maxrss / 1024,  # ru_maxrss: KiB on Linux
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "rss_samples": samples,
    }


def traffic_job_command() -> list[str]:
    """The console script beside this python, else ``python -m app``."""
    script = Path(sys.executable).with_name("traffic-job")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "app"]


def render_clip(work: Path, name: str, duration_s: float, seed: int) -> dict:
    """Render one clip in a child process into work/clips/name, its camera file into work/zones/name."""
    out_dir, zones = work / "clips" / name, work / "zones" / name
    command = [
        sys.executable,
        "-c",
        RENDER_CHILD,
        str(ROOT),
        str(out_dir),
        str(duration_s),
        str(FRAME_SIZE[0]),
        str(FRAME_SIZE[1]),
        str(FPS),
        str(seed),
        CAMERA,
    ]
    usage = run_child(command, work / f"render-{name}.out", work / f"render-{name}.err")
    if usage["exit_code"] != 0:
        tail = (work / f"render-{name}.err").read_text()[-2000:]
        raise RuntimeError(f"rendering {name} failed (exit {usage['exit_code']}):\n{tail}")
    zones.mkdir(parents=True, exist_ok=True)
    shutil.copy(out_dir / "zones.yaml", zones / f"{CAMERA}.yaml")
    video = next(out_dir.glob(f"{CAMERA}_*.avi"))
    return {
        "clip": out_dir,
        "zones": zones,
        "video_mib": video.stat().st_size / 2**20,
        "render_s": usage["wall_s"],
        "render_peak_rss_mib": usage["peak_rss_mib"],
    }


def _child_env(threads: int | None) -> dict[str, str] | None:
    # OMP_NUM_THREADS before the child imports torch sizes its OpenMP pool, as the job's own workers do.
    return None if threads is None else {**os.environ, "OMP_NUM_THREADS": str(threads)}


def process_clip(work: Path, name: str, clip: Path, zones: Path, threads: int | None = None) -> dict:
    """``traffic-job process`` on one clip in a child process, into a fresh database."""
    database = work / f"{name}.duckdb"
    command = [
        *traffic_job_command(),
        "process",
        str(clip),
        "--db",
        str(database),
        "--weights",
        str(DEMO_WEIGHTS),
        "--zones",
        str(zones),
        "--json",
        "--quiet",
    ]
    stdout, stderr = work / f"process-{name}.json", work / f"process-{name}.err"
    usage = run_child(command, stdout, stderr, _child_env(threads))
    try:
        summary = json.loads(stdout.read_text())
    except json.JSONDecodeError:
        summary = {"videos": []}
    videos = summary.get("videos", [])
    video = videos[0] if videos else {}
    if usage["exit_code"] != 0 or video.get("status") != "done":
        error = video.get("error") or stderr.read_text()[-1500:]
        raise RuntimeError(f"process {name} failed (exit {usage['exit_code']}): {error}")
    return {
        **usage,
        "frames": int(video["frames"]),
        "tracks": int(video["tracks"]),
        "job_wall_s": float(video["wall_s"]),
        "stage_s": video.get("seconds", {}),
        "db_mib": database.stat().st_size / 2**20,
    }


def _streaming_rss(samples: list[tuple[float, float]], start: float, end: float) -> float | None:
    """Median RSS (MiB) of the samples between fractions ``start`` and ``end`` of the run: while frames stream,
    apart from the model loading before and the results being stored after."""
    if not samples:
        return None
    total = samples[-1][0]
    window = [rss for t, rss in samples if start * total <= t <= end * total]
    return statistics.median(window) if len(window) >= 2 else None


def length_scaling(work: Path, quick: bool, threads: int | None = None) -> dict:
    lengths = [("startup", STARTUP_S)] + [(f"{m}min", 60.0 * m) for m in LENGTHS_MIN[quick]]
    runs = []
    for seed, (name, duration_s) in enumerate(lengths):
        _progress(f"rendering {name} ({duration_s:.0f} s at {FPS:.0f} fps, {FRAME_SIZE[0]}x{FRAME_SIZE[1]})")
        clip = render_clip(work, name, duration_s, seed)
        _progress(
            f"  rendered in {clip['render_s']:.1f} s (peak RSS {clip['render_peak_rss_mib']:.0f} MiB); processing"
        )
        repeats = []
        for k in range(STARTUP_REPEATS if name == "startup" else 1):
            repeats.append(process_clip(work, f"{name}-{k}", clip["clip"], clip["zones"], threads))
            _progress(
                f"  {repeats[-1]['frames']} frames in {repeats[-1]['wall_s']:.1f} s wall, "
                f"{repeats[-1]['cpu_s']:.1f} s CPU, peak RSS {repeats[-1]['peak_rss_mib']:.0f} MiB"
            )
        usage = sorted(repeats, key=lambda u: u["wall_s"])[len(repeats) // 2]  # the median run
        shutil.rmtree(clip["clip"])  # a 30-minute clip is a few hundred MB; keep only what is measured
        samples = usage.pop("rss_samples")
        runs.append(
            {
                "clip": name,
                "duration_s": duration_s,
                "video_mib": round(clip["video_mib"], 1),
                "render_s": round(clip["render_s"], 2),
                "render_peak_rss_mib": round(clip["render_peak_rss_mib"], 1),
                "wall_s": round(usage["wall_s"], 2),
                "cpu_s": round(usage["cpu_s"], 2),
                "job_wall_s": round(usage["job_wall_s"], 2),
                "frames": usage["frames"],
                "tracks": usage["tracks"],
                "fps": round(usage["frames"] / usage["wall_s"], 1),
                "job_fps": round(usage["frames"] / usage["job_wall_s"], 1) if usage["job_wall_s"] else None,
                "peak_rss_mib": round(usage["peak_rss_mib"], 1),
                # the start-up clip is all loading: no streaming phase to read
                "rss_mid_mib": None if name == "startup" else _round(_streaming_rss(samples, 0.25, 0.5), 1),
                "rss_late_mib": None if name == "startup" else _round(_streaming_rss(samples, 0.75, 0.95), 1),
                "peak_at_s": round(max(samples, key=lambda s: s[1])[0], 1) if samples else None,
                "rss_samples": [(round(t, 2), round(r, 1)) for t, r in samples[:: max(1, len(samples) // 200)]],
                "stage_s": {k: round(v, 2) for k, v in usage["stage_s"].items()},
                "db_mib": round(usage["db_mib"], 2),
                "repeat_wall_s": [round(u["wall_s"], 2) for u in repeats],
            }
        )
    startup = runs[0]
    for run in runs[1:]:
        minutes = (run["duration_s"] - startup["duration_s"]) / 60.0
        run["s_per_video_min"] = round((run["wall_s"] - startup["wall_s"]) / minutes, 2)
        run["cpu_s_per_video_min"] = round((run["cpu_s"] - startup["cpu_s"]) / minutes, 2)
        run["job_s_per_video_min"] = round((run["job_wall_s"] - startup["job_wall_s"]) / minutes, 2)
    first, last = runs[1], runs[-1]
    for run in runs[1:]:
        run["vs_first"] = round(run["s_per_video_min"] / first["s_per_video_min"], 3)
    return {
        "quick": quick,
        "lengths_min": list(LENGTHS_MIN[quick]),
        "frame_size": list(FRAME_SIZE),
        "fps": FPS,
        "threads": threads,
        "weights": str(DEMO_WEIGHTS.relative_to(ROOT)),
        "command": " ".join(Path(c).name if i == 0 else c for i, c in enumerate(traffic_job_command())) + " process",
        "startup_wall_s": startup["wall_s"],
        "startup_cpu_s": startup["cpu_s"],
        "runs": runs,
        "time_ratio": round(last["s_per_video_min"] / first["s_per_video_min"], 3),
        "cpu_ratio": round(last["cpu_s_per_video_min"] / first["cpu_s_per_video_min"], 3),
        "rss_ratio": round(last["peak_rss_mib"] / first["peak_rss_mib"], 3),
        "streaming_rss_ratio": round(last["rss_late_mib"] / first["rss_late_mib"], 3),
        "compared": [first["clip"], last["clip"]],
    }


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


# --------------------------------------------------------------------------- detector against resolution


def _source_frame():
    import cv2
    import numpy as np

    capture = cv2.VideoCapture(str(FRAME_VIDEO))
    capture.set(cv2.CAP_PROP_POS_FRAMES, 300)
    ok, frame = capture.read()
    capture.release()
    if not ok:  # a textured random frame still costs the network the same
        return np.random.default_rng(0).integers(0, 256, (*SOURCE_SHAPE, 3), dtype=np.uint8), "random"
    height, width = SOURCE_SHAPE
    return cv2.resize(frame, (width, height), interpolation=cv2.INTER_LINEAR), f"{FRAME_VIDEO.name} frame 300, upscaled"


def detector_scaling(quick: bool, threads: int | None = None) -> dict:
    if not YOLOV5N.is_file():
        return {"skipped": f"{YOLOV5N} not found (../shared absent): detector-vs-resolution not measured"}
    import torch

    from app.config import DetectorConfig
    from app.detect.detector import STRIDE, load_detector
    from app.detect.letterbox import Letterbox

    if threads is not None:
        torch.set_num_threads(threads)  # the ONNX backend takes the same count
    frame, frame_source = _source_frame()
    warmup, repeats = (2, 5) if quick else (3, 20)
    rows = []
    for backend in BACKENDS:
        for img_size in IMG_SIZES:
            tick = time.perf_counter()
            detector = load_detector(YOLOV5N, DetectorConfig(img_size=img_size, batch_size=1, backend=backend))
            load_s = time.perf_counter() - tick
            input_h, input_w = Letterbox.fit(frame.shape[:2], img_size, STRIDE, True).input_shape
            for _ in range(warmup):
                detector.detect([frame])
            wall, cpu = [], []
            for _ in range(repeats):
                wall_start, cpu_start = time.perf_counter(), time.process_time()
                found = detector.detect([frame])[0]
                cpu.append(time.process_time() - cpu_start)
                wall.append(time.perf_counter() - wall_start)
            megapixels = input_h * input_w / 1e6
            median_ms, cpu_ms = 1e3 * statistics.median(wall), 1e3 * statistics.median(cpu)
            rows.append(
                {
                    "backend": backend,
                    "img_size": img_size,
                    "input": f"{input_w}x{input_h}",
                    "input_mpix": round(megapixels, 4),
                    "median_ms": round(median_ms, 2),
                    "min_ms": round(1e3 * min(wall), 2),
                    "cpu_ms": round(cpu_ms, 2),
                    "ms_per_mpix": round(median_ms / megapixels, 1),
                    "cpu_ms_per_mpix": round(cpu_ms / megapixels, 1),
                    "detections": len(found.conf),
                    "load_s": round(load_s, 2),
                }
            )
            _progress(
                f"detector {backend} {img_size}: input {input_w}x{input_h}, median {median_ms:.1f} ms "
                f"({median_ms / megapixels:.0f} ms/MP), CPU {cpu_ms:.1f} ms"
            )
            del detector
    return {
        "pixel_fit": pixel_fit(rows),
        "weights": str(YOLOV5N),
        "frame": frame_source,
        "source_shape": list(SOURCE_SHAPE),
        "batch_size": 1,
        "repeats": repeats,
        "warmup": warmup,
        "torch_threads": torch.get_num_threads(),
        "rows": rows,
    }


def pixel_fit(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Per backend, the least-squares line median_ms = fixed_ms + ms_per_mpix * input megapixels: the slope is
    the cost of pixels, the intercept what a call costs regardless of size (letterbox, NMS, Python)."""
    fits = {}
    for backend in dict.fromkeys(r["backend"] for r in rows):
        mine = [r for r in rows if r["backend"] == backend]
        if len(mine) < 2:
            continue
        x = [r["input_mpix"] for r in mine]
        y = [r["median_ms"] for r in mine]
        slope, intercept = statistics.linear_regression(x, y)
        fits[backend] = {"fixed_ms": round(intercept, 1), "ms_per_mpix": round(slope, 1)}
    return fits


# --------------------------------------------------------------------------- interface


def run(quick: bool, keep: bool = False, threads: int | None = DEFAULT_THREADS) -> dict:
    """Both parts; JSON-serialisable figures. ``keep`` leaves the working folder (its path is in the result);
    ``threads`` caps torch's threads in the job children (OMP_NUM_THREADS) and in the detector part; None
    leaves torch's own choice (one per core)."""
    work = Path(tempfile.mkdtemp(prefix="traffic-job-scaling-"))
    started = time.perf_counter()
    try:
        if quick:
            _progress("quick mode: 1- and 5-minute clips only (no 30-minute clip), fewer detector repeats")
        lengths = length_scaling(work, quick, threads)
        detector = detector_scaling(quick, threads)
    finally:
        if not keep:
            shutil.rmtree(work, ignore_errors=True)
    return {
        "quick": quick,
        "python": sys.executable,
        "cpus": os.cpu_count(),
        "load_avg_at_end": list(os.getloadavg()),
        "work_dir": str(work) if keep else None,
        "total_s": round(time.perf_counter() - started, 1),
        "length": lengths,
        "detector": detector,
    }


def _verdicts(length: dict) -> list[str]:
    first, last = length["compared"]
    time_ok = abs(length["time_ratio"] - 1) <= LINEAR_TOLERANCE
    rss_ok = abs(length["rss_ratio"] - 1) <= FLAT_TOLERANCE
    return [
        f"linear: {'yes' if time_ok else 'NO'}: s per video-minute at {last} / at {first} = {length['time_ratio']:.2f} "
        f"(CPU {length['cpu_ratio']:.2f}; tolerance ±{LINEAR_TOLERANCE:.0%})",
        f"memory flat: {'yes' if rss_ok else 'NO'}: peak RSS at {last} / at {first} = {length['rss_ratio']:.2f} "
        f"(tolerance ±{FLAT_TOLERANCE:.0%}); RSS while streaming (75-95 % of the run) {last} / {first} = "
        f"{length['streaming_rss_ratio']:.2f}",
    ]


def format_tables(results: dict) -> str:
    length = results["length"]
    mode = "quick: 1 and 5 min only" if results["quick"] else "full"
    startup_runs = len(length["runs"][0].get("repeat_wall_s", [0]))
    lines = [
        f"### `process` time and memory against video length ({mode})",
        "",
        f"Synthetic clips {length['frame_size'][0]}x{length['frame_size'][1]} at {length['fps']:.0f} fps, "
        f"demo detector, torch threads {length.get('threads') or 'default'}, one child process per clip; start-up "
        f"(5 s clip, median of {startup_runs}): {length['startup_wall_s']:.1f} s wall, "
        f"{length['startup_cpu_s']:.1f} s CPU. Per video-minute = marginal cost after the 5 s clip.",
        "",
        "| clip | frames | wall s | CPU s | job s | frames/s | s / video-min | × 1 min | CPU s / video-min "
        "| peak RSS MiB "
        "| RSS 25-50 % → 75-95 % of run MiB | render s | render peak MiB |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in length["runs"]:
        lines.append(
            f"| {r['clip']} | {r['frames']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['job_wall_s']:.1f} "
            f"| {r['fps']:.1f} | {_cell(r.get('s_per_video_min'))} | {_cell(r.get('vs_first'))} "
            f"| {_cell(r.get('cpu_s_per_video_min'))} "
            f"| {r['peak_rss_mib']:.0f} | {_cell(r['rss_mid_mib'], 0)} → {_cell(r['rss_late_mib'], 0)} "
            f"| {r['render_s']:.1f} | {r['render_peak_rss_mib']:.0f} |"
        )
    lines += ["", *(f"- {v}" for v in _verdicts(length)), ""]
    detector = results["detector"]
    if "skipped" in detector:
        lines.append(f"Detector against resolution: skipped ({detector['skipped']}).")
        return "\n".join(lines)
    lines += [
        "### Detector `detect([frame])` against input size (official YOLOv5n, batch 1)",
        "",
        f"Frame {detector['source_shape'][1]}x{detector['source_shape'][0]} ({detector['frame']}), median of "
        f"{detector['repeats']} calls after {detector['warmup']} warm-up, torch threads {detector['torch_threads']}.",
        "",
        "| backend | img_size | network input | MP | median ms | CPU ms | ms / MP | CPU ms / MP |",
        "|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in detector["rows"]:
        lines.append(
            f"| {r['backend']} | {r['img_size']} | {r['input']} | {r['input_mpix']:.3f} "
            f"| {r['median_ms']:.1f} "
            f"| {r['cpu_ms']:.1f} | {r['ms_per_mpix']:.0f} | {r['cpu_ms_per_mpix']:.0f} |"
        )
    lines.append("")
    for backend, fit in pixel_fit(detector["rows"]).items():
        lines.append(
            f"- {backend}: median ms ≈ {fit['fixed_ms']:.1f} + {fit['ms_per_mpix']:.0f} × input MP "
            "(least squares over the sizes)"
        )
    return "\n".join(lines)


def _cell(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="1- and 5-minute clips only, fewer detector repeats")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("--keep", action="store_true", help="keep the temporary working folder")
    parser.add_argument(
        "--threads",
        type=int,
        default=DEFAULT_THREADS,
        help=f"torch threads in the job and the detector part ({DEFAULT_THREADS}; 0: torch's default, one per core)",
    )
    args = parser.parse_args()
    results = run(args.quick, keep=args.keep, threads=args.threads or None)
    print(format_tables(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
