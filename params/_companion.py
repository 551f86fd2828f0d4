"""The companion service's parameters: actuator output (``OUT_``) and the service itself (``COMP_``).

Owned by the companion; guidance never reads these. The output defaults match the simulator's
ArduPilot flavour (outputs 1 left thruster, 2 rudder, 3 right thruster; PWM 1100/1500/1900;
QBoat-I thrust curve T = T_fwd c|c| forward, T_rev c|c| reverse, dead band 0.02).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from params.spec import ParamRule, ParamSpec, ParamType
from params.values import param

__all__ = ["COMPANION_RULES", "COMPANION_SPECS", "FailsafeParams", "OutputParams", "SecurityParams", "ServiceParams"]

_DEG = math.pi / 180.0

#: OUT_PROFILE values.
PROFILE_SERVO = 0
PROFILE_RC_OVERRIDE = 1
PROFILE_ACTUATOR = 2

#: COMP_GCS_ACTION values.
GCS_LOSS_CONTINUE = 0
GCS_LOSS_HOLD = 1
GCS_LOSS_RETURN = 2

COMPANION_SPECS: tuple[ParamSpec, ...] = (
    # --- actuator output -------------------------------------------------------------------------
    ParamSpec(
        "OUT_PROFILE",
        1,
        0,
        2,
        "enum",
        "Actuator output profile",
        ParamType.INT8,
        {0: "ardupilot DO_SET_SERVO", 1: "ardupilot RC_CHANNELS_OVERRIDE", 2: "px4 DO_SET_ACTUATOR"},
    ),
    ParamSpec(
        "OUT_NOSTOP_OK",
        0,
        0,
        1,
        "enum",
        "Accept outputs the FC does not stop if the companion dies (0; 2 unless PX4 COM_OBL_RC_ACT 7)",
        ParamType.INT8,
        {0: "refuse", 1: "accepted"},
    ),
    ParamSpec(
        "OUT_FC_WDOG",
        0,
        0,
        1,
        "enum",
        "The FC runs companion/fc/nsb_watchdog.lua (profiles 0, 1): drive only while its NSBW beacon arrives",
        ParamType.INT8,
        {0: "not required", 1: "required (an FC-side stop: OUT_NOSTOP_OK not needed)"},
    ),
    ParamSpec(
        "OUT_CH_LEFT", 1, 1, 16, "", "Output (servo/RC channel/actuator slot) of the left thruster", ParamType.INT8
    ),
    ParamSpec("OUT_CH_RUDDER", 2, 1, 16, "", "Output (servo/RC channel/actuator slot) of the rudder", ParamType.INT8),
    ParamSpec(
        "OUT_CH_RIGHT", 3, 1, 16, "", "Output (servo/RC channel/actuator slot) of the right thruster", ParamType.INT8
    ),
    ParamSpec("OUT_PWM_MIN", 1100, 800, 1500, "us", "PWM at full reverse / full port rudder", ParamType.INT16),
    ParamSpec(
        "OUT_PWM_TRIM", 1500, 1000, 2000, "us", "PWM at neutral (stopped thruster, centred rudder)", ParamType.INT16
    ),
    ParamSpec("OUT_PWM_MAX", 1900, 1500, 2200, "us", "PWM at full forward / full starboard rudder", ParamType.INT16),
    ParamSpec("OUT_THR_FWD", 10.0, 0.1, 1000.0, "N", "Thrust curve: thrust at full forward command (T = T_fwd c|c|)"),
    ParamSpec("OUT_THR_REV", 5.0, 0.1, 1000.0, "N", "Thrust curve: thrust magnitude at full reverse command"),
    ParamSpec("OUT_DEADBAND", 0.02, 0.0, 0.5, "", "Thrust curve: normalised commands below this give no thrust"),
    ParamSpec("OUT_RUD_MAX", 35.0 * _DEG, 0.01, 1.5, "rad", "Rudder angle at full normalised command"),
    ParamSpec(
        "OUT_RC_SYSID", 255, 1, 255, "", "System id RC overrides are sent from (the FC's SYSID_MYGCS)", ParamType.INT16
    ),
    ParamSpec("OUT_RC_HZ", 10.0, 2.0, 50.0, "Hz", "RC override refresh rate (keeps the FC's override time-out away)"),
    # --- service ---------------------------------------------------------------------------------
    ParamSpec("COMP_CTRL_HZ", 10.0, 1.0, 50.0, "Hz", "Control rate"),
    ParamSpec("COMP_POS_TMO", 1.5, 0.1, 30.0, "s", "Position older than this (FC time) -> neutral outputs"),
    ParamSpec("COMP_FC_TMO", 3.0, 0.5, 30.0, "s", "No FC heartbeat for this long -> link lost, neutral"),
    ParamSpec("COMP_GCS_TMO", 5.0, 0.5, 120.0, "s", "No GCS heartbeat for this long -> GCS link lost"),
    ParamSpec(
        "COMP_GCS_ACTION",
        0,
        0,
        2,
        "enum",
        "What to do when the ground station link is lost",
        ParamType.INT8,
        {GCS_LOSS_CONTINUE: "continue", GCS_LOSS_HOLD: "hold", GCS_LOSS_RETURN: "return"},
    ),
    ParamSpec(
        "COMP_MIS_RTX",
        0.25,
        0.05,
        1.0,
        "s",
        "Mission upload: shortest time-out before the FC's request is sent to a station again (else the round trip)",
    ),
    ParamSpec(
        "COMP_MIS_ACKS",
        1,
        1,
        10,
        "",
        "Mission upload: times the FC's final MISSION_ACK is sent to the station",
        ParamType.INT8,
    ),
    ParamSpec(
        "COMP_MIS_PRB",
        6,
        0,
        20,
        "",
        "Mission upload: times the FC's last request is sent again after its final ACK while the station is silent",
        ParamType.INT8,
    ),
    ParamSpec(
        "COMP_MIS_RST",
        1,
        0,
        1,
        "enum",
        "Mission upload: after a failed ArduPilot mission or rally upload, upload the previous list back",
        ParamType.INT8,
        {0: "off", 1: "restore"},
    ),
    ParamSpec("COMP_NVF_HZ", 10.0, 0.0, 50.0, "Hz", "Rate of NAMED_VALUE_FLOAT guidance internals (0 = off)"),
    ParamSpec(
        "COMP_NCO_HZ",
        2.0,
        0.0,
        50.0,
        "Hz",
        "Rate of NAV_CONTROLLER_OUTPUT while driving (QGC's course, distance, cross-track; 0 = off)",
    ),
    ParamSpec(
        "COMP_NVF_GCS_HZ",
        2.0,
        0.0,
        50.0,
        "Hz",
        "At most this rate of the internals goes to the ground stations (the tlog and MQTT keep COMP_NVF_HZ)",
    ),
    # --- security (MAVLink 2 signing needs --signing-key; these say how strict it is) -------------
    ParamSpec("COMP_SIGN_GRACE", 60.0, 0.0, 600.0, "s", "Signing: how far behind our timestamp a new stream may start"),
    ParamSpec(
        "COMP_SIGN_FC",
        0,
        0,
        1,
        "enum",
        "Signing: also refuse unsigned frames from the flight controller",
        ParamType.INT8,
        {0: "GCS links only", 1: "GCS and FC links"},
    ),
    ParamSpec(
        "COMP_GCS_SYSID", 0, 0, 255, "", "Only this ground-station system id may command (0 = any)", ParamType.INT16
    ),
)


#: Conditions between the output parameters: an inverted PWM range would reverse a thruster, two
#: actuators on one output would drive one with the other's command. OUT_PROFILE 2 (PX4) needs no
#: OUT_NOSTOP_OK here: the companion reads PX4's COM_OBL_RC_ACT at run time and drives only with 7
#: (Disarm on offboard loss) unless OUT_NOSTOP_OK 1 (companion.core, _check_offboard_loss).
COMPANION_RULES: tuple[ParamRule, ...] = (
    ParamRule(
        ("OUT_PWM_MIN", "OUT_PWM_TRIM", "OUT_PWM_MAX"),
        lambda low, trim, high: low < trim < high,
        "OUT_PWM_MIN < OUT_PWM_TRIM < OUT_PWM_MAX",
    ),
    ParamRule(
        ("OUT_PROFILE", "OUT_NOSTOP_OK", "OUT_FC_WDOG"),
        lambda profile, accepted, watchdog: (
            profile in (PROFILE_RC_OVERRIDE, PROFILE_ACTUATOR) or accepted == 1 or watchdog == 1
        ),
        "OUT_PROFILE 0 (DO_SET_SERVO) holds the last thrust on the FC if the companion dies; set OUT_NOSTOP_OK 1 "
        "to accept that, or use OUT_PROFILE 1 (RC override: it expires after RC_OVERRIDE_TIME, and an RC receiver "
        "at neutral then stops the thrusters), or install companion/fc/nsb_watchdog.lua on the FC and set "
        "OUT_FC_WDOG 1 (ArduPilot)",
    ),
    ParamRule(
        ("OUT_PROFILE", "OUT_FC_WDOG"),
        lambda profile, watchdog: watchdog == 0 or profile != PROFILE_ACTUATOR,
        "OUT_FC_WDOG 1 needs an ArduPilot profile (OUT_PROFILE 0 or 1): PX4 runs no Lua scripts",
    ),
    ParamRule(
        ("OUT_CH_LEFT", "OUT_CH_RUDDER", "OUT_CH_RIGHT"),
        lambda left, rudder, right: len({left, rudder, right}) == 3,
        "OUT_CH_LEFT, OUT_CH_RUDDER and OUT_CH_RIGHT must be three different outputs",
    ),
)


@dataclass(frozen=True, slots=True)
class OutputParams:
    """How demands become actuator messages: profile, channel mapping, PWM range, thrust curve."""

    profile: int = param("OUT_PROFILE")
    nostop_ok: int = param("OUT_NOSTOP_OK")
    fc_watchdog: int = param("OUT_FC_WDOG")
    channel_left: int = param("OUT_CH_LEFT")
    channel_rudder: int = param("OUT_CH_RUDDER")
    channel_right: int = param("OUT_CH_RIGHT")
    pwm_min_us: int = param("OUT_PWM_MIN")
    pwm_trim_us: int = param("OUT_PWM_TRIM")
    pwm_max_us: int = param("OUT_PWM_MAX")
    thrust_forward_n: float = param("OUT_THR_FWD")
    thrust_reverse_n: float = param("OUT_THR_REV")
    deadband: float = param("OUT_DEADBAND")
    rudder_max_rad: float = param("OUT_RUD_MAX")
    rc_sysid: int = param("OUT_RC_SYSID")
    rc_rate_hz: float = param("OUT_RC_HZ")


@dataclass(frozen=True, slots=True)
class ServiceParams:
    """Rates of the service."""

    control_rate_hz: float = param("COMP_CTRL_HZ")
    internals_rate_hz: float = param("COMP_NVF_HZ")
    nav_output_rate_hz: float = param("COMP_NCO_HZ")
    internals_gcs_rate_hz: float = param("COMP_NVF_GCS_HZ")
    mission_retry_floor_s: float = param("COMP_MIS_RTX")
    mission_ack_copies: int = param("COMP_MIS_ACKS")
    mission_probes: int = param("COMP_MIS_PRB")
    mission_restore: int = param("COMP_MIS_RST")


@dataclass(frozen=True, slots=True)
class SecurityParams:
    """Who may command: signing strictness and the ground station's system id."""

    signing_grace_s: float = param("COMP_SIGN_GRACE")
    sign_fc_link: int = param("COMP_SIGN_FC")
    gcs_sysid: int = param("COMP_GCS_SYSID")


@dataclass(frozen=True, slots=True)
class FailsafeParams:
    """Time-outs and the ground-station-loss action."""

    position_timeout_s: float = param("COMP_POS_TMO")
    fc_timeout_s: float = param("COMP_FC_TMO")
    gcs_timeout_s: float = param("COMP_GCS_TMO")
    gcs_loss_action: int = param("COMP_GCS_ACTION")
