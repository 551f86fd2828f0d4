"""NSB guidance for an under-actuated boat: pure math, no I/O, no clocks, no asyncio, no pymavlink."""

from guidance.memory import (
    GuidanceMemory,
    goto_point,
    initial_memory,
    pause_memory,
    restore_memory,
    resume_mission,
    skip_target,
)
from guidance.step import Internals, StepOutput, control_step
from guidance.types import (
    NEUTRAL,
    ActuatorCommand,
    CircleZone,
    Directive,
    Event,
    EventKind,
    GuidanceParams,
    Mission,
    Phase,
    PolygonZone,
    Target,
    VesselState,
    Zone,
)

__all__ = [
    "NEUTRAL",
    "ActuatorCommand",
    "CircleZone",
    "Directive",
    "Event",
    "EventKind",
    "GuidanceMemory",
    "GuidanceParams",
    "Internals",
    "Mission",
    "Phase",
    "PolygonZone",
    "StepOutput",
    "Target",
    "VesselState",
    "Zone",
    "control_step",
    "goto_point",
    "initial_memory",
    "pause_memory",
    "restore_memory",
    "resume_mission",
    "skip_target",
]
