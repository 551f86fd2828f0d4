"""Servo outputs of the simulated flight controller, under the rules a real one applies.

Pure state, no I/O: the autopilot feeds it decoded actuator messages with the simulated time and
reads back the PWM of every output and the normalised command of each physical actuator.

ArduPilot flavour (``SERVOn_FUNCTION``), as ``SRV_Channel::output_ch`` (SRV_Channel_aux.cpp),
``AP_ServoRelayEvents::do_set_servo`` and ``RC_Channel::update`` / ``RC_Channels::read_input`` do it:

* ``MAV_CMD_DO_SET_SERVO`` (p1 output, p2 PWM) only on outputs whose function is 0 (disabled),
  1 (RCPassThru) or 51-66 (RCIN1-16); any other function -> ``MAV_RESULT_FAILED`` and the STATUSTEXT
  ``ServoRelayEvent: Channel N is already in use``. The PWM is written as sent (no clamping to
  SERVOn_MIN/MAX) and **never times out**: on a disabled output it holds until the next command; on a
  pass-through output it holds until that output's RC input moves by more than the channel's dead zone
  (``ignore_small_rcin_changes``; 30 us on the steering and throttle channels 1 and 3, 0 elsewhere, as
  Rover's ``init_rc_in`` sets them), then the RC input wins again.
* A pass-through output (function 1 from RC channel n = output n, 50 + n from RC channel n) follows its
  RC input ``radio_in``. ``RC_CHANNELS_OVERRIDE`` is honoured only from system id ``SYSID_MYGCS``;
  channels 1-8: 65535 = ignore (does not refresh), 0 = release; channels 9-18: 0 / 65535 = ignore,
  65534 = release. An override stops counting after ``RC_OVERRIDE_TIME`` (0 disables overrides, -1 never
  expires). What the input is then depends on the receiver (``SIM_RC_RX``): with one, the receiver's
  value (here every stick at trim, 1500 us); **without one the input keeps the last override value**,
  because ``RC_Channel::update`` only reads a receiver that has been seen, so a released or expired
  override leaves the thruster where it was. Before any input the output is 0 (no pulse) without a
  receiver.
* Pass-through and disabled outputs do not look at arming or mode (``output_ch`` has no such check):
  they are driven disarmed, in HOLD, LOITER, RTL and every other mode alike.
* Functions 26 (steering), 70 (throttle), 73/74 (throttle left/right) are the autopilot's own mixer: in
  MANUAL, armed, it mixes RC 1 (steering) and RC 3 (throttle) as a pilot would drive; in HOLD it stops
  the motors and centres the steering (``ModeHold::update``); disarmed, trim. The simulator does not
  steer, so in the other modes these outputs stay at trim too.

PX4 flavour (``PWM_MAIN_FUNCn``), as ``FunctionActuatorSet`` (src/lib/mixer_module/functions) does it:
``MAV_CMD_DO_SET_ACTUATOR`` with p7 = 0 latches p1..p6 into actuator-set slots 1..6 (all six, a NaN
included: a NaN slot makes its output disarmed); they reach outputs whose function is 300 + slot
("Peripheral via Actuator Set"). The values never time out. Disarmed, or with a NaN slot, an output is at
its disarmed value ``PWM_MAIN_DISn``. DO_SET_SERVO and RC override are not honoured there.

A script's ``SRV_Channels:set_output_pwm_chan_timeout(chan, pwm, timeout_ms)`` (ArduPilot,
:mod:`mavlink_sim.scripting`), as ``SRV_Channels::set_output_pwm_chan_timeout`` and ``calc_pwm`` do it:
the PWM is written at once (forced) and the output is *overridden* for ``timeout_ms`` rounded up to whole
main-loop periods (Rover's 50 Hz, ``SCHEDULER_DEFAULT_LOOP_RATE``; 0 clears the override after the forced
write). While overridden, a DO_SET_SERVO is accepted but does not change the PWM
(``SRV_Channel::set_output_pwm`` writes only ``if (!override_active || force)``), and the mixer's
functions (26, 70, 73, 74) keep the script's PWM (``calc_pwm`` leaves an override alone; afterwards they
follow the mixer again). ``output_ch`` does not look at the override: a pass-through output still takes
its RC input whenever it would anyway (no DO_SET_SERVO pending, or the input moved by more than the dead
zone). When the override ends, a disabled or pass-through output keeps the script's PWM until it is
commanded again. A script's ``RC_Channel:set_override(pwm)`` is an RC override like RC_CHANNELS_OVERRIDE's
(``RC_Channel::set_override``, no SYSID_MYGCS check, RC_OVERRIDE_TIME expiry).

``SIM_CMD_TMO`` > 0 (a test option, off by default: neither autopilot has such a time-out) makes an
output that no actuator message touched for that long go neutral, with one STATUSTEXT.
PWM -> normalised: (pwm - trim) / (max - trim) above trim, (pwm - trim) / (trim - min) below, clipped
to [-1, 1]; no pulse (0) is neutral.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from params.values import ParamValues

__all__ = [
    "RC_INPUT_CHANNELS",
    "ChannelConfig",
    "OutputConfig",
    "Outputs",
    "ServoResult",
    "output_config",
]

_PASS_THROUGH_FUNCTIONS = frozenset({0, 1, *range(51, 67)})
_PX4_SET_BASE = 300
_PX4_SLOTS = 6
_RC_TRIM_US = 1500
_RC_CHANNELS = 18
#: RC inputs ArduPilot keeps (``NUM_RC_CHANNELS``): overrides of 17-18 are dropped by ``set_override``, and
#: ``RC_Channels::get_radio_in`` reads these, zeroing the rest. The simulated receiver has as many channels.
RC_INPUT_CHANNELS = 16
_MODE_MANUAL = 0
_LOOP_PERIOD_S = 0.02  # Rover's main loop: SCHEDULER_DEFAULT_LOOP_RATE 50 Hz (AP_Scheduler.cpp)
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
    rc_receiver: bool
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
        rc_receiver=int(values["SIM_RC_RX"]) != 0,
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
        # ArduPilot: SRV_Channel::output_pwm, ign_small_rcin_changes, previous_radio_in per output
        self._servo_us: list[int | None] = [None] * count
        self._ignore_small: list[bool] = [False] * count
        self._previous_in: list[int] = [0] * count
        # ArduPilot: RC_Channel::override_value / last_override_time / radio_in per RC channel
        self._override_us: list[int | None] = [None] * _RC_CHANNELS
        self._override_at_s: list[float] = [-math.inf] * _RC_CHANNELS
        self._radio_in: list[int] = [_RC_TRIM_US if config.rc_receiver else 0] * _RC_CHANNELS
        # PX4: FunctionActuatorSet::_data
        self._slots: list[float] = [math.nan] * _PX4_SLOTS
        self._touched_at_s: list[float] = [-math.inf] * count  # last actuator message per output (SIM_CMD_TMO)
        self._timed_out: list[bool] = [False] * count
        # ArduPilot: SRV_Channels::override_counter (as the time it runs out) and the overriding PWM
        self._script_until_s: list[float] = [-math.inf] * count
        self._script_us: list[int] = [0] * count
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
        """MAV_CMD_DO_SET_SERVO (ArduPilot): p1 output number, p2 PWM, held until changed."""
        if self._config.is_px4:
            return ServoResult(_UNSUPPORTED)
        if not (1 <= output <= len(self._config.channels)) or not math.isfinite(pwm_us):
            return ServoResult(_FAILED)
        channel = self._config.channels[output - 1]
        if channel.function not in _PASS_THROUGH_FUNCTIONS:
            return ServoResult(_FAILED, f"ServoRelayEvent: Channel {output} is already in use")
        i = output - 1
        if now_s >= self._script_until_s[i]:  # set_output_pwm(pwm) does not overwrite an override
            self._servo_us[i] = max(0, min(65535, int(pwm_us)))  # the uint16 the command carries, unclamped
        self._ignore_small[i] = True
        self._touch(output, now_s)
        return ServoResult(_ACCEPTED)

    def set_actuator(self, values: Sequence[float], index: float, now_s: float) -> ServoResult:
        """MAV_CMD_DO_SET_ACTUATOR (PX4): p1..p6 latched into the slots of set p7 (only set 0 exists)."""
        if not self._config.is_px4:
            return ServoResult(_UNSUPPORTED)
        if not math.isfinite(index) or int(index + 0.5) != 0:
            return ServoResult(_DENIED)
        self._slots = [float(v) for v in values[:_PX4_SLOTS]]
        for number, channel in enumerate(self._config.channels, start=1):
            if _PX4_SET_BASE < channel.function <= _PX4_SET_BASE + _PX4_SLOTS:
                self._touch(number, now_s)
        return ServoResult(_ACCEPTED)

    def rc_override(self, system_id: int, channels_us: Sequence[int], now_s: float) -> bool:
        """RC_CHANNELS_OVERRIDE (ArduPilot); ``False`` if ignored (wrong sysid, overrides off, PX4)."""
        config = self._config
        if config.is_px4 or system_id != config.gcs_system_id or config.override_timeout_s == 0.0:
            self.overrides_ignored += 1
            return False
        for k, raw in enumerate(channels_us[:_RC_CHANNELS]):
            if k < 8:
                if raw == 65535:
                    continue
            elif raw in (0, 65535):
                continue
            value = 0 if k >= 8 and raw == 65534 else int(raw)
            # RC_Channel::set_override: 0 is a release (has_override() is then false)
            self._override_us[k] = value if value != 0 else None
            self._override_at_s[k] = now_s
            for number, channel in enumerate(config.channels, start=1):
                if _rc_source(channel.function, number) == k + 1:
                    self._touch(number, now_s)
        return True

    def script_override(self, index: int, pwm_us: int, timeout_ms: int, now_s: float) -> None:
        """A script's ``SRV_Channels:set_output_pwm_chan_timeout`` on 0-based output ``index`` (ArduPilot)."""
        if self._config.is_px4 or not 0 <= index < len(self._config.channels):
            return  # a channel without an output here: nothing to drive
        loops = math.ceil(max(0, timeout_ms) * 1e-3 / _LOOP_PERIOD_S - 1e-9)
        self._script_until_s[index] = now_s + loops * _LOOP_PERIOD_S
        self._script_us[index] = int(pwm_us)
        self._servo_us[index] = int(pwm_us)  # set_output_pwm(value, true): forced

    def script_rc_override(self, rc_channel: int, pwm_us: int, now_s: float) -> None:
        """A script's ``RC_Channel:set_override`` on RC channel ``rc_channel`` (1-based; ArduPilot).

        ``RC_Channel::set_override(value, millis())``: the same override as RC_CHANNELS_OVERRIDE's, without
        the SYSID_MYGCS check, with the same RC_OVERRIDE_TIME expiry (0: overrides off, nothing happens).
        """
        config = self._config
        if config.is_px4 or not 1 <= rc_channel <= _RC_CHANNELS or config.override_timeout_s == 0.0:
            return
        self._override_us[rc_channel - 1] = int(pwm_us) if pwm_us != 0 else None
        self._override_at_s[rc_channel - 1] = now_s

    def script_overridden(self, output: int, now_s: float) -> bool:
        """Whether output ``output`` (1-based) is under a script's override now."""
        return 1 <= output <= len(self._config.channels) and now_s < self._script_until_s[output - 1]

    def _touch(self, number: int, now_s: float) -> None:
        self._refreshed.add(number)
        self._touched_at_s[number - 1] = now_s

    # --- the output stage --------------------------------------------------------------------

    def update(self, now_s: float, armed: bool, mode: int) -> str | None:
        """Recompute every output's PWM; returns a STATUSTEXT when the SIM_CMD_TMO option timed one out."""
        config = self._config
        if config.is_px4:
            self._update_px4(armed)
        else:
            self._read_rc_inputs(now_s)
            for i, channel in enumerate(config.channels):
                self.pwm_us[i] = self._ardupilot_pwm(i, channel, armed, mode, now_s < self._script_until_s[i])
        return self._command_timeout(now_s)

    def _read_rc_inputs(self, now_s: float) -> None:
        """RC_Channel::update for every channel: an active override, else the receiver, else unchanged."""
        receiver = self._config.rc_receiver
        if not receiver and self._override_us == _NO_OVERRIDES:
            return  # nothing can change an input
        limit = self._config.override_timeout_s
        for k, value in enumerate(self._override_us):
            if value is not None and (limit < 0.0 or now_s - self._override_at_s[k] <= limit):
                self._radio_in[k] = value
            else:
                if value is not None:
                    self._override_us[k] = None  # expired: has_override() is false from now on
                if receiver:
                    self._radio_in[k] = _RC_TRIM_US

    def _ardupilot_pwm(self, i: int, channel: ChannelConfig, armed: bool, mode: int, overridden: bool) -> int:
        function = channel.function
        number = i + 1
        if function == 0:
            servo = self._servo_us[i]
            return 0 if servo is None else servo
        source = _rc_source(function, number)
        if source:
            radio_in = self._radio_in[source - 1]
            if not self._ignore_small[i]:
                self._servo_us[i] = radio_in
                self._previous_in[i] = radio_in
            elif abs(radio_in - self._previous_in[i]) > _dead_zone_us(source):
                self._servo_us[i] = radio_in
                self._ignore_small[i] = False
            servo = self._servo_us[i]
            return 0 if servo is None else servo
        if overridden:
            return self._script_us[i]  # calc_pwm: "don't overwrite a override"
        if armed and mode == _MODE_MANUAL:
            mixed = self._mixer(channel)
            if mixed is not None:
                return mixed
        return channel.trim_us  # HOLD: throttle 0, steering centred; disarmed; other modes (no steering)

    def _update_px4(self, armed: bool) -> None:
        for i, channel in enumerate(self._config.channels):
            function = channel.function
            value = math.nan
            if armed and _PX4_SET_BASE < function <= _PX4_SET_BASE + _PX4_SLOTS:
                value = self._slots[function - _PX4_SET_BASE - 1]
            if math.isfinite(value):
                self.pwm_us[i] = channel.pwm(-1.0 if value < -1.0 else (1.0 if value > 1.0 else value))
            else:
                self.pwm_us[i] = channel.trim_us  # PWM_MAIN_DISn

    def _command_timeout(self, now_s: float) -> str | None:
        """The SIM_CMD_TMO test option: outputs untouched for that long go neutral (off at 0)."""
        timeout = self._config.command_timeout_s
        if timeout <= 0.0:
            return None
        timed_out = False
        for i, channel in enumerate(self._config.channels):
            if now_s - self._touched_at_s[i] <= timeout:
                self._timed_out[i] = False
                continue
            if not math.isfinite(self._touched_at_s[i]):
                continue  # never commanded
            if not self._timed_out[i]:
                self._timed_out[i] = True
                timed_out = True
            self.pwm_us[i] = channel.trim_us
        if timed_out:
            return f"SIM_CMD_TMO: outputs neutral after {timeout:g}s"
        return None

    def _mixer(self, channel: ChannelConfig) -> int | None:
        overrides = self._override_us
        steering_us, throttle_us = overrides[0], overrides[2]
        if steering_us is None and throttle_us is None:
            return None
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
            return None
        demand = -1.0 if demand < -1.0 else (1.0 if demand > 1.0 else demand)
        return channel.pwm(demand)

    # --- reading ------------------------------------------------------------------------------

    def normalised(self, output: int) -> float:
        """Normalised command of output ``output`` (1-based) as the actuator wired to it sees it."""
        if not 1 <= output <= len(self._config.channels):
            return 0.0
        return self._config.channels[output - 1].normalised(self.pwm_us[output - 1])

    def rc_inputs(self, now_s: float) -> tuple[int, ...]:
        """``radio_in`` of RC channels 1..16 now: an override in force, else the receiver, else the last value.

        ArduPilot: ``RC_Channels::read_input`` runs every loop, so an override that expired is gone when the
        telemetry reads ``rc().get_radio_in`` (GCS_Common.cpp ``send_rc_channels``). PX4: the receiver's
        channels (overrides are not honoured there).
        """
        if not self._config.is_px4:
            self._read_rc_inputs(now_s)
        return tuple(self._radio_in[:RC_INPUT_CHANNELS])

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


def _dead_zone_us(rc_channel: int) -> int:
    """RCn_DZ as Rover sets it (``Rover::init_rc_in``): 30 on steering (1) and throttle (3), else 0."""
    return 30 if rc_channel in (1, 3) else 0


def _rc_source(function: int, number: int) -> int:
    """The RC channel (1-based) that drives an output, or 0."""
    if function == 1:
        return number
    if 51 <= function <= 66:
        return function - 50
    return 0
