"""Servo outputs of the simulated flight controller, under the rules a real one applies.

Pure state, no I/O: the autopilot feeds it decoded actuator messages with the simulated time and
reads back the PWM of every output and the normalised command of each physical actuator.

ArduPilot flavour (``SERVOn_FUNCTION``):

* ``MAV_CMD_DO_SET_SERVO`` (p1 output, p2 PWM) only on outputs whose function is 0 (disabled),
  1 (RCPassThru) or 51-66 (RCIN1-16); any other function -> ``MAV_RESULT_FAILED`` and the STATUSTEXT
  ``ServoRelayEvent: Channel N is already in use``.
* ``RC_CHANNELS_OVERRIDE`` only from system id ``SYSID_MYGCS``; channels 1-8: 65535 = ignore (does not
  refresh), 0 = release; channels 9-18: 0 / 65535 = ignore, 65534 = release. An override expires after
  ``RC_OVERRIDE_TIME`` (0 disables overrides, -1 never expires). RC channel n reaches output n when
  ``SERVOn_FUNCTION`` = 1, or output m when ``SERVOm_FUNCTION`` = 50 + n.
* On a pass-through output the most recent of DO_SET_SERVO and RC override wins.
* Functions 26 (steering), 70 (throttle), 73/74 (throttle left/right) are the autopilot's own mixer:
  in MANUAL it mixes RC 1 (steering) and RC 3 (throttle), as a pilot would drive; otherwise trim.

PX4 flavour (``PWM_MAIN_FUNCn``): ``MAV_CMD_DO_SET_ACTUATOR`` p1..p6 set actuator-set slots 1..6
(p7 must be 0), normalised -1..1, NaN = leave; they reach outputs whose function is 300 + slot
("Peripheral via Actuator Set"). DO_SET_SERVO and RC override are not honoured there.

Both: outputs are live only while armed (disarmed -> trim); if an output is not refreshed by any
actuator message for ``SIM_CMD_TMO`` it goes to trim and one STATUSTEXT says so.
PWM -> normalised: (pwm - trim) / (max - trim) above trim, (pwm - trim) / (trim - min) below, clipped
to [-1, 1]; no pulse (0) is neutral.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from params.values import ParamValues

__all__ = [
    "ChannelConfig",
    "OutputConfig",
    "Outputs",
    "ServoResult",
    "output_config",
]

_PASS_THROUGH_FUNCTIONS = frozenset({0, 1, *range(51, 67)})
_PX4_SET_BASE = 300
_RC_CHANNELS = 18
_MODE_MANUAL = 0
_NO_OVERRIDES: list[int | None] = [None] * _RC_CHANNELS

# MAV_RESULT numbers (kept here so the module stays free of pymavlink)
_ACCEPTED = 0
_DENIED = 2
_UNSUPPORTED = 3
_FAILED = 4


@dataclass(frozen=True, slots=True)
class ChannelConfig:
    """One output: its function and PWM range (us)."""

    function: int
    min_us: int
    trim_us: int
    max_us: int

    def normalised(self, pwm_us: int) -> float:
        """The normalised command [-1, 1] of a pulse width; 0 (no pulse) is neutral."""
        if pwm_us <= 0:
            return 0.0
        if pwm_us >= self.trim_us:
            span = self.max_us - self.trim_us
            value = (pwm_us - self.trim_us) / span if span > 0 else 0.0
        else:
            span = self.trim_us - self.min_us
            value = (pwm_us - self.trim_us) / span if span > 0 else 0.0
        return -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)

    def pwm(self, normalised: float) -> int:
        """The pulse width of a normalised command."""
        if normalised >= 0.0:
            return round(self.trim_us + normalised * (self.max_us - self.trim_us))
        return round(self.trim_us + normalised * (self.trim_us - self.min_us))


@dataclass(frozen=True, slots=True)
class OutputConfig:
    """Everything the output rules read, built from the parameters (rebuilt after a PARAM_SET)."""

    is_px4: bool
    channels: tuple[ChannelConfig, ...]
    gcs_system_id: int
    override_timeout_s: float
    command_timeout_s: float
    left: int
    rudder: int
    right: int


@dataclass(frozen=True, slots=True)
class ServoResult:
    """Outcome of an actuator command: a MAV_RESULT and, where the real autopilot sends one, a text."""

    result: int
    text: str | None = None


def output_config(values: ParamValues, is_px4: bool) -> OutputConfig:
    """Build the output rules from a parameter set (autopilot table + SIM_ table)."""
    channels: list[ChannelConfig] = []
    if is_px4:
        n = 1
        while f"PWM_MAIN_FUNC{n}" in values:
            channels.append(
                ChannelConfig(
                    int(values[f"PWM_MAIN_FUNC{n}"]),
                    int(values[f"PWM_MAIN_MIN{n}"]),
                    int(values[f"PWM_MAIN_DIS{n}"]),
                    int(values[f"PWM_MAIN_MAX{n}"]),
                )
            )
            n += 1
        gcs = 255
        override = 0.0
    else:
        n = 1
        while f"SERVO{n}_FUNCTION" in values:
            channels.append(
                ChannelConfig(
                    int(values[f"SERVO{n}_FUNCTION"]),
                    int(values[f"SERVO{n}_MIN"]),
                    int(values[f"SERVO{n}_TRIM"]),
                    int(values[f"SERVO{n}_MAX"]),
                )
            )
            n += 1
        gcs = int(values["SYSID_MYGCS"])
        override = float(values["RC_OVERRIDE_TIME"])
    return OutputConfig(
        is_px4=is_px4,
        channels=tuple(channels),
        gcs_system_id=gcs,
        override_timeout_s=override,
        command_timeout_s=float(values["SIM_CMD_TMO"]),
        left=int(values["SIM_OUT_LEFT"]),
        rudder=int(values["SIM_OUT_RUDDER"]),
        right=int(values["SIM_OUT_RIGHT"]),
    )


class Outputs:
    """The output stage: commands in, PWM per output and normalised actuator commands out.

    Parameters
    ----------
    config
        The rules (see :func:`output_config`); replace with :meth:`configure`.
    """

    def __init__(self, config: OutputConfig) -> None:
        self._config = config
        count = len(config.channels)
        self._direct_us: list[int | None] = [None] * count  # DO_SET_SERVO / DO_SET_ACTUATOR, per output
        self._direct_at_s: list[float] = [-math.inf] * count
        self._override_us: list[int | None] = [None] * _RC_CHANNELS  # per RC channel
        self._override_at_s: list[float] = [-math.inf] * _RC_CHANNELS
        self._live: list[bool] = [False] * count  # output was driven by a command at the last update
        self.pwm_us: list[int] = [c.trim_us for c in config.channels]
        self._refreshed: set[int] = set()
        self._wired = frozenset((config.left, config.rudder, config.right))
        self.overrides_ignored = 0

    @property
    def config(self) -> OutputConfig:
        """The rules in force."""
        return self._config

    def configure(self, config: OutputConfig) -> None:
        """Swap in new rules (after a PARAM_SET); commanded values are kept."""
        if len(config.channels) != len(self._config.channels):
            msg = "Outputs.configure: the number of outputs cannot change"
            raise ValueError(msg)
        self._config = config
        self._wired = frozenset((config.left, config.rudder, config.right))

    # --- commands ---------------------------------------------------------------------------

    def set_servo(self, output: int, pwm_us: float, now_s: float) -> ServoResult:
        """MAV_CMD_DO_SET_SERVO (ArduPilot): p1 output number, p2 PWM."""
        if self._config.is_px4:
            return ServoResult(_UNSUPPORTED)
        if not (1 <= output <= len(self._config.channels)) or not math.isfinite(pwm_us):
            return ServoResult(_FAILED)
        channel = self._config.channels[output - 1]
        if channel.function not in _PASS_THROUGH_FUNCTIONS:
            return ServoResult(_FAILED, f"ServoRelayEvent: Channel {output} is already in use")
        self._direct_us[output - 1] = max(channel.min_us, min(channel.max_us, round(pwm_us)))
        self._direct_at_s[output - 1] = now_s
        self._refreshed.add(output)
        return ServoResult(_ACCEPTED)

    def set_actuator(self, values: Sequence[float], index: float, now_s: float) -> ServoResult:
        """MAV_CMD_DO_SET_ACTUATOR (PX4): p1..p6 normalised slot values (NaN = leave), p7 set index."""
        if not self._config.is_px4:
            return ServoResult(_UNSUPPORTED)
        if not math.isfinite(index) or int(index) != 0:
            return ServoResult(_DENIED)
        for slot, value in enumerate(values[:6], start=1):
            if not math.isfinite(value):
                continue
            clipped = -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)
            for number, channel in enumerate(self._config.channels, start=1):
                if channel.function == _PX4_SET_BASE + slot:
                    self._direct_us[number - 1] = channel.pwm(clipped)
                    self._direct_at_s[number - 1] = now_s
                    self._refreshed.add(number)
        return ServoResult(_ACCEPTED)

    def rc_override(self, system_id: int, channels_us: Sequence[int], now_s: float) -> bool:
        """RC_CHANNELS_OVERRIDE (ArduPilot); ``False`` if ignored (wrong sysid, overrides off, PX4)."""
        config = self._config
        if config.is_px4 or system_id != config.gcs_system_id or config.override_timeout_s == 0.0:
            self.overrides_ignored += 1
            return False
        for k, value in enumerate(channels_us[:_RC_CHANNELS]):
            if k < 8:
                if value == 65535:
                    continue
                if value == 0:
                    self._override_us[k] = None
                    continue
            else:
                if value in (0, 65535):
                    continue
                if value == 65534:
                    self._override_us[k] = None
                    continue
            self._override_us[k] = int(value)
            self._override_at_s[k] = now_s
            for number, channel in enumerate(config.channels, start=1):
                if _rc_source(channel.function, number) == k + 1:
                    self._refreshed.add(number)
        return True

    # --- the output stage --------------------------------------------------------------------

    def update(self, now_s: float, armed: bool, mode: int) -> str | None:
        """Recompute every output's PWM; returns a STATUSTEXT when commands timed out."""
        config = self._config
        timeout = config.command_timeout_s
        timed_out = False
        overrides = self._active_overrides(now_s)
        for i, channel in enumerate(config.channels):
            number = i + 1
            value: int | None = None
            at_s = -math.inf
            function = channel.function
            if function in _PASS_THROUGH_FUNCTIONS or function > _PX4_SET_BASE:
                value, at_s = self._direct_us[i], self._direct_at_s[i]
                source = _rc_source(function, number) if not config.is_px4 else 0
                if source and overrides[source - 1] is not None and self._override_at_s[source - 1] >= at_s:
                    value, at_s = overrides[source - 1], self._override_at_s[source - 1]
            elif mode == _MODE_MANUAL:
                value, at_s = self._mixer(channel, overrides)
            if value is not None and now_s - at_s > timeout:
                if self._live[i]:
                    timed_out = True
                self._direct_us[i] = None
                value = None
            live = value is not None and armed
            self._live[i] = live
            if live:
                self.pwm_us[i] = int(value)  # type: ignore[arg-type]
            else:
                self.pwm_us[i] = 0 if function == 0 and not config.is_px4 else channel.trim_us
        if timed_out:
            return f"Actuator commands lost {timeout:g}s: outputs neutral"
        return None

    def _active_overrides(self, now_s: float) -> list[int | None]:
        if self._override_us == _NO_OVERRIDES:
            return self._override_us  # the common case (no RC override at all): nothing to expire
        limit = self._config.override_timeout_s
        if limit < 0:
            return list(self._override_us)
        result: list[int | None] = []
        for k, value in enumerate(self._override_us):
            if value is not None and now_s - self._override_at_s[k] > limit:
                self._override_us[k] = None
                result.append(None)
            else:
                result.append(value)
        return result

    def _mixer(self, channel: ChannelConfig, overrides: list[int | None]) -> tuple[int | None, float]:
        steering_us, throttle_us = overrides[0], overrides[2]
        if steering_us is None and throttle_us is None:
            return None, -math.inf
        at_s = max(self._override_at_s[0], self._override_at_s[2])
        reference = self._config.channels[0]
        steering = reference.normalised(steering_us) if steering_us is not None else 0.0
        throttle = reference.normalised(throttle_us) if throttle_us is not None else 0.0
        function = channel.function
        if function == 26:
            demand = steering
        elif function == 70:
            demand = throttle
        elif function == 73:
            demand = throttle + steering
        elif function == 74:
            demand = throttle - steering
        else:
            return None, -math.inf
        demand = -1.0 if demand < -1.0 else (1.0 if demand > 1.0 else demand)
        return channel.pwm(demand), at_s

    # --- reading ------------------------------------------------------------------------------

    def normalised(self, output: int) -> float:
        """Normalised command of output ``output`` (1-based) as the actuator wired to it sees it."""
        if not 1 <= output <= len(self._config.channels):
            return 0.0
        return self._config.channels[output - 1].normalised(self.pwm_us[output - 1])

    def actuators(self) -> tuple[float, float, float]:
        """(left thruster, right thruster, rudder), normalised, per the SIM_OUT_ wiring."""
        config = self._config
        return self.normalised(config.left), self.normalised(config.right), self.normalised(config.rudder)

    def wired_refreshed(self) -> bool:
        """Whether every wired output has been refreshed by an actuator message since :meth:`clear_refreshed`."""
        return self._wired <= self._refreshed

    def clear_refreshed(self) -> None:
        """Start a new lockstep frame."""
        self._refreshed.clear()

    def any_live(self) -> bool:
        """Whether any output is being driven by a command."""
        return any(self._live)


def _rc_source(function: int, number: int) -> int:
    """The RC channel (1-based) that drives an output, or 0."""
    if function == 1:
        return number
    if 51 <= function <= 66:
        return function - 50
    return 0
