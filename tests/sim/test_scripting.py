"""The simulator's Lua scripting engine: a real Lua 5.3 (lupa) under ArduPilot's scheduling and error rules.

Each test writes a small script into a scripts folder and runs it in the real simulated autopilot
(sans-I/O, paired in memory with the companion's core: :class:`tests.companion.pairing.Pair`). The rules
are ArduPilot's, from ``libraries/AP_Scripting/lua_scripts.cpp`` (``load_script``, ``run_next_script``,
``hook``), ``lua_bindings.cpp`` (``lua_mavlink_init`` / ``receive_chan`` / ``register_rx_msgid``,
``lua_new_Parameter``) and ``AP_Scripting::handle_message``: a script's error stops that script with a
``Lua: ...`` CRITICAL text and never the simulator.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_sim.scripting import message_struct
from tests.companion.pairing import Pair


def _pair(tmp_path: Path, scripts: dict[str, str], **sim: float) -> Pair:
    paths = []
    for name, text in scripts.items():
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        paths.append(path)
    return Pair(sim_params={"SCR_ENABLE": 1, **sim}, scripts=tuple(paths))


def _texts(pair: Pair) -> list[tuple[int, str]]:
    return [(m.severity, m.text) for _, m in pair.fc_sent if m.get_type() == "STATUSTEXT"]


def _floats(pair: Pair, name: str) -> list[tuple[int, float]]:
    return [
        (m.time_boot_ms, m.value) for _, m in pair.fc_sent if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == name
    ]


def test_a_script_is_rescheduled_by_the_delay_it_returns(tmp_path: Path) -> None:
    """run_next_script: (function, delay) -> the function runs again delay ms after the start of this run."""
    pair = _pair(
        tmp_path,
        {
            "tick.lua": """
local n = 0
local function loop()
  n = n + 1
  gcs:send_named_float("RUNS", n)
  return loop, 250
end
return loop()
"""
        },
    )
    pair.run(1.2)
    runs = _floats(pair, "RUNS")
    assert [v for _, v in runs] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert [b - a for (a, _), (b, _) in itertools.pairwise(runs)] == [250, 250, 250, 250]
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.running == ("APM/scripts/tick.lua",)


def test_a_run_error_stops_that_script_with_a_critical_text_and_the_others_go_on(tmp_path: Path) -> None:
    pair = _pair(
        tmp_path,
        {
            "a_bad.lua": """
local n = 0
local function loop()
  n = n + 1
  if n == 3 then error("boom") end
  return loop, 100
end
return loop, 100
""",
            "b_good.lua": "local function loop() gcs:send_named_float('GOOD', 1) return loop, 500 end\n"
            "return loop, 0\n",
        },
    )
    pair.run(2.0)
    assert (mavlink.MAV_SEVERITY_CRITICAL, "Lua: APM/scripts/a_bad.lua:5: boom") in _texts(pair)
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.running == ("APM/scripts/b_good.lua",)
    assert len(_floats(pair, "GOOD")) >= 4  # the other script and the autopilot carry on
    assert pair.autopilot.telemetry.next_due_s > 1.9


def test_a_syntax_error_is_reported_and_the_file_skipped(tmp_path: Path) -> None:
    pair = _pair(tmp_path, {"broken.lua": "local function (\n"})
    pair.run(0.5)
    texts = _texts(pair)
    prefix = "Lua: Error: APM/scripts/broken.lua:1:"
    assert any(sev == mavlink.MAV_SEVERITY_CRITICAL and t.startswith(prefix) for sev, t in texts), texts
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.running == ()


def test_a_runaway_loop_is_stopped_by_the_instruction_hook(tmp_path: Path) -> None:
    """lua_scripts::hook: more than SCR_VM_I_COUNT instructions -> 'exceeded time limit', even through pcall."""
    pair = _pair(tmp_path, {"spin.lua": "pcall(function() while true do end end)\nwhile true do end\n"})
    pair.run(0.5)
    assert (mavlink.MAV_SEVERITY_CRITICAL, "Lua: APM/scripts/spin.lua exceeded time limit") in _texts(pair)
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.running == ()


def test_bad_return_values_end_the_script_as_ardupilot_reports_them(tmp_path: Path) -> None:
    pair = _pair(
        tmp_path,
        {
            "d.lua": "local function f() end\nreturn f, 'soon'\n",
            "f.lua": "return 5, 100\n",
            "n.lua": "return 1, 2, 3\n",
            "q.lua": "gcs:send_text(6, 'once')\n",
        },
    )
    pair.run(0.5)
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.errors == [
        "APM/scripts/d.lua did not return a delay (0x4)",
        "APM/scripts/f.lua did not return a function (0x3)",
        "APM/scripts/n.lua returned bad result count (3)",
    ]
    texts = [t for _, t in _texts(pair)]
    assert "Lua: APM/scripts/d.lua did not return a delay (0x4" in texts  # the STATUSTEXT's 50 characters
    assert texts.count("once") == 1  # nothing returned: ends quietly
    assert pair.autopilot.scripting.running == ()


def test_binding_arguments_are_checked_and_a_bad_one_ends_the_script(tmp_path: Path) -> None:
    pair = _pair(tmp_path, {"srv.lua": "SRV_Channels:set_output_pwm_chan_timeout(40, 1500, 100)\n"})
    pair.run(0.3)
    assert pair.autopilot.scripting is not None
    assert pair.autopilot.scripting.errors == [
        "APM/scripts/srv.lua:1: bad argument #1 to 'set_output_pwm_chan_timeout' (out of range)"
    ]
    assert pair.autopilot.scripting.running == ()


def test_texts_are_cut_to_the_50_characters_of_statustext(tmp_path: Path) -> None:
    pair = _pair(tmp_path, {"long.lua": "gcs:send_text(6, string.rep('x', 80))\n"})
    pair.run(0.3)
    assert (mavlink.MAV_SEVERITY_INFO, "x" * 50) in _texts(pair)


def test_millis_is_the_autopilot_clock_as_wrapping_uint32(tmp_path: Path) -> None:
    pair = _pair(
        tmp_path,
        {
            "clock.lua": """
local start = millis()
local function loop()
  local wrap = (uint32_t(0xFFFFFFFF) + 2):toint()
  local later = millis() > start
  gcs:send_named_float("CLK", (millis() - start):toint() + (later and 0.5 or 0) + wrap * 1e6)
  return loop, 1000
end
return loop, 1000
"""
        },
    )
    pair.run(2.5)
    assert [v for _, v in _floats(pair, "CLK")] == [1_001_000.5, 1_002_000.5]


def test_a_script_adds_parameters_a_ground_station_can_set(tmp_path: Path) -> None:
    pair = _pair(
        tmp_path,
        {
            "p.lua": """
assert(param:add_table(50, "TST_", 2))
assert(param:add_param(50, 1, "GAIN", 1.5))
local gain = Parameter("TST_GAIN")
local ok = pcall(Parameter, "TST_NONE")
local function loop()
  gcs:send_named_float("GAIN", gain:get())
  gcs:send_named_float("NONE", ok and 1 or 0)
  return loop, 500
end
return loop()
"""
        },
    )
    pair.run(0.2)
    assert pair.autopilot.params.values["TST_GAIN"] == 1.5
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 1, b"TST_GAIN", -4.0, mavlink.MAV_PARAM_TYPE_REAL32))
    pair.run(1.0)
    assert [v for _, v in _floats(pair, "GAIN")][-1] == -4.0  # any float: a script parameter has no range
    assert {v for _, v in _floats(pair, "NONE")} == {0.0}  # Parameter('unknown') raises "No parameter"
    listed = [m.param_id for m in pair.gcs_received if m.get_type() == "PARAM_VALUE"]
    assert "TST_GAIN" in listed


def test_receive_chan_hands_out_rover_4_5s_message_struct_of_registered_ids_only(tmp_path: Path) -> None:
    """AP_Scripting::handle_message queues only registered ids; receive_chan returns the 291-byte struct."""
    pair = _pair(
        tmp_path,
        {
            "rx.lua": """
mavlink:init(5, 1)
mavlink:register_rx_msgid(0)
local function loop()
  while true do
    local msg, chan, stamp = mavlink:receive_chan()
    if not msg then break end
    local sysid, compid, msgid = string.unpack("<BBI3", msg, 8)
    local mav_type = string.unpack("<B", msg, 13 + 4)
    gcs:send_named_float("RXLEN", #msg)
    gcs:send_named_float("RXFROM", sysid * 1000 + compid)
    gcs:send_named_float("RXTYPE", mav_type * 1000 + msgid)
    gcs:send_named_float("RXAGE", (millis() - stamp):toint())
  end
  return loop, 100
end
return loop, 100
"""
        },
    )
    pair.run(3.0)
    assert {v for _, v in _floats(pair, "RXLEN")} == {291.0}
    sources = {v for _, v in _floats(pair, "RXFROM")}
    assert 1191.0 in sources  # the companion's heartbeat (system 1, component 191)
    assert {v for _, v in _floats(pair, "RXTYPE")} <= {18000.0, 6000.0}  # HEARTBEAT (msgid 0) only
    assert all(0.0 <= v <= 100.0 for _, v in _floats(pair, "RXAGE"))


def test_message_struct_layout() -> None:
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=191)
    frame = bytes(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(mav))
    packed = message_struct(frame)
    assert len(packed) == 291
    assert packed[2] == 0xFD
    assert packed[3] == len(frame) - 12
    assert (packed[7], packed[8], packed[9:12]) == (7, 191, b"\0\0\0")
    assert packed[12 : 12 + 9] == frame[10:19]
    assert packed[0:2] == frame[-2:]
    assert packed[12 + 9 : 12 + 264] == bytes(255)  # zero-filled as the C parser leaves a short payload


def test_scripts_do_not_run_unless_scr_enable_is_1(tmp_path: Path) -> None:
    path = tmp_path / "hello.lua"
    path.write_text("gcs:send_text(6, 'hello')\n", encoding="utf-8")
    pair = Pair(scripts=(path,))
    pair.run(0.5)
    assert pair.autopilot.scripting is None
    assert "hello" not in [t for _, t in _texts(pair)]
