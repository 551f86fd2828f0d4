"""The control step's wiring: rate gating in FC time, guidance memory, and what events mean for the operator.

:class:`Controller` holds what persists between periods (the mission, the guidance memory, the next
step time) and calls :func:`guidance.control_step` on a new vehicle state at ``COMP_CTRL_HZ``, timed
by the flight controller's clock (``time_boot_ms``), never the wall clock: the same code runs in real
time, sped up or in lockstep. :func:`event_report` turns guidance events into the texts and mission
messages of INTERFACES D; :func:`internals_values` into the NAMED_VALUE_FLOAT values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from companion import codec
from companion.persistence import Progress
from guidance import (
    Directive,
    Event,
    EventKind,
    GuidanceMemory,
    GuidanceParams,
    Internals,
    Mission,
    StepOutput,
    Target,
    VesselState,
    control_step,
    goto_point,
    initial_memory,
    pause_memory,
    restore_memory,
    resume_mission,
    skip_target,
)
from guidance.avoidance import zone_cache
from guidance.route import RouteFollower, follow_route
from guidance.supervisor import unreachable_reason

__all__ = ["Controller", "EventReport", "event_report", "internals_values"]

#: Steps come due this much early (at least ``_EARLY_S``, else this fraction of the period), so FC
#: timestamps in whole milliseconds and a little jitter never skip a period: in lockstep the simulator
#: waits for the answer to every position report, so a skipped step would stall a frame.
_EARLY_S = 0.002
_EARLY_FRACTION = 0.1


@dataclass(frozen=True, slots=True)
class EventReport:
    """What one event means on the wire: an operator text, a reached item, a new current item."""

    severity: int | None = None
    text: str = ""
    reached_seq: int | None = None
    current_seq: int | None = None
    persist: bool = False


def event_report(event: Event, mission: Mission, memory: GuidanceMemory) -> EventReport:  # noqa: PLR0911 - one case per kind
    """The texts and mission messages for ``event`` (after ``memory`` was updated by the step)."""
    kind = event.kind
    info = codec.MAV_SEVERITY_INFO
    if kind is EventKind.TARGET_REACHED:
        total = len(mission.targets)
        text = f"Target {len(memory.visited)}/{total} reached (seq {event.seq})"
        return EventReport(info, text, reached_seq=event.seq, persist=True)
    if kind is EventKind.TARGET_SKIPPED:
        text = f"Target seq {event.seq} skipped: {event.detail or 'unreachable'}"
        return EventReport(codec.MAV_SEVERITY_WARNING, text, persist=True)
    if kind is EventKind.TARGET_SELECTED:
        return EventReport(current_seq=event.seq)
    if kind is EventKind.AVOIDANCE_ON:
        return EventReport(
            codec.MAV_SEVERITY_NOTICE, f"Avoidance on: {event.detail}" if event.detail else "Avoidance on"
        )
    if kind is EventKind.AVOIDANCE_OFF:
        return EventReport(info, "Avoidance off")
    if kind is EventKind.ESCAPE_ON:
        return EventReport(codec.MAV_SEVERITY_WARNING, "Escape on")
    if kind is EventKind.ESCAPE_OFF:
        return EventReport(info, "Escape off")
    if kind is EventKind.ALL_TARGETS_DONE:
        return EventReport(info, "All targets done, restoring")
    if kind is EventKind.RESTORE_REACHED:
        return EventReport(info, "Restore reached")
    if kind is EventKind.ZONE_ENTERED:
        return EventReport(codec.MAV_SEVERITY_WARNING, f"Zone entered: {event.detail}")
    if kind is EventKind.HOLD_STARTED:
        return EventReport(info, f"Holding at seq {event.seq}: {event.detail}")
    if kind is EventKind.GOTO_REACHED:
        return EventReport(info, "Go-to point reached")
    # EventKind.INVALID_STATE (mypy checks that every kind is handled above)
    return EventReport(
        codec.MAV_SEVERITY_WARNING, f"Invalid state: {event.detail}" if event.detail else "Invalid state"
    )


def _finite(value: float) -> float:
    return value if math.isfinite(value) else 0.0


def internals_values(internals: Internals) -> tuple[tuple[str, float], ...]:
    """NAMED_VALUE_FLOAT names and values (INTERFACES D)."""
    tasks = internals.tasks_mask
    if internals.escape:
        tasks |= 16
    return (
        ("U_NSB", _finite(internals.speed_desired_m_s)),
        ("CHI_NSB", _finite(internals.course_desired_rad)),
        ("U", _finite(internals.speed_m_s)),
        ("CHI", _finite(internals.course_rad)),
        ("E_CHI", _finite(internals.heading_error_rad)),
        ("E_U", _finite(internals.speed_error_m_s)),
        ("TASKS", float(tasks)),
    )


class Controller:
    """Mission, guidance memory and step timing.

    Parameters
    ----------
    params
        Guidance parameters (swapped in by :meth:`set_params` after a PARAM_SET).
    control_rate_hz
        Steps per second of FC time.
    """

    def __init__(self, params: GuidanceParams, control_rate_hz: float) -> None:
        self.base_params = params
        #: The operator's cruise speed (DO_CHANGE_SPEED) in place of ``NSB_VMAX``, or None.
        self.speed_m_s: float | None = None
        self.params = params
        self.period_s = 1.0 / control_rate_hz
        self.mission: Mission | None = None
        self.targets_id: int | None = None
        self.memory: GuidanceMemory = initial_memory()
        self._next_s: float | None = None
        self.steps = 0
        self.router = RouteFollower(params)
        self.route_error: str | None = None

    def set_params(self, params: GuidanceParams, control_rate_hz: float) -> None:
        """Swap in new parameters (the route is planned afresh with them; a DO_CHANGE_SPEED speed stays)."""
        self.base_params = params
        self.period_s = 1.0 / control_rate_hz
        self._apply_speed()

    def set_speed(self, speed_m_s: float | None) -> None:
        """The NSB saturation (cruise speed) for the rest of the mission: ``speed_m_s``, or None for ``NSB_VMAX``.

        The caller checks the value (finite, within ``NSB_VMAX``'s range).
        """
        self.speed_m_s = speed_m_s
        self._apply_speed()

    def _apply_speed(self) -> None:
        base = self.base_params
        speed = self.speed_m_s
        self.params = base if speed is None else replace(base, nsb=replace(base.nsb, max_speed_m_s=speed))
        self.router = RouteFollower(self.params)

    @property
    def has_mission(self) -> bool:
        """Whether there is anything to do: at least one target (zones alone are no plan to drive)."""
        return self.mission is not None and bool(self.mission.targets)

    def set_mission(self, mission: Mission, progress: Progress | None, targets_id: int | None = None) -> bool:
        """Use ``mission``; keep or restore progress if it is the same plan. Returns whether progress was restored.

        ``targets_id`` identifies the targets alone (:attr:`SyncedMission.targets_id`; the mission id if
        not given): with the same targets and only the zones or the restore point changed, visited and
        skipped are kept; the progress file is keyed by it.
        """
        targets_id = mission.mission_id if targets_id is None else targets_id
        old = self.mission
        same_targets = old is not None and self.targets_id == targets_id
        self.mission = mission
        self.targets_id = targets_id
        if old is not None and old.mission_id == mission.mission_id:
            return False
        if same_targets:
            self.memory = restore_memory(self.memory.visited, self.memory.skipped)
            return False
        if progress is not None and progress.mission_id in {targets_id, mission.mission_id}:
            self.memory = restore_memory(progress.visited, progress.skipped)
            return True
        self.memory = initial_memory()
        return False

    def progress(self) -> Progress | None:
        """The progress to persist."""
        if self.mission is None:
            return None
        key = self.mission.mission_id if self.targets_id is None else self.targets_id
        return Progress(key, frozenset(self.memory.visited), frozenset(self.memory.skipped))

    @property
    def complete(self) -> bool:
        """Whether every target of the mission is visited or skipped (the restore point is all that is left)."""
        if self.mission is None or not self.mission.targets:
            return False
        sup = self.memory.supervisor
        return all(t.seq in sup.visited or t.seq in sup.skipped for t in self.mission.targets)

    def restart(self) -> None:
        """Fly the mission again from the start: nothing visited, nothing skipped."""
        self.memory = initial_memory()
        self._next_s = None
        self.router = RouteFollower(self.params)

    def skip(self, seq: int | None) -> None:
        """The operator set the current item (or asked to skip the current target)."""
        self.memory = skip_target(self.memory, seq)

    @property
    def has_goto(self) -> bool:
        """Whether a go-to point is set."""
        return self.memory.supervisor.goto_ne is not None

    def goto_unreachable(self, north_m: float, east_m: float) -> str | None:
        """Why a go-to point lies where the boat cannot keep it (in an exclusion zone, outside the fence), or None."""
        if self.mission is None:
            return None
        tasks = zone_cache(self.mission.zones, self.params.nsb).tasks
        return unreachable_reason(Target(-1, north_m, east_m), tasks, 0.0)

    def goto(self, north_m: float, east_m: float) -> None:
        """The operator's go-to point (a DO_REPOSITION the FC accepted): fly there and keep it."""
        self.memory = goto_point(self.memory, north_m, east_m)

    def resume(self) -> bool:
        """End a go-to (the mission goes on); whether there was one."""
        had = self.memory.supervisor.goto_ne is not None
        self.memory = resume_mission(self.memory)
        return had

    def due(self, time_s: float) -> bool:
        """Whether a step is due at FC time ``time_s`` (and if so, schedule the next one)."""
        next_s = self._next_s
        if next_s is None or time_s < next_s - self.period_s - 1.0:  # first step, or the FC rebooted
            self._next_s = time_s + self.period_s
            return True
        if time_s + max(_EARLY_S, _EARLY_FRACTION * self.period_s) < next_s:
            return False
        # Keep the phase while on time; after a gap in telemetry start a new schedule.
        self._next_s = next_s + self.period_s if time_s - next_s < self.period_s else time_s + self.period_s
        return True

    def reset_timing(self) -> None:
        """Forget the schedule (after a pause in telemetry)."""
        self._next_s = None

    def pause(self) -> None:
        """The companion went idle (or the FC rebooted): forget the hold point, clocks, escape, integrator, route.

        Visited, skipped and the current target are kept (:func:`guidance.pause_memory`). The route is
        planned afresh from wherever the boat is when it resumes (it may have drifted, been moved by hand,
        or the route may have been planned on a position the FC no longer stands by).
        """
        self.memory = pause_memory(self.memory)
        self._next_s = None
        self.router = RouteFollower(self.params)

    def step(self, state: VesselState | None, directive: Directive) -> StepOutput | None:
        """One guidance step; ``None`` without a mission."""
        if self.mission is None:
            return None
        out = control_step(state, self.mission, self.params, self.memory, directive, self.router.route)
        self.memory = out.memory
        self.steps += 1
        return out

    def plan(self, state: VesselState | None, out: StepOutput) -> str | None:
        """The route layer after a step (run after the outputs are sent): re-plan, pass corners, skip.

        A target with no route is skipped at once (its TARGET_SKIPPED comes with the next step). A fault
        in planning never stops the service: guidance flies straight to the point (the paper's
        behaviour, NSB still keeping the zones) and the returned text tells the operator once.
        """
        if self.mission is None or state is None:
            return None
        try:
            self.memory = follow_route(self.router, state, self.mission, self.memory, out.internals)
        except Exception as exc:
            self.router = RouteFollower(self.params)
            first = self.route_error is None
            self.route_error = f"{type(exc).__name__}: {exc}"
            return f"Route error: {type(exc).__name__}; flying straight" if first else None
        if self.route_error is not None:
            self.route_error = None
            return "Route back"
        return None
