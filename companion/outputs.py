"""Actuator output profiles: newtons and radians -> the flight controller's actuator messages.

Pure functions and small classes, no I/O; the caller sends the frames.

* The thrust curve of the simulator and of typical ESC/propeller pairs, T = T_fwd c|c| (c >= 0),
  T = T_rev c|c| (c < 0), with a dead band below ``OUT_DEADBAND``, is inverted:
  c = sqrt(T / T_fwd) forward, c = -sqrt(|T| / T_rev) reverse, clipped to [-1, 1]. The rudder angle is
  normalised by ``OUT_RUD_MAX``. Anything not finite becomes 0 (neutral): NaN never reaches an output.
* Normalised c -> PWM: trim + c (max - trim) above trim, trim + c (trim - min) below (the simulator's
  and ArduPilot's SERVOn_MIN/TRIM/MAX rule).
* Profiles (``OUT_PROFILE``): 0 MAV_CMD_DO_SET_SERVO, three commands each period sent back to back
  without waiting for each acknowledgement (outputs must be RCPassThru, SERVOn_FUNCTION 1, on the
  FC; on a real ArduPilot boat set the thruster/rudder outputs to 1 and let the companion drive
  them); 1 RC_CHANNELS_OVERRIDE from the FC's GCS system id (``OUT_RC_SYSID``, 255), unmapped channels
  1-8 at 65535 ("ignore"), 9-18 at 0, released with 0; 2 MAV_CMD_DO_SET_ACTUATOR (PX4), normalised,
  NaN for slots we do not drive.
* :class:`RefusalReporter` turns a refused COMMAND_ACK for an output command into one operator
  message per (command, result), however many periods keep being refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion import codec
from guidance import ActuatorCommand
from params import OutputParams
from params._companion import PROFILE_ACTUATOR, PROFILE_RC_OVERRIDE, PROFILE_SERVO

__all__ = [
    "NEUTRAL_DEMAND",
    "ActuatorDemand",
    "OutputProfile",
    "RefusalReporter",
    "demand_from_command",
    "normalised_thrust",
    "pwm_from_normalised",
]

_RESULT_NAMES = {1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED", 6: "CANCELLED"}
_COMMAND_NAMES = {codec.MAV_CMD_DO_SET_SERVO: "DO_SET_SERVO", codec.MAV_CMD_DO_SET_ACTUATOR: "DO_SET_ACTUATOR"}
_RC_IGNORE = 65535
_RC_RELEASE_HIGH = 65534  # UINT16_MAX - 1: release a channel 9-18 back to the radio


@dataclass(frozen=True, slots=True)
class ActuatorDemand:
    """Normalised commands in [-1, 1]: thrusters +1 full forward, rudder +1 full starboard."""

    left: float
    rudder: float
    right: float


NEUTRAL_DEMAND = ActuatorDemand(0.0, 0.0, 0.0)


def _finite_clip(value: float) -> float:
    if not math.isfinite(value):
        return 0.0
    return max(-1.0, min(1.0, value))


def normalised_thrust(thrust_n: float, params: OutputParams) -> float:
    """The normalised command that gives ``thrust_n`` through the thrust curve (0 for NaN/inf)."""
    if not math.isfinite(thrust_n) or thrust_n == 0.0:
        return 0.0
    if thrust_n > 0.0:
        c = math.sqrt(thrust_n / params.thrust_forward_n)
    else:
        c = -math.sqrt(-thrust_n / params.thrust_reverse_n)
    if abs(c) < params.deadband:
        # Below the dead band the thruster gives nothing; the smallest command that moves it is the
        # band's edge, but a thrust this small is noise: stop.
        return 0.0
    return _finite_clip(c)


def demand_from_command(command: ActuatorCommand, params: OutputParams) -> ActuatorDemand:
    """Newtons and radians -> normalised demands, never NaN."""
    rudder = command.rudder_rad / params.rudder_max_rad if math.isfinite(command.rudder_rad) else 0.0
    return ActuatorDemand(
        normalised_thrust(command.thrust_left_n, params),
        _finite_clip(rudder),
        normalised_thrust(command.thrust_right_n, params),
    )


def pwm_from_normalised(c: float, params: OutputParams) -> int:
    """PWM microseconds for a normalised command."""
    c = _finite_clip(c)
    trim = params.pwm_trim_us
    if c >= 0.0:
        return round(trim + c * (params.pwm_max_us - trim))
    return round(trim + c * (trim - params.pwm_min_us))


class OutputProfile:
    """Builds the frames of the configured profile for a demand.

    Parameters
    ----------
    params
        The output parameters.
    encoder
        The companion component's encoder (commands).
    rc_encoder
        The encoder with the GCS identity (``OUT_RC_SYSID``/190) for RC overrides.
    target_system
        The autopilot's system id; component 1 is the target.
    """

    def __init__(
        self, params: OutputParams, encoder: codec.Encoder, rc_encoder: codec.Encoder, target_system: int
    ) -> None:
        self.params = params
        self._encoder = encoder
        self._rc_encoder = rc_encoder
        self.target_system = target_system

    def _mapping(self, demand: ActuatorDemand) -> list[tuple[int, float]]:
        p = self.params
        return [(p.channel_left, demand.left), (p.channel_rudder, demand.rudder), (p.channel_right, demand.right)]

    def frames(self, demand: ActuatorDemand) -> list[bytes]:
        """The frames that put ``demand`` on the outputs."""
        p = self.params
        target = self.target_system
        if p.profile == PROFILE_SERVO:
            return [
                self._encoder.command_long(
                    target, 1, codec.MAV_CMD_DO_SET_SERVO, (channel, pwm_from_normalised(value, p))
                )
                for channel, value in self._mapping(demand)
            ]
        if p.profile == PROFILE_RC_OVERRIDE:
            channels = [_RC_IGNORE] * 8 + [0] * 10
            for channel, value in self._mapping(demand):
                channels[channel - 1] = pwm_from_normalised(value, p)
            return [self._rc_encoder.rc_channels_override(target, 1, channels)]
        if p.profile == PROFILE_ACTUATOR:
            sets: dict[int, list[float]] = {}
            for channel, value in self._mapping(demand):
                slots = sets.setdefault((channel - 1) // 6, [math.nan] * 6)
                slots[(channel - 1) % 6] = _finite_clip(value)
            return [
                self._encoder.command_long(target, 1, codec.MAV_CMD_DO_SET_ACTUATOR, (*slots, float(index)))
                for index, slots in sorted(sets.items())
            ]
        msg = f"OUT_PROFILE: unknown profile {p.profile}"
        raise ValueError(msg)

    def release_frames(self) -> list[bytes]:
        """Frames that hand the outputs back when the companion stops driving (RC override release).

        RC_CHANNELS_OVERRIDE releases channels 1-8 with 0 but channels 9-18 with UINT16_MAX - 1 (65534):
        there 0 means "ignore this field", which would leave the last override in force.
        """
        if self.params.profile != PROFILE_RC_OVERRIDE:
            return []
        channels = [_RC_IGNORE] * 8 + [0] * 10
        for channel, _ in self._mapping(NEUTRAL_DEMAND):
            channels[channel - 1] = 0 if channel <= 8 else _RC_RELEASE_HIGH
        return [self._rc_encoder.rc_channels_override(self.target_system, 1, channels)]

    @property
    def is_rc_override(self) -> bool:
        """Whether the profile needs a periodic refresh (the FC's RC override time-out)."""
        return self.params.profile == PROFILE_RC_OVERRIDE


class RefusalReporter:
    """One operator message per refused (output command, result); acks of other commands are ignored."""

    def __init__(self) -> None:
        self._reported: set[tuple[int, int]] = set()
        self.refusals = 0

    def on_ack(self, ack: codec.CommandAck) -> str | None:
        """The text to report for this ack, or ``None`` (accepted, not an output command, or already told)."""
        name = _COMMAND_NAMES.get(ack.command)
        if name is None or ack.result in (codec.MAV_RESULT_ACCEPTED, codec.MAV_RESULT_IN_PROGRESS):
            return None
        self.refusals += 1
        key = (ack.command, ack.result)
        if key in self._reported:
            return None
        self._reported.add(key)
        return f"{name} refused: {_RESULT_NAMES.get(ack.result, str(ack.result))}"

    @property
    def has_refusals(self) -> bool:
        """Whether any output command has been refused."""
        return bool(self._reported)
