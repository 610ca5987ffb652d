"""A Ray session for the scale tests, run inside its own network namespace (only loopback exists there).

Ray 2.61 binds its gRPC servers to every interface and turns ``--node-ip-address 127.0.0.1`` into the machine's
address, so the tests give it a network namespace with nothing but ``lo``: whatever Ray binds, it is reachable
on loopback only. This script starts a head there (``ray start --head --node-ip-address 127.0.0.1 --num-cpus 2
--include-dashboard false``, token authentication with a token of its own, not ~/.ray's), runs each requested
scenario through :func:`app.job.driver.process_videos` with ``--executor ray``, stops the head it started (its
own process group, never ``ray stop``, which would stop every Ray on the machine) and writes a JSON report.

It never hangs: each step prints a timestamped line on stderr, and a watchdog ends the session after
``budget_s`` seconds (spec, default 180), printing the tails of the head's and Ray's logs first, so a CI log says
where a slow or stuck cluster stopped. The head's own output goes to a file, never to an unread pipe (a full pipe
would block it).

    unshare --net -- sh -c 'ip link set lo up && exec python scale_ray_session.py SPEC.json REPORT.json'
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

RAY = Path(sys.executable).with_name("ray")
STARTED = time.monotonic()
STARTED_LINE = "This command will now block forever"


def _say(message: str) -> None:
    print(f"[session {time.monotonic() - STARTED:6.1f} s] {message}", file=sys.stderr, flush=True)


def _tails(temp: Path, chars: int = 700) -> str:
    """The ends of the head's output and of Ray's error logs and raylet log, newest session only, without the
    raylet's periodic state dumps."""
    logs = temp / "r" / "session_latest" / "logs"
    files = [temp / "head.log", *sorted(logs.glob("*.err")), logs / "raylet.out", logs / "dashboard_agent.log"]
    parts = []
    for path in files:
        if path.is_file():
            lines = [line for line in path.read_text(errors="replace").splitlines() if "[state-dump]" not in line]
            text = "\n".join(lines)[-chars:].strip()
            if text:
                parts.append(f"--- {path.name} ---\n{text}")
    return "\n".join(parts)


def _watchdog(budget_s: float, temp: Path, head: subprocess.Popen, report: dict, report_path: str) -> None:
    time.sleep(budget_s)
    _say(f"watchdog: the session ran past {budget_s:.0f} s; Ray's logs follow")
    print(_tails(temp), file=sys.stderr, flush=True)
    report["watchdog"] = True
    Path(report_path).write_text(json.dumps(report))
    try:
        os.killpg(head.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    shutil.rmtree(temp, ignore_errors=True)
    os._exit(3)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parents(pid: int) -> list[int]:
    chain = []
    while pid > 1:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            break
        pid = int(stat.rsplit(")", 1)[1].split()[1])
        chain.append(pid)
    return chain


def _task_workers(head_pid: int) -> list[int]:
    """Pids of this cluster's worker processes that are running a video task right now."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            title = (entry / "cmdline").read_bytes().split(b"\0")[0]
        except OSError:
            continue
        if title.startswith(b"ray::run_video_task") and head_pid in _parents(int(entry.name)):
            found.append(int(entry.name))
    return found


def _killer(head_pid: int, killed: list[int], stop: threading.Event, after_s: float) -> None:
    """SIGKILL the first worker seen running a task once it has run ``after_s`` seconds."""
    seen: dict[int, float] = {}
    while not stop.is_set() and not killed:
        now = time.monotonic()
        for pid in _task_workers(head_pid):
            if now - seen.setdefault(pid, now) >= after_s:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                break
        time.sleep(0.005)


def main(spec_path: str, report_path: str) -> None:
    spec = json.loads(Path(spec_path).read_text())
    temp = Path(tempfile.mkdtemp(prefix="tjray", dir="/tmp"))  # short: Ray's socket paths must fit 107 bytes
    token = temp / "token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    port = _free_port()
    head_log = (temp / "head.log").open("wb")
    _say("starting the Ray head")
    head = subprocess.Popen(
        [
            str(RAY),
            "start",
            "--head",
            "--node-ip-address",
            "127.0.0.1",
            "--port",
            str(port),
            "--num-cpus",
            "2",
            "--include-dashboard",
            "false",
            "--disable-usage-stats",
            "--temp-dir",
            str(temp / "r"),
            "--block",
        ],
        stdout=head_log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    report: dict = {"scenarios": {}}
    watchdog = threading.Thread(
        target=_watchdog, args=(spec.get("budget_s", 180), temp, head, report, report_path), daemon=True
    )
    watchdog.start()
    try:
        import ray

        from app.config import ScaleConfig, load_job
        from app.job.driver import process_videos

        # `ray start --block` says it will block once every process of the node runs; a driver that connects
        # earlier can find the node's agents not yet listening.
        deadline = time.monotonic() + 120
        while STARTED_LINE not in (temp / "head.log").read_text(errors="replace"):
            if head.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the Ray head did not start (exit code {head.poll()})")
            time.sleep(0.2)
        _say("the head runs")
        deadline = time.monotonic() + 60
        while True:
            try:
                ray.init(address=f"127.0.0.1:{port}", log_to_driver=False)
                break
            except Exception:  # noqa: BLE001 - the head is still starting
                if time.monotonic() > deadline or head.poll() is not None:
                    raise
                time.sleep(0.5)
        _say(f"connected: {ray.cluster_resources()}")
        report["listening"] = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True).stdout
        for name, scenario in spec["scenarios"].items():
            overrides = dict(spec.get("overrides") or {})
            overrides["output"] = {"database": scenario["db"], "zones": spec["zones"]}
            overrides["detector"] = {"detections_dir": spec["detections"]}
            scale = ScaleConfig(executor="ray", address=f"127.0.0.1:{port}", staging=scenario["staging"])
            config = replace(load_job(None, overrides), scale=scale)
            killed: list[int] = []
            stop = threading.Event()
            if scenario.get("kill_worker_after_s") is not None:
                threading.Thread(
                    target=_killer, args=(head.pid, killed, stop, scenario["kill_worker_after_s"]), daemon=True
                ).start()
            _say(f"scenario {name}: processing")
            started = time.perf_counter()
            result = process_videos(config, [Path(spec["videos"])], ["test"], progress=False)
            wall_s = time.perf_counter() - started
            stop.set()
            _say(f"scenario {name}: exit code {result.exit_code} in {wall_s:.1f} s, killed {killed}")
            report["scenarios"][name] = {
                "exit_code": result.exit_code,
                "outcomes": [[str(o.video.path), o.status, o.error] for o in result.outcomes],
                "killed": killed,
                "wall_s": wall_s,
            }
        ray.shutdown()
    except BaseException:
        print(_tails(temp), file=sys.stderr, flush=True)
        raise
    finally:
        # SIGTERM to `ray start --block` alone: it stops its own processes in about two seconds. Sent to the whole
        # group at once, the children ignore it and the head waits for them for longer than any test should.
        head.terminate()
        try:
            head.wait(30)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(head.pid, signal.SIGKILL)  # whatever outlived the head
        except ProcessLookupError:
            pass
        head_log.close()
        _say("head stopped")
        Path(report_path).write_text(json.dumps(report))
        shutil.rmtree(temp, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
