"""Which process owns a run, and whether it still lives (so a run left "running" by a killed process shows).

A pid alone is not enough: pids are reused, and a machine may have rebooted since. On Linux the identity also
holds the boot id and the process's start time from ``/proc``, so a new process with the same pid is not
mistaken for the old one; elsewhere only the pid is checked.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import NamedTuple

_PROC = Path("/proc")


class ProcessIdentity(NamedTuple):
    """A process as a run manifest records it.

    :param host: the host name (``socket.gethostname()``).
    :param pid: the process id on that host.
    :param start_token: ``"<boot id>:<start time in clock ticks>"`` on Linux, ``None`` where unavailable.
    """

    host: str
    pid: int
    start_token: str | None


def current_process() -> ProcessIdentity:
    """The identity of this process."""
    pid = os.getpid()
    return ProcessIdentity(socket.gethostname(), pid, _start_token(pid))


def process_alive(identity: ProcessIdentity) -> bool | None:
    """Whether the process still runs: ``True``, ``False``, or ``None`` if it ran on another host.

    A zombie (exited, not yet reaped by its parent) counts as dead; so does a live process whose start
    token differs from the recorded one (the pid was reused).
    """
    if identity.host != socket.gethostname():
        return None
    try:
        os.kill(identity.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        pass
    if _is_zombie(identity.pid):
        return False
    if identity.start_token is not None:
        token = _start_token(identity.pid)
        if token is not None and token != identity.start_token:
            return False
    return True


def _stat_fields(pid: int) -> list[str] | None:
    """Fields 3.. of ``/proc/<pid>/stat`` (after the parenthesised command name), or None."""
    try:
        text = (_PROC / str(pid) / "stat").read_text()
    except OSError:
        return None
    return text[text.rfind(")") + 2 :].split()


def _is_zombie(pid: int) -> bool:
    fields = _stat_fields(pid)
    return fields is not None and fields[0] in ("Z", "X")


def _start_token(pid: int) -> str | None:
    fields = _stat_fields(pid)
    if fields is None or len(fields) < 20:
        return None
    try:
        boot_id = (_PROC / "sys" / "kernel" / "random" / "boot_id").read_text().strip()
    except OSError:
        boot_id = "?"
    return f"{boot_id}:{fields[19]}"  # field 22 of stat: start time after boot, in clock ticks
