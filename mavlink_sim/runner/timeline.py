"""When each step of a run was reached, from the command's start (``runner.log``: ``timeline: ... at T s``).

The start is the process's own start as the kernel records it (``/proc/self/stat``, so the interpreter's
start and the imports count), else the moment this module was imported. ``scripts/bench_run.py`` prints
these lines; they are how a slow start-up or shutdown shows which step it was, and which step used the
CPU (the runner's Python thread against MAVSDK's threads in the same process).
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

__all__ = ["mark", "since_start_s"]

_log = logging.getLogger(__name__)


def _process_start() -> float:
    """The process's start on the monotonic clock (the boot-time clock's origin is the kernel's ``starttime``)."""
    now = time.monotonic()
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        since_boot = time.clock_gettime(time.CLOCK_BOOTTIME)
    except (OSError, IndexError, ValueError, AttributeError):
        return now
    age = since_boot - ticks / os.sysconf("SC_CLK_TCK")
    return now - age if 0.0 <= age < 60.0 else now


_START = _process_start()


def since_start_s() -> float:
    """Seconds since the command started."""
    return time.monotonic() - _START


def mark(what: str) -> None:
    """Log that ``what`` was reached now, and the CPU seconds used so far by this thread and this process."""
    _log.info(
        "timeline: %s at %.3f s (CPU s: this thread %.2f, process %.2f)",
        what,
        since_start_s(),
        time.thread_time(),
        time.process_time(),
    )
