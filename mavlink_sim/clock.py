"""How simulated time relates to the wall clock: real time, a speed-up factor, or lockstep.

* :class:`ScaledClock`: simulated time = ``speedup`` x wall time since :meth:`ScaledClock.start`
  (``speedup`` 1 is real time, for QGroundControl).
* :class:`LockstepClock`: simulated time advances one frame (``frame_s``, SIM_FRAME_DT) at a time, only
  when the run loop calls :meth:`LockstepClock.advance`: after the frame's telemetry has been sent and
  every wired output has been refreshed by a peer. A run is then as fast as the peers answer, and
  repeatable: same world, plan, seed and answers -> the same track, bit for bit, however fast or loaded the
  machine is.

In lockstep, simulated time never advances on the wall clock while no peer is driving: such a frame is
*held* (:meth:`LockstepClock.wait_s` returns ``None``). The run loop keeps the link alive meanwhile (it
repeats the frame's telemetry, :data:`HOLD_REPEAT_S`, and serves protocol time-outs every ``idle_timeout_s``,
SIM_LOCK_IDLE), but the boat, the sensors' random draws and the flight-controller clock stay where they
are. A ground station can take its time to upload a plan and arm: the mission starts at the same
simulated time, in the same state, every run. A held frame ends when

* every wired output is refreshed (a peer started driving, e.g. RC overrides in MANUAL), or
* the flight controller becomes armed in a mode the companion drives in (AUTO, GUIDED, HOLD, LOITER, RTL,
  SMART_RTL): the run loop announces it at once (HEARTBEAT) and the next frame waits for the answer.

The wait for an answer adapts (:meth:`LockstepClock.wait_s`, :meth:`LockstepClock.end_frame`):

* an answer is *expected* when the previous frame ended on a full refresh (a peer is driving), or when
  the flight controller has announced (HEARTBEAT) that it is armed in a companion mode, so the very
  first driven frame waits too;
* while an answer is expected the frame waits up to ``timeout_s`` (SIM_LOCK_TMO, default 0.5 s) and then
  advances without it: the only way wall time reaches simulated time, for a peer that stopped answering
  (it is counted, :attr:`LockstepClock.missed_frames`, 0 in a healthy run, and the clock then holds the
  next frames until a full refresh is seen or the announced state changes: a peer that does not drive in
  AUTO costs one long wait, not one per frame);
* a frame that ends on a full refresh although no answer was expected (a peer starts driving while the
  frame was held) may have been ended by a *late* answer to an earlier frame, whose own answer is then
  still on its way; were it taken as the next frame's answer, every later frame would run one answer
  behind. So the run loop then *settles* (:attr:`LockstepClock.settle_s`, 3 x SIM_LOCK_IDLE, kept below a
  companion's 10 Hz RC-override refresh): it keeps waiting while further full refreshes arrive within
  that window, and goes on once the peer is quiet, in step again. Settling never advances time.

The wall clock is injectable (``wall``) so tests can drive the scaled clock without sleeping.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["HOLD_REPEAT_S", "LockstepClock", "ScaledClock"]

HOLD_REPEAT_S = 0.25
"""Wall-clock period at which a held lockstep frame repeats its telemetry (heartbeat, position, ...)."""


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
    """Simulated time advanced frame by frame by the run loop: held frames, the adaptive wait (module docstring)."""

    def __init__(self, frame_s: float = 0.1, timeout_s: float = 0.5, idle_timeout_s: float = 0.02) -> None:
        if not frame_s > 0.0 or not timeout_s > 0.0 or not idle_timeout_s > 0.0:
            msg = f"lockstep frame and time-outs must be > 0, got {frame_s!r}, {timeout_s!r}, {idle_timeout_s!r}"
            raise ValueError(msg)
        self.frame_s = frame_s
        self.timeout_s = timeout_s
        self.idle_timeout_s = idle_timeout_s
        self.settle_s = 3.0 * idle_timeout_s
        self.frames = 0
        self.settled_answers = 0
        """Extra answers taken while settling (late answers that had ended an earlier frame)."""
        self.timed_out_frames = 0
        """Frames that advanced on a time-out (the same as :attr:`missed_frames`: only an expected answer has one)."""
        self.missed_frames = 0
        """Frames that advanced on a time-out while an answer was expected (0 in a healthy run)."""
        self.held_frames = 0
        """Held frames (no peer driving) released by an announced driving state."""
        self._peer_driving = False
        self._struck: object = None  # the announced state whose expectation timed out
        self._expected = False
        self._announced: object = None

    @property
    def expecting(self) -> bool:
        """Whether the current frame waits for an answer (long time-out)."""
        return self._expected

    def wait_s(self, announced: object = None) -> float | None:
        """The wall-clock wait for the frame about to wait, or ``None``: the frame is held (no time-out).

        Parameters
        ----------
        announced
            A hashable token of the state the flight controller has announced when it is armed in a mode
            the companion drives in (for example ``(armed, mode)``), or ``None`` otherwise.
        """
        if announced != self._struck:
            self._struck = None
        self._announced = announced
        self._expected = self._peer_driving or (announced is not None and announced != self._struck)
        return self.timeout_s if self._expected else None

    def end_frame(self, refreshed: bool) -> bool:
        """Record how the frame's wait ended; ``True``: settle before going on.

        ``refreshed``: every wired output was refreshed; otherwise the wait timed out (an answer was
        expected) or a held frame was released by a driving state the run loop announced.
        """
        if refreshed:
            settle = not self._expected
            self._peer_driving = True
            self._struck = None
            return settle
        if self._expected:
            self.timed_out_frames += 1
            self.missed_frames += 1
            if self._announced is not None:
                self._struck = self._announced
        else:
            self.held_frames += 1
        self._peer_driving = False
        return False

    def now_s(self) -> float:
        """Current simulated time (start of the current frame)."""
        return self.frames * self.frame_s

    def advance(self) -> float:
        """Move to the next frame; returns the new simulated time."""
        self.frames += 1
        return self.frames * self.frame_s
