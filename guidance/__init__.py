"""NSB guidance for an under-actuated boat: pure math, no I/O, no clocks, no asyncio, no pymavlink."""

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
    "GuidanceParams",
    "Mission",
    "Phase",
    "PolygonZone",
    "Target",
    "VesselState",
    "Zone",
]
