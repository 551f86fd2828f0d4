"""The simulator's own parameters (``SIM_``): clock, actuator wiring and time-outs, battery.

Owned by :mod:`mavlink_sim`. The physical constants of a hull are in :mod:`params.vessels`.
"""

from __future__ import annotations

from dataclasses import dataclass

from params.spec import ParamSpec, ParamType
from params.values import param

__all__ = ["SIM_SPECS", "SimParams"]

SIM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("SIM_PHYS_DT", 0.01, 0.001, 0.1, "s", "Physics integration step"),
    ParamSpec("SIM_FRAME_DT", 0.1, 0.01, 1.0, "s", "Lockstep frame: simulated time advanced per frame"),
    ParamSpec(
        "SIM_LOCK_TMO",
        0.5,
        0.001,
        5.0,
        "s",
        "Lockstep: wall-clock wait for the actuator answer per frame while a peer is driving",
    ),
    ParamSpec(
        "SIM_LOCK_IDLE",
        0.02,
        0.001,
        5.0,
        "s",
        "Lockstep: wall-clock wait per frame while no peer is driving (after a frame that timed out)",
    ),
    ParamSpec(
        "SIM_CMD_TMO",
        0.0,
        0.0,
        60.0,
        "s",
        "Test option, no autopilot has it: outputs not commanded for this long go neutral (0 off, as on ArduPilot/PX4)",
    ),
    ParamSpec(
        "SIM_RC_RX",
        0,
        0,
        1,
        "enum",
        "RC receiver: 0 none (RC inputs keep the last override), 1 present with every stick at trim",
        ParamType.INT8,
        {0: "no receiver", 1: "receiver, sticks at trim"},
    ),
    ParamSpec("SIM_OUT_LEFT", 1, 1, 8, "", "Servo output wired to the left thruster", ParamType.INT8),
    ParamSpec("SIM_OUT_RUDDER", 2, 1, 8, "", "Servo output wired to the rudder", ParamType.INT8),
    ParamSpec("SIM_OUT_RIGHT", 3, 1, 8, "", "Servo output wired to the right thruster", ParamType.INT8),
    ParamSpec("SIM_BATT_V", 16.0, 0.0, 60.0, "V", "Battery voltage reported"),
    ParamSpec("SIM_BATT_MAH", 10000.0, 100.0, 1.0e6, "mAh", "Battery capacity"),
    ParamSpec(
        "SIM_GPS_DISABLE",
        0,
        0,
        1,
        "enum",
        "Fault injection: GPS without fix",
        ParamType.INT8,
        {0: "GPS ok", 1: "no fix"},
    ),
)


@dataclass(frozen=True, slots=True)
class SimParams:
    """The simulator's clock, wiring and time-outs (see :data:`SIM_SPECS`)."""

    physics_step_s: float = param("SIM_PHYS_DT")
    frame_s: float = param("SIM_FRAME_DT")
    lockstep_timeout_s: float = param("SIM_LOCK_TMO")
    lockstep_idle_timeout_s: float = param("SIM_LOCK_IDLE")
    command_timeout_s: float = param("SIM_CMD_TMO")
    rc_receiver: int = param("SIM_RC_RX")
    output_left: int = param("SIM_OUT_LEFT")
    output_rudder: int = param("SIM_OUT_RUDDER")
    output_right: int = param("SIM_OUT_RIGHT")
    battery_v: float = param("SIM_BATT_V")
    battery_mah: float = param("SIM_BATT_MAH")
