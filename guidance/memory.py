"""What the control step remembers between periods, and the operator's and the companion's edits to it.

:class:`GuidanceMemory` is returned by every :func:`guidance.control_step` and passed to the next one.
:func:`initial_memory` starts a mission, :func:`restore_memory` continues one (visited and skipped
targets from the companion's progress file), :func:`skip_target` is the operator's skip or
set-current, :func:`goto_point` and :func:`resume_mission` the operator's go-to (DO_REPOSITION) and
its end, and :func:`pause_memory` is what to resume with after an idle period.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from guidance.avoidance import AvoidanceMemory, ZoneCache
from guidance.escape import EscapeState
from guidance.supervisor import Progress, StationState, SupervisorMemory
from guidance.types import Directive, EventKind

__all__ = [
    "Context",
    "GuidanceMemory",
    "goto_point",
    "initial_memory",
    "pause_memory",
    "restore_memory",
    "resume_mission",
    "skip_target",
]


@dataclass(frozen=True, slots=True)
class Context:
    """What changes only with the directive, the mission or an operator action.

    Attributes
    ----------
    mission_id
        The mission the memory belongs to (None until the first step).
    hold_station
        Station keeping for Directive.HOLD.
    invalid
        The last state was missing or NaN.
    last_directive
        The directive of the last step.
    pending
        Events queued by :func:`skip_target` and :func:`pause_memory`, sent at the next step.
    zone_cache
        The mission's zone tasks (a cache of a pure function, not state).
    """

    mission_id: int | None = None
    hold_station: StationState | None = None
    invalid: bool = False
    last_directive: Directive = Directive.RUN
    pending: tuple[tuple[EventKind, int | None, str], ...] = ()
    zone_cache: ZoneCache | None = field(default=None, repr=False, compare=False)


_NO_AVOIDANCE = AvoidanceMemory()
_NO_CONTEXT = Context()
_NO_SUPERVISOR = SupervisorMemory()


class GuidanceMemory(NamedTuple):
    """Everything the step remembers between periods (immutable: each step returns a new one).

    The fields are grouped by how often they change, so that a period rebuilds only the small outer
    record and reuses the unchanged parts. The outer record is a NamedTuple rather than a frozen
    dataclass (the house default): one is built every period, and a frozen dataclass of five fields
    costs about 1.1 us to build here against 0.3 us for the tuple (``scripts/bench_guidance.py``).
    The properties give every item by name.

    Attributes
    ----------
    supervisor
        Visited/skipped sets, current target, station keeping.
    last_time_s
        ``time_s`` of the last valid state.
    surge_integral_n
        The maneuvering controller's surge integrator (:func:`guidance.heading.maneuver`).
    avoidance
        Escape in progress, its progress clock, avoidance-event state.
    context
        Mission id, HOLD station, invalid flag, last directive, queued events, zone-task cache.
    """

    supervisor: SupervisorMemory = _NO_SUPERVISOR
    last_time_s: float | None = None
    surge_integral_n: float = 0.0
    avoidance: AvoidanceMemory = _NO_AVOIDANCE
    context: Context = _NO_CONTEXT

    @property
    def visited(self) -> frozenset[int]:
        """Mission seqs of the targets reached."""
        return self.supervisor.visited

    @property
    def skipped(self) -> frozenset[int]:
        """Mission seqs of the targets given up."""
        return self.supervisor.skipped

    @property
    def target_seq(self) -> int | None:
        """The current target's seq, or None."""
        return self.supervisor.target_seq

    @property
    def mission_id(self) -> int | None:
        """The mission this memory belongs to (None until the first step)."""
        return self.context.mission_id

    @property
    def escape(self) -> EscapeState | None:
        """The escape in progress, if any."""
        return self.avoidance.escape

    @property
    def escape_progress(self) -> Progress | None:
        """Progress while avoiding (escape trigger (b))."""
        return self.avoidance.escape_progress

    @property
    def avoidance_on(self) -> bool:
        """Whether AVOIDANCE_ON has been reported (and not yet AVOIDANCE_OFF)."""
        return self.avoidance.avoidance_on

    @property
    def avoidance_last_s(self) -> float:
        """When a zone task was last active."""
        return self.avoidance.avoidance_last_s

    @property
    def hold_station(self) -> StationState | None:
        """Station keeping for Directive.HOLD."""
        return self.context.hold_station

    @property
    def invalid(self) -> bool:
        """The last state was missing or NaN."""
        return self.context.invalid

    @property
    def last_directive(self) -> Directive:
        """The directive of the last step."""
        return self.context.last_directive

    @property
    def pending(self) -> tuple[tuple[EventKind, int | None, str], ...]:
        """Events queued by :func:`skip_target`, sent at the next step."""
        return self.context.pending


def initial_memory() -> GuidanceMemory:
    """A fresh memory: nothing visited, no target yet."""
    return GuidanceMemory()


def restore_memory(visited: Iterable[int], skipped: Iterable[int] = ()) -> GuidanceMemory:
    """A memory that continues a mission: ``visited`` and ``skipped`` are never selected again."""
    return GuidanceMemory(SupervisorMemory(visited=frozenset(visited), skipped=frozenset(skipped)))


def skip_target(memory: GuidanceMemory, seq: int | None = None, reason: str = "operator") -> GuidanceMemory:
    """Operator skip (``seq`` None: give up the current target) or set-current (``seq``: go there next).

    Skipping queues a TARGET_SKIPPED event (detail ``reason``: "operator", or the route layer's "no
    route ...") for the next step. Setting the current target
    takes ``seq`` out of the visited and skipped sets and makes it the target (if the mission has no
    such seq the next step selects as usual), and ends a go-to. Either way a hold under way is dropped.
    """
    sup = memory.supervisor
    context = memory.context
    if seq is None:
        if sup.target_seq is None:
            return memory
        context = replace(context, pending=(*context.pending, (EventKind.TARGET_SKIPPED, sup.target_seq, reason)))
        sup = replace(sup, skipped=sup.skipped | {sup.target_seq}, target_seq=None, progress=None, hold_since_s=None)
    else:
        sup = replace(
            sup,
            visited=sup.visited - {seq},
            skipped=sup.skipped - {seq},
            target_seq=seq,
            progress=None,
            all_done=False,
            hold_since_s=None,
            goto_ne=None,
        )
    return GuidanceMemory(
        sup,
        memory.last_time_s,
        memory.surge_integral_n,
        memory.avoidance._replace(escape=None, escape_progress=None),
        context,
    )


def goto_point(memory: GuidanceMemory, north_m: float, east_m: float) -> GuidanceMemory:
    """The operator's go-to (DO_REPOSITION accepted by the FC): go to this point and keep it.

    The targets wait (visited, skipped and the current target are kept; a hold under way starts again
    afterwards); a later go-to replaces this one. :func:`resume_mission` ends it.
    """
    sup = replace(memory.supervisor, goto_ne=(north_m, east_m), progress=None, hold_since_s=None)
    return memory._replace(supervisor=sup, avoidance=memory.avoidance._replace(escape=None, escape_progress=None))


def resume_mission(memory: GuidanceMemory) -> GuidanceMemory:
    """End a go-to: the mission goes on from the current target (its stall clock afresh)."""
    sup = memory.supervisor
    if sup.goto_ne is None:
        return memory
    return memory._replace(supervisor=replace(sup, goto_ne=None, progress=None))


def pause_memory(memory: GuidanceMemory) -> GuidanceMemory:
    """The memory to resume with after an idle period (disarmed, another mode, link lost, FC reboot).

    Keeps what the mission has achieved and chosen (visited, skipped, the current target, whether
    ALL_TARGETS_DONE / RESTORE_REACHED were reported, the mission id) and forgets everything that
    belongs to the moment the pause began: the HOLD station (a new hold holds where it begins), the
    stall and escape progress clocks, the escape itself (an ESCAPE_OFF "paused" event is queued if
    one was on), the restore-point dwell timer and drift estimate, a target's hold under way (it
    starts again on arrival), the surge integrator, and the time of the last state (the next step
    has dt = 0, whatever the clock did meanwhile). A go-to point is kept.
    """
    sup = memory.supervisor
    station = sup.station
    if station is not None:
        station = replace(station, drifting=False, inside_since_s=None, drift_n_m_s=0.0, drift_e_m_s=0.0)
    if sup.progress is not None or station is not sup.station or sup.hold_since_s is not None:
        sup = replace(sup, progress=None, station=station, hold_since_s=None)
    avoidance = memory.avoidance
    pending = memory.context.pending
    if avoidance.escape is not None:
        pending = (*pending, (EventKind.ESCAPE_OFF, sup.target_seq, "paused"))
    return GuidanceMemory(
        sup,
        None,
        0.0,
        AvoidanceMemory(None, None, avoidance.avoidance_on, -math.inf),
        replace(memory.context, hold_station=None, last_directive=Directive.STOP, pending=pending),
    )
