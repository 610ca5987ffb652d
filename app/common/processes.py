"""Whether the process that owns a claim or a run still runs: by pid, and by the process's identity.

A pid alone is not an identity: after a reboot, or over a long uptime, the pid of a dead run belongs to some other
process. :func:`process_token` is the boot id and the start time of a process (Linux ``/proc``); a claim records
it beside the pid, and :func:`owner_alive` judges a recorded owner dead when the process with that pid now has
another token.

Example::

    token = process_token(os.getpid())      # 'b1f0...:123456' on Linux, None elsewhere
    owner_alive(pid, socket.gethostname(), token)
"""

from __future__ import annotations

import os
import socket
from pathlib import Path


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def process_token(pid: int) -> str | None:
    """``<boot id>:<start time in clock ticks since boot>`` of process ``pid``; None when it cannot be read."""
    boot = _boot_id()
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    if boot is None:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) ": field 3 (state) onwards
    return f"{boot}:{fields[19]}"  # field 22, starttime


def pid_exists(pid: int) -> bool:
    """Whether a process with this pid exists on this machine (one we may not signal counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def owner_alive(pid: int, host: str, token: str | None = None) -> bool:
    """Whether the process that recorded (``pid``, ``host``, ``token``) may still run.

    Another machine's process is not ours to judge (True). Our own pid on a record we did not make is a dead
    run's, reused (False). Otherwise the pid must exist and, when a token was recorded and this machine gives
    one, be the same process.
    """
    if host != socket.gethostname():
        return True
    if pid == os.getpid():
        return False
    if not pid_exists(pid):
        return False
    if token is None:
        return True
    current = process_token(pid)
    return current is None or current == token
