"""The companion service's parameters: actuator output (``OUT_``) and the service itself (``COMP_``).

Owned by the companion; guidance never reads these.
"""

from __future__ import annotations

from dataclasses import dataclass

from params.spec import ParamSpec, ParamType
from params.values import param

__all__ = ["COMPANION_SPECS", "OutputParams", "ServiceParams"]

COMPANION_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "OUT_PROFILE",
        0,
        0,
        2,
        "enum",
        "Actuator output profile",
        ParamType.INT8,
        {0: "ardupilot DO_SET_SERVO", 1: "ardupilot RC_CHANNELS_OVERRIDE", 2: "px4 DO_SET_ACTUATOR"},
    ),
    ParamSpec("COMP_CTRL_HZ", 10.0, 1.0, 50.0, "Hz", "Control rate"),
)


@dataclass(frozen=True, slots=True)
class OutputParams:
    """How demands become actuator messages."""

    profile: int = param("OUT_PROFILE")


@dataclass(frozen=True, slots=True)
class ServiceParams:
    """Rates, time-outs and failsafe choices of the service."""

    control_rate_hz: float = param("COMP_CTRL_HZ")
