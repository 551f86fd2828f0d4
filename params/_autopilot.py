"""The simulated flight controller's parameters, under ArduPilot Rover's own names.

These are the exception to the project's prefix rule: a ground station connected to the simulator
must see the names a real ArduPilot boat has (``SERVO1_FUNCTION``, ``RC_OVERRIDE_TIME``...), so that
what works against the simulator works on the boat. Owned by :mod:`mavlink_sim`.
"""

from __future__ import annotations

from params.spec import ParamSpec, ParamType

__all__ = ["AUTOPILOT_SPECS"]

AUTOPILOT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", 1, 1, 255, "", "MAVLink system id of the autopilot", ParamType.INT16),
)
