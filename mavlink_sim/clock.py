"""How simulated time relates to the wall clock: real time, a speed-up factor, or lockstep.

* :class:`ScaledClock`: simulated time = ``speedup`` x wall time since :meth:`ScaledClock.start`
  (``speedup`` 1 is real time, for QGroundControl).
* :class:`LockstepClock`: simulated time advances one frame (``frame_s``, SIM_FRAME_DT) at a time, only
  when the run loop calls :meth:`LockstepClock.advance`: after the frame's telemetry has been sent and
  every wired output has been refreshed by a peer, or after ``timeout_s`` (SIM_LOCK_TMO) of wall time.
  A run is then as fast as the peers answer, and repeatable: same seed + same answers -> same track.

The wall clock is injectable (``wall``) so tests can drive either clock without sleeping.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["LockstepClock", "ScaledClock"]


class ScaledClock:
    """Simulated time running ``speedup`` times faster than the wall clock."""

    def __init__(self, speedup: float = 1.0, wall: Callable[[], float] = time.monotonic) -> None:
        if not speedup > 0.0:
            msg = f"speed-up factor must be > 0, got {speedup!r}"
            raise ValueError(msg)
        self.speedup = speedup
        self._wall = wall
        self._wall_start = wall()

    def start(self) -> None:
        """Make now simulated time 0."""
        self._wall_start = self._wall()

    def now_s(self) -> float:
        """Current simulated time."""
        return (self._wall() - self._wall_start) * self.speedup

    def wall_delay_s(self, sim_s: float) -> float:
        """Wall seconds until simulated time ``sim_s`` (<= 0 if it has passed)."""
        return sim_s / self.speedup - (self._wall() - self._wall_start)


class LockstepClock:
    """Simulated time advanced frame by frame by the run loop."""

    def __init__(self, frame_s: float = 0.1, timeout_s: float = 0.02) -> None:
        if not frame_s > 0.0 or not timeout_s > 0.0:
            msg = f"lockstep frame and time-out must be > 0, got {frame_s!r}, {timeout_s!r}"
            raise ValueError(msg)
        self.frame_s = frame_s
        self.timeout_s = timeout_s
        self.frames = 0

    def now_s(self) -> float:
        """Current simulated time (start of the current frame)."""
        return self.frames * self.frame_s

    def advance(self) -> float:
        """Move to the next frame; returns the new simulated time."""
        self.frames += 1
        return self.frames * self.frame_s
