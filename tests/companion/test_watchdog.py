"""The FC-side watchdog (companion/fc/nsb_watchdog.lua) under a real Lua 5.3, against the simulator's outputs.

The companion's core flies the small pond in OUT_PROFILE 0 (DO_SET_SERVO; 1, RC override, where said)
with no RC receiver (SIM_RC_RX 0), paired in memory with the simulated Rover
(:class:`tests.companion.pairing.Pair`), which runs the very script file a real flight controller runs
from APM/scripts (SCR_ENABLE 1, :mod:`mavlink_sim.scripting`). Then the companion dies (kill -9: nothing more from it).

* Without the watchdog the last thrust holds for good: ``AP_ServoRelayEvents::do_set_servo`` has no
  time-out (and an expired RC override leaves the last value without a receiver, ``RC_Channel::update``).
* With it, once no companion HEARTBEAT has arrived for NSBW_TIMEOUT (2 s), the thrusters and the rudder
  go to SERVOn_TRIM (``SRV_Channels::set_output_pwm_chan_timeout`` and, because ``SRV_Channel::output_ch``
  copies an RC pass-through output's input over any override, ``RC_Channel::set_override`` of its input;
  refreshed) and stay there; the FC says so once. The companion sends its heartbeat once a second, so
  the outputs go neutral between NSBW_TIMEOUT - 1 s and NSBW_TIMEOUT + 0.1 s (the script's period) after
  the kill.
* A restarted companion's heartbeat releases them and it drives again.
* A bad NSBW_ value is replaced by its default with one warning, never disabling the stop.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.fc import WATCHDOG_SCRIPT
from companion.paramserver import COMPONENT_SPECS
from params import ParamValues
from params.spec import ParamError
from tests.companion.pairing import GUIDED, Pair

TRIM = 1500
UPDATE_S = 0.1  # the script's period (UPDATE_MS)
LOOP_S = 0.02  # Rover's main loop: the override's time-out is counted in loops


def _pair(*, watchdog: bool = True, profile: int = 0, **sim: float) -> Pair:
    pair = Pair(
        params={"OUT_PROFILE": profile, "OUT_NOSTOP_OK": 1},
        sim_params={"SCR_ENABLE": 1, "SIM_RC_RX": 0, **sim},
        scripts=(WATCHDOG_SCRIPT,) if watchdog else (),
    )
    pair.start(GUIDED)
    assert pair.run(20.0, until=lambda: _driving(pair)), pair.texts()
    pair.run(2.0)
    assert _driving(pair), pair.servo_pwm()
    return pair


def _neutral(pair: Pair) -> bool:
    pwm = pair.servo_pwm()
    return all(abs(p - TRIM) <= 1 for p in pwm[:3])


def _driving(pair: Pair) -> bool:
    pwm = pair.servo_pwm()
    return any(p > 0 and abs(p - TRIM) > 30 for p in (pwm[0], pwm[2]))  # 0: no pulse yet


def _last_heartbeat_s(pair: Pair) -> float:
    return max(
        t
        for t, m in zip(pair.fc_received_at, pair.fc_received, strict=True)
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 191
    )


def _fc_texts(pair: Pair, since_s: float) -> list[str]:
    return [m.text for t, m in pair.fc_sent if t >= since_s and m.get_type() == "STATUSTEXT"]


def _beacon(pair: Pair) -> list[float]:
    return [m.value for _, m in pair.fc_sent if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "NSBW"]


def _set(pair: Pair, name: str, value: float) -> None:
    """PARAM_SET from the ground station, through the companion (as QGC sets it)."""
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32))
    pair.run(0.3)
    assert pair.autopilot.params.values[name] == value


def _kill_and_time_to_neutral(pair: Pair, limit_s: float = 15.0) -> tuple[float, float]:
    """Kill the companion; (s from the kill, s from its last heartbeat) until outputs 1-3 are at trim."""
    kill_s = pair.t
    last_hb_s = _last_heartbeat_s(pair)
    pair.kill_companion()
    assert pair.run(limit_s, until=lambda: _neutral(pair)), pair.servo_pwm()
    return pair.t - kill_s, pair.t - last_hb_s


@pytest.mark.parametrize("profile", [0, 1], ids=["do_set_servo", "rc_override"])
def test_without_the_watchdog_the_last_thrust_holds_when_the_companion_dies(profile: int) -> None:
    pair = _pair(watchdog=False, profile=profile)
    held = pair.servo_pwm()
    pair.kill_companion()
    pair.run(15.0)
    assert pair.servo_pwm() == held
    assert not _neutral(pair)


@pytest.mark.parametrize("profile", [0, 1], ids=["do_set_servo", "rc_override"])
def test_the_watchdog_stops_the_thrusters_within_its_timeout_and_keeps_them_stopped(profile: int) -> None:
    pair = _pair(profile=profile)
    assert set(_beacon(pair)) == {2.0}  # the FC announces the watchdog and its timeout
    kill_s = pair.t
    after_kill, after_heartbeat = _kill_and_time_to_neutral(pair)
    print(f"profile {profile}: trim {after_kill:.2f} s after the kill, {after_heartbeat:.2f} s after the heartbeat")
    assert 2.0 < after_heartbeat <= 2.0 + UPDATE_S + LOOP_S
    assert 1.0 <= after_kill <= 2.0 + UPDATE_S + LOOP_S
    assert _fc_texts(pair, kill_s) == ["NSBW: no companion 2.0s, outputs 1,2,3 neutral"]
    pair.run(20.0)
    assert _neutral(pair)  # the override is refreshed: it does not run out
    assert pair.autopilot.outputs.script_overridden(1, pair.fc_time)
    assert _fc_texts(pair, kill_s) == ["NSBW: no companion 2.0s, outputs 1,2,3 neutral"]  # told once


def test_a_restarted_companion_releases_the_outputs_and_drives_again() -> None:
    pair = _pair()
    _kill_and_time_to_neutral(pair)
    pair.run(5.0)
    restart_s = pair.t
    pair.restart_companion()
    assert pair.run(30.0, until=lambda: _driving(pair)), (pair.servo_pwm(), _fc_texts(pair, restart_s))
    assert "NSBW: companion back, outputs 1,2,3 released" in _fc_texts(pair, restart_s)
    assert not pair.autopilot.outputs.script_overridden(1, pair.fc_time)


def test_the_timeout_is_the_parameter_in_force() -> None:
    pair = _pair()
    _set(pair, "NSBW_TIMEOUT", 6.0)
    pair.run(1.5)
    assert _beacon(pair)[-1] == 6.0
    _, after_heartbeat = _kill_and_time_to_neutral(pair)
    assert 6.0 < after_heartbeat <= 6.0 + UPDATE_S + LOOP_S


def test_a_bad_timeout_is_replaced_by_the_default_with_one_warning() -> None:
    pair = _pair()
    since = pair.t
    _set(pair, "NSBW_TIMEOUT", -3.0)
    pair.run(2.0)
    assert _fc_texts(pair, since) == ["NSBW: NSBW_TIMEOUT=-3.0 bad, using 2.0"]
    assert _beacon(pair)[-1] == 2.0
    _, after_heartbeat = _kill_and_time_to_neutral(pair)
    assert 2.0 < after_heartbeat <= 2.0 + UPDATE_S + LOOP_S


def test_a_bad_mask_or_component_id_is_replaced_by_its_default() -> None:
    pair = _pair()
    since = pair.t
    _set(pair, "NSBW_MASK", 0.5)
    _set(pair, "NSBW_COMPID", 300.0)
    pair.run(1.0)
    texts = _fc_texts(pair, since)
    assert "NSBW: NSBW_COMPID=300.0 bad, using 191" in texts
    assert not _neutral(pair)  # still watching component 191: its heartbeat keeps arriving
    kill_s = pair.t
    _kill_and_time_to_neutral(pair)
    assert "NSBW: NSBW_MASK=0.5 bad, using 7" in _fc_texts(pair, kill_s)
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.running == ("APM/scripts/nsb_watchdog.lua",)


def test_a_disabled_watchdog_leaves_the_thrust_held_and_says_so_in_its_beacon() -> None:
    pair = _pair()
    _set(pair, "NSBW_ENABLE", 0.0)
    pair.run(1.5)
    assert _beacon(pair)[-1] == 0.0
    held = pair.servo_pwm()
    pair.kill_companion()
    pair.run(10.0)
    assert pair.servo_pwm() == held


def test_heartbeats_of_other_components_do_not_keep_the_watchdog_quiet() -> None:
    pair = _pair()
    other = mavlink.MAVLink(None, srcSystem=1, srcComponent=190)
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    heartbeat.pack(other)
    pair.kill_companion()
    start = pair.t
    while pair.t - start < 5.0:
        pair.autopilot.receive(heartbeat, pair.fc_time)  # a ground station's heartbeat on the FC's own system
        pair.run(0.5)
    assert _neutral(pair)


# --- OUT_FC_WDOG: the companion checks that the FC-side stop is there -------------------------------


def test_the_parameter_rules_count_the_watchdog_as_an_fc_side_stop_on_ardupilot_only() -> None:
    ParamValues(COMPONENT_SPECS, {"OUT_PROFILE": 0, "OUT_FC_WDOG": 1})  # no OUT_NOSTOP_OK needed
    ParamValues(COMPONENT_SPECS, {"OUT_PROFILE": 1, "OUT_FC_WDOG": 1})
    with pytest.raises(ParamError, match="OUT_NOSTOP_OK"):
        ParamValues(COMPONENT_SPECS, {"OUT_PROFILE": 0})
    with pytest.raises(ParamError, match="PX4 runs no Lua"):
        ParamValues(COMPONENT_SPECS, {"OUT_PROFILE": 2, "OUT_NOSTOP_OK": 1, "OUT_FC_WDOG": 1})


def _guarded(scripts: tuple[Path, ...], scr_enable: int = 1) -> Pair:
    pair = Pair(
        params={"OUT_PROFILE": 0, "OUT_FC_WDOG": 1},
        sim_params={"SCR_ENABLE": scr_enable, "SIM_RC_RX": 0},
        scripts=scripts,
    )
    pair.start(GUIDED)
    return pair


def test_with_out_fc_wdog_the_companion_does_not_drive_without_the_watchdog() -> None:
    pair = _guarded((WATCHDOG_SCRIPT,), scr_enable=0)  # the script is on the card, scripting is off
    assert not pair.run(20.0, until=lambda: _driving(pair))
    assert "FC watchdog not running: outputs neutral" in pair.texts()
    assert not pair.core.driving


def test_with_out_fc_wdog_the_companion_drives_while_the_beacon_arrives_and_stops_when_it_ends() -> None:
    pair = _guarded((WATCHDOG_SCRIPT,))
    assert pair.run(20.0, until=lambda: _driving(pair)), pair.texts()
    assert "FC watchdog running: stops after 2.0s" in pair.texts()
    mark = len(pair.gcs_received)
    _set(pair, "NSBW_ENABLE", 0.0)  # its beacon says 0: no FC-side stop any more
    assert pair.run(3.0, until=lambda: _neutral(pair))
    assert "FC watchdog not running: outputs neutral" in pair.texts(mark)
    pair.run(10.0)
    assert _neutral(pair)
    _set(pair, "NSBW_ENABLE", 1.0)
    assert pair.run(10.0, until=lambda: _driving(pair))


def test_with_out_fc_wdog_a_watchdog_script_that_dies_stops_the_companion(tmp_path: Path) -> None:
    """A script error ends the script on ArduPilot (lua_scripts::run_next_script): its beacon stops with it."""
    dying = tmp_path / "nsb_watchdog.lua"
    dying.write_text(
        """
local runs = 0
local function loop()
  runs = runs + 1
  if runs > 8 then error("out of memory") end
  gcs:send_named_float("NSBW", 2.0)
  return loop, 1000
end
return loop, 0
""",
        encoding="utf-8",
    )
    pair = _guarded((dying,))
    assert pair.run(8.0, until=lambda: _driving(pair)), pair.texts()
    mark = len(pair.gcs_received)
    assert pair.run(10.0, until=lambda: "FC watchdog not running: outputs neutral" in pair.texts(mark))
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.errors == ["APM/scripts/nsb_watchdog.lua:5: out of memory"]
    last_beacon_s = max(t for t, m in pair.fc_sent if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "NSBW")
    assert pair.t - last_beacon_s <= 3.0 + 0.1  # three beacons missed (+ the core's tick)
    pair.run(5.0)
    assert _neutral(pair)
    assert not pair.core.driving
