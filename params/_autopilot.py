"""The simulated flight controller's parameters, under ArduPilot Rover's (and PX4's) own names.

These are the exception to the project's prefix rule: a ground station connected to the simulator
must see the names a real ArduPilot boat has (``SERVO1_FUNCTION``, ``RC_OVERRIDE_TIME``...), so that
what works against the simulator works on the boat. Owned by :mod:`mavlink_sim`.

Shipped output defaults (ArduPilot flavour): outputs 1-3 are ``RCPassThru`` (function 1), the only
function group on which a real ArduPilot accepts both ``MAV_CMD_DO_SET_SERVO`` and RC override
pass-through, with 1100/1500/1900 us limits. A real ArduPilot Rover boat wired the same way needs
``SERVO1_FUNCTION=1``, ``SERVO2_FUNCTION=1``, ``SERVO3_FUNCTION=1`` (instead of 73 / 26 / 74), reversible
ESCs with 1500 us = stop, ``SYSID_MYGCS`` = the sysid that sends RC overrides, and the autopilot's own
mixer therefore bypassed. :data:`PX4_SPECS` is the PX4 flavour's table (``PWM_MAIN_FUNCn`` = 301..306,
"Peripheral via Actuator Set 1..6").
"""

from __future__ import annotations

from params.spec import ParamSpec, ParamType

__all__ = ["AUTOPILOT_SPECS", "PX4_SPECS", "SERVO_CHANNELS", "SERVO_FUNCTIONS"]

#: Number of servo outputs the simulated flight controller has (SERVO1..SERVO8).
SERVO_CHANNELS = 8

#: ArduPilot SRV_Channel function numbers the simulator knows (others are refused).
SERVO_FUNCTIONS: dict[int, str] = {
    0: "Disabled",
    1: "RCPassThru",
    26: "GroundSteering",
    70: "Throttle",
    73: "ThrottleLeft",
    74: "ThrottleRight",
    **{50 + n: f"RCIN{n}" for n in range(1, 17)},
}


def _servo_specs() -> tuple[ParamSpec, ...]:
    specs: list[ParamSpec] = []
    for n in range(1, SERVO_CHANNELS + 1):
        default_function = 1 if n <= 3 else 0
        specs += [
            ParamSpec(
                f"SERVO{n}_FUNCTION",
                default_function,
                0,
                255,
                "enum",
                f"Output {n} function (1 RCPassThru, 26 steering, 73/74 throttle left/right)",
                ParamType.INT16,
                dict(SERVO_FUNCTIONS),
            ),
            ParamSpec(f"SERVO{n}_MIN", 1100, 800, 2200, "us", f"Output {n} minimum PWM", ParamType.INT16),
            ParamSpec(f"SERVO{n}_TRIM", 1500, 800, 2200, "us", f"Output {n} trim (neutral) PWM", ParamType.INT16),
            ParamSpec(f"SERVO{n}_MAX", 1900, 800, 2200, "us", f"Output {n} maximum PWM", ParamType.INT16),
        ]
    return tuple(specs)


AUTOPILOT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", 1, 1, 255, "", "MAVLink system id of the autopilot", ParamType.INT16),
    ParamSpec(
        "SYSID_MYGCS", 255, 1, 255, "", "System id of the ground station allowed to override RC", ParamType.INT16
    ),
    ParamSpec(
        "FRAME_CLASS",
        2,
        0,
        3,
        "enum",
        "Frame class",
        ParamType.INT8,
        {0: "Undefined", 1: "Rover", 2: "Boat", 3: "BalanceBot"},
    ),
    ParamSpec(
        "RC_OVERRIDE_TIME", 3.0, -1.0, 120.0, "s", "RC override time-out (0 disables overrides, -1 never expires)"
    ),
    ParamSpec("WP_RADIUS", 2.0, 0.0, 1000.0, "m", "Waypoint acceptance radius"),
    ParamSpec(
        "MIS_DONE_BEHAVE",
        0,
        0,
        3,
        "enum",
        "Mission done behaviour",
        ParamType.INT8,
        {0: "Hold in AUTO", 1: "Loiter in AUTO", 2: "Acro", 3: "Manual"},
    ),
    ParamSpec("CRUISE_SPEED", 1.0, 0.0, 100.0, "m/s", "Cruise speed in auto modes"),
    ParamSpec("CRUISE_THROTTLE", 50, 0, 100, "%", "Throttle at cruise speed", ParamType.INT8),
    ParamSpec("GUID_TIMEOUT", 3.0, 0.1, 5.0, "s", "Guided-mode target time-out"),
    ParamSpec(
        "FS_GCS_ENABLE",
        0,
        0,
        2,
        "enum",
        "GCS failsafe",
        ParamType.INT8,
        {0: "Disabled", 1: "Enabled", 2: "Enabled, continue in auto"},
    ),
    ParamSpec("FS_TIMEOUT", 1.5, 1.0, 100.0, "s", "Failsafe time-out"),
    ParamSpec("FS_ACTION", 2, 0, 2, "enum", "Failsafe action", ParamType.INT8, {0: "Nothing", 1: "RTL", 2: "Hold"}),
    ParamSpec("FENCE_ENABLE", 0, 0, 1, "enum", "Fence enable", ParamType.INT8, {0: "Disabled", 1: "Enabled"}),
    ParamSpec(
        "FENCE_TYPE",
        6,
        0,
        15,
        "bitmask",
        "Fence types (2 circle around home, 4 polygons and circles uploaded)",
        ParamType.INT8,
    ),
    ParamSpec("FENCE_RADIUS", 300.0, 30.0, 10000.0, "m", "Circle fence radius around home"),
    ParamSpec("ARMING_CHECK", 1, 0, 1, "enum", "Pre-arm checks", ParamType.INT32, {0: "Disabled", 1: "All"}),
    # AP_Scripting: the simulator runs the .lua files of nsb-sim --scripts DIR (the SD card's APM/scripts)
    # at start when SCR_ENABLE is 1 (a reboot on a real FC), see mavlink_sim/scripting.py
    ParamSpec(
        "SCR_ENABLE",
        0,
        0,
        1,
        "enum",
        "Lua scripting (read at boot: the scripts folder runs when 1)",
        ParamType.INT8,
        {0: "None", 1: "Lua Scripts"},
    ),
    ParamSpec("SCR_VM_I_COUNT", 10000, 1000, 1000000, "", "Lua VM instructions a script run may use", ParamType.INT32),
    *_servo_specs(),
)

#: PX4 "Peripheral via Actuator Set n" output function numbers.
PX4_ACTUATOR_SET_FUNCTION = 300

PX4_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("MAV_SYS_ID", 1, 1, 255, "", "MAVLink system id of the autopilot", ParamType.INT32),
    ParamSpec("NAV_ACC_RAD", 2.0, 0.05, 200.0, "m", "Waypoint acceptance radius"),
    # commander_params.c (PX4 1.14): the offboard signal-loss time-out and what follows it
    ParamSpec("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "s", "Offboard signal older than this: offboard lost"),
    ParamSpec(
        "COM_OBL_RC_ACT",
        0,
        0,
        7,
        "enum",
        "Offboard loss action (with no RC the stick modes fall back to Hold)",
        ParamType.INT32,
        {
            0: "Position mode",
            1: "Altitude mode",
            2: "Manual",
            3: "Return mode",
            4: "Land mode",
            5: "Hold mode",
            6: "Terminate",
            7: "Disarm",
        },
    ),
    *(
        spec
        for n in range(1, 7)
        for spec in (
            ParamSpec(
                f"PWM_MAIN_FUNC{n}",
                PX4_ACTUATOR_SET_FUNCTION + n if n <= 3 else 0,
                0,
                999,
                "enum",
                f"Output {n} function (301..306 Peripheral via Actuator Set 1..6)",
                ParamType.INT32,
            ),
            ParamSpec(f"PWM_MAIN_MIN{n}", 1100, 800, 2200, "us", f"Output {n} minimum PWM", ParamType.INT32),
            ParamSpec(f"PWM_MAIN_DIS{n}", 1500, 800, 2200, "us", f"Output {n} disarmed (neutral) PWM", ParamType.INT32),
            ParamSpec(f"PWM_MAIN_MAX{n}", 1900, 800, 2200, "us", f"Output {n} maximum PWM", ParamType.INT32),
        )
    ),
)
