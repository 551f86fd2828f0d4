"""What the simulated flight controller's outputs do when the commander goes silent, per output profile.

Each test cites the autopilot source it follows. The point (issue 10): the simulator must never be kinder
than the real flight controller; where ArduPilot or PX4 leave a thruster running, so does the simulator.
"""

from __future__ import annotations

import math
import struct

import pytest

from mavlink_sim.codec import mavlink
from mavlink_sim.modes import Mode
from tests.sim.helpers import Bench, ack_result, of_type, texts

M = mavlink
_IGNORE = [65535] * 8 + [0] * 10


def _armed(px4: bool = False, **params: float) -> Bench:
    bench = Bench(px4=px4, params=params or None)
    bench.advance(1.0)
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    return bench


def _override(bench: Bench, **channels: int) -> None:
    chans = list(_IGNORE)
    for name, value in channels.items():
        chans[int(name.removeprefix("ch")) - 1] = value
    bench.send(M.MAVLink_rc_channels_override_message(1, 1, *chans))


# --- DO_SET_SERVO (ArduPilot) ------------------------------------------------------------------------


def test_do_set_servo_never_times_out_on_ardupilot():
    """A DO_SET_SERVO PWM holds for a minute of silence, with no STATUSTEXT.

    ArduPilot/ardupilot: libraries/AP_ServoRelayEvents/AP_ServoRelayEvents.cpp ``do_set_servo`` calls
    ``set_output_pwm`` and ``ignore_small_rcin_changes``; nothing resets the value
    (libraries/SRV_Channel/SRV_Channel_aux.cpp ``SRV_Channel::output_ch`` writes ``output_pwm`` each loop).
    """
    bench = _armed()
    for output in (1, 2, 3):
        assert ack_result(bench.command(M.MAV_CMD_DO_SET_SERVO, output, 1800), M.MAV_CMD_DO_SET_SERVO) == 0
    got = bench.advance(60.0, step=0.05)
    assert bench.ap.outputs.pwm_us[:3] == [1800, 1800, 1800]
    assert bench.ap.outputs.actuators() == pytest.approx((0.75, 0.75, 0.75))
    assert not [t for t in texts(got) if "neutral" in t]
    servo = of_type(got, "SERVO_OUTPUT_RAW")[-1]
    assert (servo.servo1_raw, servo.servo2_raw, servo.servo3_raw) == (1800, 1800, 1800)


def test_do_set_servo_holds_disarmed_and_in_every_mode():
    """Pass-through and disabled outputs ignore arming and mode: disarm, HOLD, RTL leave the thrust on.

    ArduPilot/ardupilot: libraries/SRV_Channel/SRV_Channel_aux.cpp ``SRV_Channel::output_ch`` (no arming
    or mode check for k_manual / k_rcin / k_none); Rover/mode_hold.cpp ``ModeHold::update`` only sets the
    motor library's throttle and steering (functions 26/70/73/74), never a pass-through output.
    """
    bench = Bench(params={"SERVO4_FUNCTION": 0})
    bench.command(M.MAV_CMD_DO_SET_SERVO, 1, 1900)  # disarmed: accepted and driven
    bench.command(M.MAV_CMD_DO_SET_SERVO, 4, 1234)  # a disabled output
    bench.advance(0.2)
    assert bench.ap.outputs.pwm_us[0] == 1900
    assert bench.ap.outputs.pwm_us[3] == 1234
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    for mode in (Mode.HOLD, Mode.LOITER, Mode.RTL, Mode.MANUAL):
        assert ack_result(bench.command(M.MAV_CMD_DO_SET_MODE, 1, mode), M.MAV_CMD_DO_SET_MODE) == 0
        bench.advance(0.2)
        assert bench.ap.outputs.pwm_us[0] == 1900, mode
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    bench.advance(0.2)
    assert bench.ap.outputs.pwm_us[0] == 1900
    assert bench.ap.outputs.actuators()[0] == pytest.approx(1.0)


def test_do_set_servo_is_not_clamped_and_refused_on_motor_functions():
    """The PWM goes out as sent; thruster and rudder functions refuse with ArduPilot's text.

    ArduPilot/ardupilot: AP_ServoRelayEvents.cpp ``do_set_servo`` (function whitelist, "ServoRelayEvent:
    Channel %d is already in use"); SRV_Channel.cpp ``set_output_pwm`` stores the value unclamped.
    """
    bench = _armed(SERVO3_FUNCTION=74)
    bench.command(M.MAV_CMD_DO_SET_SERVO, 1, 2100)
    assert bench.ap.outputs.pwm_us[0] == 2100
    assert bench.ap.outputs.actuators()[0] == 1.0  # the ESC saturates
    got = bench.command(M.MAV_CMD_DO_SET_SERVO, 3, 1900)
    assert ack_result(got, M.MAV_CMD_DO_SET_SERVO) == M.MAV_RESULT_FAILED
    assert texts(got) == ["ServoRelayEvent: Channel 3 is already in use"]
    assert bench.ap.outputs.pwm_us[2] == 1500  # motor function, MANUAL without RC input: trim


def test_do_set_servo_on_pass_through_yields_to_a_moving_rc_input():
    """On RCPassThru the servo value holds until the RC input moves by more than the dead zone.

    ArduPilot/ardupilot: SRV_Channel_aux.cpp ``output_ch`` (``ign_small_rcin_changes``: the RC input wins
    again once ``abs(radio_in - previous_radio_in) > dead_zone``); Rover/radio.cpp ``init_rc_in`` (dead
    zone 30 on the steering and throttle channels).
    """
    bench = _armed()
    _override(bench, ch1=1600, ch2=1600)
    assert bench.ap.outputs.pwm_us[:2] == [1600, 1600]
    bench.command(M.MAV_CMD_DO_SET_SERVO, 1, 1800)
    bench.command(M.MAV_CMD_DO_SET_SERVO, 2, 1800)
    _override(bench, ch1=1620, ch2=1601)  # ch1 within its 30 us dead zone; ch2 has none
    assert bench.ap.outputs.pwm_us[:2] == [1800, 1601]
    _override(bench, ch1=1640)  # 40 us from where the servo command found it
    assert bench.ap.outputs.pwm_us[0] == 1640


# --- RC_CHANNELS_OVERRIDE (ArduPilot) ------------------------------------------------------------------


def test_rc_override_gate_and_field_rules():
    """Only SYSID_MYGCS overrides; 65535 ignores a field, 0 releases channels 1-8, 65534 channels 9-18.

    ArduPilot/ardupilot: libraries/GCS_MAVLink/GCS_Common.cpp ``handle_rc_channels_override``.
    """
    bench = _armed(SERVO4_FUNCTION=59)  # output 4 from RC channel 9
    chans = list(_IGNORE)
    chans[0], chans[2], chans[8] = 1700, 1300, 1650
    bench.send(M.MAVLink_rc_channels_override_message(1, 1, *chans), system_id=1, component_id=191)
    assert bench.ap.outputs.pwm_us[:4] == [0, 0, 0, 0]  # not the GCS: ignored, no input yet (no pulse)
    assert bench.ap.outputs.overrides_ignored == 1
    bench.send(M.MAVLink_rc_channels_override_message(1, 1, *chans))
    assert bench.ap.outputs.pwm_us[:4] == [1700, 0, 1300, 1650]
    assert bench.ap.outputs.actuators() == pytest.approx((0.5, -0.5, 0.0))


def test_rc_override_expiry_without_receiver_keeps_the_last_value():
    """No RC receiver: an expired or released override leaves the pass-through output where it was.

    ArduPilot/ardupilot: libraries/RC_Channel/RC_Channel.cpp ``RC_Channel::update`` (the receiver is read
    only ``if rc().has_had_rc_receiver()``, else ``radio_in`` is left alone) and ``has_override`` (false
    after RC_OVERRIDE_TIME or for a value of 0); RC_Channels.cpp ``read_input``. So on a boat without an RC
    receiver the thrusters keep the last override when the companion goes silent.
    """
    bench = _armed(RC_OVERRIDE_TIME=0.5)
    _override(bench, ch1=1700, ch3=1300)
    got = bench.advance(10.0, step=0.05)
    assert bench.ap.outputs.pwm_us[:3] == [1700, 0, 1300]
    assert not [t for t in texts(got) if "neutral" in t]
    _override(bench, ch1=0, ch3=0)  # a release changes nothing either
    bench.advance(1.0, step=0.05)
    assert bench.ap.outputs.pwm_us[:3] == [1700, 0, 1300]


def test_rc_override_expiry_with_receiver_returns_to_the_sticks():
    """With a receiver (sticks at trim): the output follows the override for RC_OVERRIDE_TIME, then the sticks.

    ArduPilot/ardupilot: RC_Channel.cpp ``has_override`` (``millis() - last_override_time <
    override_timeout_ms``) and ``update`` (the receiver's value once the override is gone); 65535 on
    channels 1-8 neither sets nor refreshes (GCS_Common.cpp ``handle_rc_channels_override``).
    """
    bench = _armed(RC_OVERRIDE_TIME=0.5, SIM_RC_RX=1)
    assert bench.ap.outputs.pwm_us[:3] == [1500, 1500, 1500]
    _override(bench, ch1=1700, ch3=1300)
    bench.advance(0.3)
    _override(bench)  # all 65535: no refresh
    bench.advance(0.15)
    assert bench.ap.outputs.pwm_us[:3] == [1700, 1500, 1300]
    bench.advance(0.15)
    assert bench.ap.outputs.pwm_us[:3] == [1500, 1500, 1500]
    _override(bench, ch1=1700)
    _override(bench, ch1=0)  # release: back to the receiver at once
    assert bench.ap.outputs.pwm_us[0] == 1500


def test_rc_override_never_expires_at_minus_one_and_is_off_at_zero():
    """RC_OVERRIDE_TIME -1: overrides never expire; 0: overrides are disabled.

    ArduPilot/ardupilot: RC_Channel.cpp ``has_override`` / RC_Channels_VarInfo.h (RC_OVERRIDE_TIME).
    """
    bench = _armed(RC_OVERRIDE_TIME=-1.0, SIM_RC_RX=1)
    _override(bench, ch1=1800)
    bench.advance(30.0, step=0.1)
    assert bench.ap.outputs.pwm_us[0] == 1800
    bench = _armed(RC_OVERRIDE_TIME=0.0, SIM_RC_RX=1)
    _override(bench, ch1=1800)
    assert bench.ap.outputs.pwm_us[0] == 1500


# --- DO_SET_ACTUATOR (PX4) -----------------------------------------------------------------------------


def test_px4_actuator_set_never_times_out_and_nan_disarms_a_slot():
    """PX4 latches all six slots of set 0 (NaN included) and never times them out; disarmed = PWM_MAIN_DIS.

    PX4/PX4-Autopilot: src/lib/mixer_module/functions/FunctionActuatorSet.hpp ``update`` copies
    param1..param6 into ``_data`` when ``(int)(param7 + 0.5) == 0``; a NaN output is the disarmed value
    (mixer_module ``output_limit_calc``).
    """
    bench = _armed(px4=True)
    got = bench.command(M.MAV_CMD_DO_SET_ACTUATOR, 0.5, 0.25, -1.0, math.nan, math.nan, math.nan, 0)
    assert ack_result(got, M.MAV_CMD_DO_SET_ACTUATOR) == M.MAV_RESULT_ACCEPTED
    bench.advance(60.0, step=0.05)
    left, right, rudder = bench.ap.outputs.actuators()
    assert (left, rudder, right) == pytest.approx((0.5, 0.25, -1.0), abs=0.003)
    bench.command(M.MAV_CMD_DO_SET_ACTUATOR, math.nan, 0.25, -1.0, math.nan, math.nan, math.nan, 0)
    assert bench.ap.outputs.pwm_us[0] == 1500  # NaN: that output is disarmed, not left alone
    bench.command(M.MAV_CMD_DO_SET_ACTUATOR, 0.5, 0.25, -1.0, math.nan, math.nan, math.nan, 0)
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert bench.ap.outputs.pwm_us[:3] == [1500, 1500, 1500]
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_ACTUATOR, 0, 0, 0, 0, 0, 0, 1), M.MAV_CMD_DO_SET_ACTUATOR) == 2
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_SERVO, 1, 1900), M.MAV_CMD_DO_SET_SERVO) == 3
    got = bench.send(M.MAVLink_param_request_read_message(1, 1, b"PWM_MAIN_FUNC1", -1))
    (value,) = of_type(got, "PARAM_VALUE")
    assert struct.unpack("<i", struct.pack("<f", value.param_value))[0] == 301  # PX4 params travel byte-wise


# --- the optional time-out -----------------------------------------------------------------------------


def test_sim_cmd_tmo_is_an_explicit_option_off_by_default():
    """SIM_CMD_TMO (not an autopilot behaviour) is 0 = off; set, it neutralises silent outputs once."""
    assert Bench().ap.outputs.config.command_timeout_s == 0.0
    bench = _armed(SIM_CMD_TMO=1.0)
    bench.command(M.MAV_CMD_DO_SET_SERVO, 1, 1900)
    bench.command(M.MAV_CMD_DO_SET_SERVO, 3, 1900)
    got = bench.advance(0.9)
    assert bench.ap.outputs.pwm_us[0] == 1900
    assert not texts(got)
    got = bench.advance(0.3)
    assert bench.ap.outputs.pwm_us[:3] == [1500, 0, 1500]
    assert [t for t in texts(got) if "neutral" in t] == ["SIM_CMD_TMO: outputs neutral after 1s"]
    assert bench.ap.outputs.actuators() == (0.0, 0.0, 0.0)


# --- HOLD and the other autopilot modes ---------------------------------------------------------------


def test_hold_stops_the_mixer_outputs_but_not_pass_through():
    """HOLD: throttle 0 and steering centred on the motor functions; RCPassThru keeps following its input.

    ArduPilot/ardupilot: Rover/mode_hold.cpp ``ModeHold::update`` (``g2.motors.set_throttle(0)``,
    ``set_steering(0)``) acts on AP_MotorsUGV's functions (73/74 throttle left/right, 26 steering) only;
    SRV_Channel_aux.cpp ``output_ch`` passes RC input through on function 1 in every mode.
    """
    bench = _armed(SERVO1_FUNCTION=73, SERVO2_FUNCTION=26, SERVO3_FUNCTION=74, SERVO4_FUNCTION=1)
    _override(bench, ch1=1700, ch3=1800, ch4=1650)
    bench.advance(0.1)
    assert bench.ap.outputs.pwm_us[:4] == [1900, 1700, 1600, 1650]  # MANUAL: the pilot's mix (0.75 +- 0.5)
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.HOLD)
    _override(bench, ch1=1700, ch3=1800, ch4=1650)
    bench.advance(0.1)
    assert bench.ap.outputs.pwm_us[:4] == [1500, 1500, 1500, 1650]
    for mode in (Mode.LOITER, Mode.RTL):  # the simulator does not steer: its own motor outputs stay at trim
        bench.command(M.MAV_CMD_DO_SET_MODE, 1, mode)
        bench.advance(0.1)
        assert bench.ap.outputs.pwm_us[3] == 1650, mode
