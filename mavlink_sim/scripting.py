"""ArduPilot's Lua scripting engine in the simulator: real Lua 5.3 (``lupa``), ArduPilot's scheduling rules.

The simulated Rover runs the ``.lua`` files of its scripts folder (``nsb-sim --scripts DIR``, the SD
card's ``APM/scripts``) when ``SCR_ENABLE`` is 1, as ``AP_Scripting`` / ``lua_scripts.cpp`` do it:

* Each file is compiled once into its own sandbox (``lua_scripts::load_script`` / ``create_sandbox``:
  the base functions, ``math``, ``table``, ``string``, ``utf8`` and the bindings; no ``io``, ``package``
  or ``require`` here). A syntax error is reported as ``Lua: Error: <message>`` and the file is skipped.
* The chunk runs first at once; what a run returns decides what follows (``lua_scripts::run_next_script``):
  nothing -> the script ends quietly; a function and a number -> that function runs again that many
  milliseconds after the start of this run (at least 1 ms: no simulated time passes within a run); a
  wrong type or count -> ``Lua: <name> did not return a delay (0x4)`` / ``did not return a function
  (0x3)`` / ``returned bad result count (n)`` (the Lua type codes of what came instead) and it ends.
* A run that raises ends the script with ``Lua: <message>`` (CRITICAL); a run that executes more than
  ``SCR_VM_I_COUNT`` (at least 1000) VM instructions is stopped by the instruction hook with ``Lua: <name>
  exceeded time limit``. The simulator itself never stops for a script.
* Messages (``STATUSTEXT``) are cut to 50 characters, as ``GCS_SEND_TEXT`` does.

The bindings are the subset of ``libraries/AP_Scripting/docs/docs.lua`` and ``lua_bindings.cpp`` the
shipped scripts use, with ArduPilot's argument checks (an out-of-range argument is a Lua error that ends
the script, as the generated bindings' ``luaL_argcheck`` does):

* ``millis()`` / ``micros()``: ``uint32_t`` values of the autopilot's clock (wrapping arithmetic and
  comparisons with numbers, ``:toint()``, ``:tofloat()``); ``uint32_t(n)``.
* ``param:get/set/add_table/add_param``, ``Parameter(name)`` (``No parameter: NAME`` if unknown) with
  ``:get()``, ``:set()``, ``:set_and_save()``. A script's parameters are added to the autopilot's table
  (floats without a range, as ``AP_Param`` script parameters are).
* ``mavlink:init(queue, ids)``, ``:register_rx_msgid(id)``, ``:receive_chan()`` -> the received frame as
  Rover 4.5's 291-byte ``mavlink_message_t``, its channel and the ``uint32_t`` time it arrived. Every frame
  the autopilot receives is offered (``GCS_MAVLINK::packetReceived`` -> ``AP_Scripting::handle_message``);
  a full queue drops the new one (``ObjectBuffer::push``).
* ``gcs:send_text(severity, text)``, ``gcs:send_named_float(name, value)``.
* ``SRV_Channels:set_output_pwm_chan_timeout(chan, pwm, timeout_ms)`` (0-based output), applied by
  :meth:`mavlink_sim.outputs.Outputs.script_override` with ``SRV_Channels``' rules;
  ``rc:get_channel(n):set_override(pwm)`` (RC channel 1-16) by :meth:`~mavlink_sim.outputs.Outputs.script_rc_override`.
* ``arming:is_armed()``, ``vehicle:get_mode()``.

Not modelled: the scripting heap limit (``SCR_HEAP_SIZE``), the repeats of the last error every 5 s, and
every binding the shipped scripts do not use (reading one is ``nil``, so a call is a Lua error).
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import lupa.lua53 as lupa  # ArduPilot's AP_Scripting embeds Lua 5.3 (libraries/AP_Scripting/lua)

__all__ = ["MAX_TEXT", "ScriptHost", "ScriptVehicle", "message_struct"]

#: STATUSTEXT's text field (MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN): longer messages are cut.
MAX_TEXT = 50
_SEV_CRITICAL = 2
_MIN_VM_STEPS = 1000  # lua_scripts::reset_loop_overtime: MAX(_vm_steps, 1000)
_QUEUE_MAX = 25  # lua_mavlink_init: get_uint32(L, .., 0, 25)
_PAYLOAD_BYTES = 264  # payload64[(MAVLINK_MAX_PAYLOAD_LEN + MAVLINK_NUM_CHECKSUM_BYTES + 7) / 8]
_SIGNATURE_BYTES = 13
_SCRIPTS_PREFIX = "APM/scripts/"


class ScriptVehicle(Protocol):
    """What the bindings reach in the autopilot (implemented by :class:`mavlink_sim.autopilot.Autopilot`)."""

    def script_millis(self) -> int:
        """Milliseconds since boot."""
        ...

    def script_text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT."""
        ...

    def script_named_float(self, name: str, value: float) -> None:
        """Queue a NAMED_VALUE_FLOAT."""
        ...

    def script_param_get(self, name: str) -> float | None:
        """A parameter's value, ``None`` if there is no such parameter."""
        ...

    def script_param_set(self, name: str, value: float) -> bool:
        """Set a parameter (within its range); whether it was stored."""
        ...

    def script_add_param(self, name: str, default: float) -> bool:
        """Add a script parameter (kept if it exists already); whether it exists now."""
        ...

    def script_servo_override(self, channel: int, pwm_us: int, timeout_ms: int) -> None:
        """SRV_Channels::set_output_pwm_chan_timeout on 0-based output ``channel``."""
        ...

    def script_rc_override(self, rc_channel: int, pwm_us: int) -> None:
        """RC_Channel:set_override on 1-based RC channel ``rc_channel``."""
        ...

    def script_armed(self) -> bool:
        """Whether the vehicle is armed."""
        ...

    def script_mode(self) -> int:
        """The current mode number."""
        ...


def message_struct(frame: bytes) -> bytes:
    """The packed ``mavlink_message_t`` of Rover 4.5 (291 bytes) for one wire frame (MAVLink 1 or 2).

    Layout (``mavlink_types.h``, MAVLINK_MAX_PAYLOAD_LEN 255): checksum (uint16), magic, len, incompat_flags,
    compat_flags, seq, sysid, compid, msgid (24 bits), payload64[33] (the payload, zero-filled as the C parser
    fills a truncated one), ck[2], signature[13].
    """
    if frame[0] == 0xFD:
        length = frame[1]
        incompat, compat, seq, sysid, compid = frame[2], frame[3], frame[4], frame[5], frame[6]
        msgid = frame[7] | frame[8] << 8 | frame[9] << 16
        payload = frame[10 : 10 + length]
        ck = frame[10 + length : 12 + length]
        signature = frame[12 + length : 12 + length + _SIGNATURE_BYTES] if incompat & 1 else b""
    else:
        length = frame[1]
        incompat, compat = 0, 0
        seq, sysid, compid, msgid = frame[2], frame[3], frame[4], frame[5]
        payload = frame[6 : 6 + length]
        ck = frame[6 + length : 8 + length]
        signature = b""
    checksum = int.from_bytes(ck, "little") if len(ck) == 2 else 0
    head = struct.pack("<HBBBBBBB", checksum, frame[0], length, incompat, compat, seq, sysid, compid)
    return (
        head
        + msgid.to_bytes(3, "little")
        + payload.ljust(_PAYLOAD_BYTES, b"\0")
        + ck.ljust(2, b"\0")
        + signature.ljust(_SIGNATURE_BYTES, b"\0")
    )


# The bindings, in Lua: each checks its arguments as ArduPilot's C bindings do and calls one Python
# function of `host`. The chunk returns `load` (compile a script into a fresh sandbox) and `run` (one
# run under the instruction hook, its results classified as lua_scripts::run_next_script does).
_PRELUDE = r"""
local host = ...
local debug_sethook = debug.sethook
local U32 = {}
U32.__index = U32
local function u32(v) return setmetatable({v = math.tointeger(v) & 0xFFFFFFFF}, U32) end
local function as_u32(x, argn, what)
  if getmetatable(x) == U32 then return x.v end
  local i = math.type(x) and math.tointeger(x)
  if i == nil then
    error(string.format("bad argument #%d to '%s' (number has no integer representation)", argn, what), 3)
  end
  if i < 0 or i > 0xFFFFFFFF then error(string.format("bad argument #%d to '%s' (out of range)", argn, what), 3) end
  return i
end
U32.__add = function(a, b) return u32(as_u32(a, 1, "__add") + as_u32(b, 2, "__add")) end
U32.__sub = function(a, b) return u32(as_u32(a, 1, "__sub") - as_u32(b, 2, "__sub")) end
U32.__mul = function(a, b) return u32(as_u32(a, 1, "__mul") * as_u32(b, 2, "__mul")) end
U32.__idiv = function(a, b) return u32(as_u32(a, 1, "__idiv") // as_u32(b, 2, "__idiv")) end
U32.__mod = function(a, b) return u32(as_u32(a, 1, "__mod") % as_u32(b, 2, "__mod")) end
U32.__band = function(a, b) return u32(as_u32(a, 1, "__band") & as_u32(b, 2, "__band")) end
U32.__bor = function(a, b) return u32(as_u32(a, 1, "__bor") | as_u32(b, 2, "__bor")) end
U32.__lt = function(a, b) return as_u32(a, 1, "__lt") < as_u32(b, 2, "__lt") end
U32.__le = function(a, b) return as_u32(a, 1, "__le") <= as_u32(b, 2, "__le") end
U32.__eq = function(a, b) return as_u32(a, 1, "__eq") == as_u32(b, 2, "__eq") end
U32.__tostring = function(a) return tostring(a.v) end
function U32:toint() return self.v end
function U32:tofloat() return self.v + 0.0 end

-- argument checks of the methods below: argn counts self, the message does not (luaL_argerror on a method)
local function int_arg(v, argn, what, lo, hi)
  local i = math.type(v) and math.tointeger(v)
  if i == nil then error(string.format("bad argument #%d to '%s' (number expected)", argn - 1, what), 3) end
  if i < lo or i > hi then error(string.format("bad argument #%d to '%s' (out of range)", argn - 1, what), 3) end
  return i
end
local function num_arg(v, argn, what)
  if math.type(v) == nil then error(string.format("bad argument #%d to '%s' (number expected)", argn - 1, what), 3) end
  return v + 0.0
end
local function str_arg(v, argn, what)
  if type(v) ~= "string" then error(string.format("bad argument #%d to '%s' (string expected)", argn - 1, what), 3) end
  return v
end
local function self_arg(self, name, what)
  if self ~= name then error(string.format("'%s' must be called with ':'", what), 3) end
end

local function make_env()
  local env = {}
  for _, k in ipairs({"assert", "error", "ipairs", "next", "pairs", "pcall", "select", "tonumber", "tostring",
                      "type", "xpcall", "getmetatable", "setmetatable", "rawequal", "rawget", "rawlen", "rawset"}) do
    env[k] = _G[k]
  end
  env._VERSION = _VERSION
  for _, lib in ipairs({"math", "table", "string", "utf8"}) do
    local copy = {}
    for k, v in pairs(_G[lib]) do copy[k] = v end
    env[lib] = copy
  end
  env.uint32_t = function(v) if v == nil then return u32(0) end return u32(as_u32(v, 1, "uint32_t")) end
  env.millis = function() return u32(host.millis()) end
  env.micros = function() return u32(host.millis() * 1000) end

  local gcs = {}
  function gcs:send_text(sev, text)
    self_arg(self, gcs, "send_text")
    host.text(int_arg(sev, 2, "send_text", 0, 7), str_arg(text, 3, "send_text"))
  end
  function gcs:send_named_float(name, value)
    self_arg(self, gcs, "send_named_float")
    host.named_float(str_arg(name, 2, "send_named_float"), num_arg(value, 3, "send_named_float"))
  end
  env.gcs = gcs

  local tables = {}
  local param = {}
  function param:get(name)
    self_arg(self, param, "get")
    return host.param_get(str_arg(name, 2, "get"))
  end
  function param:set(name, value)
    self_arg(self, param, "set")
    return host.param_set(str_arg(name, 2, "set"), num_arg(value, 3, "set"))
  end
  param.set_and_save = param.set
  function param:add_table(key, prefix, count)
    self_arg(self, param, "add_table")
    key = int_arg(key, 2, "add_table", 0, 200)
    prefix = str_arg(prefix, 3, "add_table")
    count = int_arg(count, 4, "add_table", 1, 63)
    local t = tables[key]
    if t ~= nil then return t.prefix == prefix and t.count >= count end
    tables[key] = {prefix = prefix, count = count}
    return true
  end
  function param:add_param(key, index, name, default)
    self_arg(self, param, "add_param")
    key = int_arg(key, 2, "add_param", 0, 200)
    index = int_arg(index, 3, "add_param", 1, 63)
    name = str_arg(name, 4, "add_param")
    default = num_arg(default, 5, "add_param")
    local t = tables[key]
    if t == nil or index > t.count or #(t.prefix .. name) > 16 then return false end
    return host.add_param(t.prefix .. name, default)
  end
  env.param = param
  local P = {}
  P.__index = P
  function P:get() return host.param_get(self.name) end
  function P:set(value) return host.param_set(self.name, num_arg(value, 2, "set")) end
  P.set_and_save = P.set
  function P:init(name)
    if host.param_get(str_arg(name, 2, "init")) == nil then return false end
    self.name = name
    return true
  end
  env.Parameter = function(name)
    local p = setmetatable({}, P)
    if name ~= nil and not p:init(name) then error("No parameter: " .. tostring(name), 2) end
    return p
  end

  local mavlink = {}
  function mavlink:init(queue, count)
    self_arg(self, mavlink, "init")
    host.rx_init(int_arg(queue, 2, "init", 0, 25), int_arg(count, 3, "init", 0, 25))
  end
  function mavlink:register_rx_msgid(id)
    self_arg(self, mavlink, "register_rx_msgid")
    local status = host.rx_register(int_arg(id, 2, "register_rx_msgid", 0, 0xFFFFFF))
    if status == nil then error("no registrations free", 2) end
    return status
  end
  function mavlink:receive_chan()
    self_arg(self, mavlink, "receive_chan")
    local frame, chan, stamp = host.rx_pop()
    if frame == false then error("RX not initialized", 2) end
    if frame == nil then return end
    return frame, chan, u32(stamp)
  end
  env.mavlink = mavlink

  local srv = {}
  function srv:set_output_pwm_chan_timeout(chan, pwm, timeout)
    self_arg(self, srv, "set_output_pwm_chan_timeout")
    host.servo_override(int_arg(chan, 2, "set_output_pwm_chan_timeout", 0, 31),
                        int_arg(pwm, 3, "set_output_pwm_chan_timeout", 0, 0xFFFF),
                        int_arg(timeout, 4, "set_output_pwm_chan_timeout", 0, 0xFFFF))
  end
  env.SRV_Channels = srv
  local RC = {}
  RC.__index = RC
  function RC:set_override(pwm)
    if getmetatable(self) ~= RC then error("'set_override' must be called with ':'", 2) end
    host.rc_override(self.channel, int_arg(pwm, 2, "set_override", 0, 2200))
  end
  local rc_channels = {}
  local rc = {}
  function rc:get_channel(n)
    self_arg(self, rc, "get_channel")
    n = int_arg(n, 2, "get_channel", 1, 16)
    rc_channels[n] = rc_channels[n] or setmetatable({channel = n}, RC)
    return rc_channels[n]
  end
  env.rc = rc
  local arming = {}
  function arming:is_armed() self_arg(self, arming, "is_armed") return host.armed() end
  env.arming = arming
  local vehicle = {}
  function vehicle:get_mode() self_arg(self, vehicle, "get_mode") return host.mode() end
  env.vehicle = vehicle
  return env
end

local TYPE_CODES = {["nil"] = 0, boolean = 1, number = 3, string = 4, table = 5, ["function"] = 6, thread = 8,
                    userdata = 7}
local overtime = false
local function hook()
  overtime = true
  debug_sethook(coroutine.running(), hook, "", 1)  -- bail out aggressively, as lua_scripts::hook does
  error("Exceeded CPU time")
end

local function load_script(source, chunkname)
  local fn, err = load(source, chunkname, "t", make_env())
  if fn == nil then return false, err end
  return true, fn
end

-- one run in a thread of its own, so that the instruction hook counts the script's instructions only
local function run(fn, steps)
  overtime = false
  local thread = coroutine.create(fn)
  debug_sethook(thread, hook, "", steps)
  local r = table.pack(coroutine.resume(thread))
  if coroutine.status(thread) == "suspended" then
    return "error", "attempt to yield from outside a coroutine"
  end
  if not r[1] then
    if overtime then return "overtime" end
    local m = r[2]
    if type(m) ~= "string" and type(m) ~= "number" then m = "<error>" end
    return "error", tostring(m)
  end
  local n = r.n - 1
  if n == 0 then return "done" end
  if n ~= 2 then return "count", n end
  if type(r[3]) ~= "number" then return "delay", TYPE_CODES[type(r[3])] end
  if type(r[2]) ~= "function" then return "function", TYPE_CODES[type(r[2])] end
  return "again", r[2], r[3]
end

return load_script, run
"""


@dataclass(slots=True)
class _Script:
    name: str
    function: Any
    next_run_ms: float


class ScriptHost:
    """The scripting engine of one simulated autopilot.

    Parameters
    ----------
    vehicle
        The autopilot side of the bindings.
    vm_steps
        ``SCR_VM_I_COUNT``: VM instructions one run may execute (at least 1000 are allowed).
    """

    def __init__(self, vehicle: ScriptVehicle, vm_steps: int = 10000) -> None:
        self._vehicle = vehicle
        self._steps = max(int(vm_steps), _MIN_VM_STEPS)
        self._lua = lupa.LuaRuntime(encoding=None, unpack_returned_tuples=True, register_eval=False)
        self._scripts: list[_Script] = []
        self._queue: deque[tuple[bytes, int, int]] | None = None
        self._queue_size = 0
        self._accept: list[int] = []
        self._accept_size = 0
        #: Every error reported (the full text; the STATUSTEXT carries its first 50 characters).
        self.errors: list[str] = []
        functions: dict[str, Callable[..., Any]] = {
            "millis": lambda: int(vehicle.script_millis()),
            "text": lambda sev, text: vehicle.script_text(int(sev), _text(text)),
            "named_float": lambda name, value: vehicle.script_named_float(_text(name)[:10], float(value)),
            "param_get": lambda name: vehicle.script_param_get(_text(name)),
            "param_set": lambda name, value: vehicle.script_param_set(_text(name), float(value)),
            "add_param": lambda name, default: vehicle.script_add_param(_text(name), float(default)),
            "servo_override": lambda ch, pwm, tmo: vehicle.script_servo_override(int(ch), int(pwm), int(tmo)),
            "rc_override": lambda ch, pwm: vehicle.script_rc_override(int(ch), int(pwm)),
            "armed": lambda: bool(vehicle.script_armed()),
            "mode": lambda: int(vehicle.script_mode()),
            "rx_init": self._rx_init,
            "rx_register": self._rx_register,
            "rx_pop": self._rx_pop,
        }
        host = self._lua.table_from({k.encode(): v for k, v in functions.items()})
        prelude = self._lua.execute(_PRELUDE.encode(), host)
        self._load_fn, self._run_fn = prelude

    # --- loading and running ------------------------------------------------------------------

    def load(self, path: Path) -> bool:
        """Compile one script file (``lua_scripts::load_script``); whether it was scheduled."""
        name = _SCRIPTS_PREFIX + path.name
        try:
            source = path.read_bytes()
        except OSError as exc:
            self._error(f"Unable to load the file: {exc}")
            return False
        ok, result = self._load_fn(source, b"@" + name.encode())
        if not ok:
            self._error(f"Error: {_text(result)}")
            return False
        self._scripts.append(_Script(name, result, -1.0))  # stale at once: runs on the first update
        return True

    @property
    def running(self) -> tuple[str, ...]:
        """The names of the scripts still scheduled."""
        return tuple(s.name for s in self._scripts)

    def next_due_ms(self) -> float:
        """When the next script is due (autopilot milliseconds); infinity when none is left."""
        return min((s.next_run_ms for s in self._scripts), default=float("inf"))

    def run_due(self, now_ms: int) -> None:
        """Run every script whose time has come, earliest first (``lua_scripts::run``)."""
        while self._scripts:
            script = min(self._scripts, key=lambda s: s.next_run_ms)
            if script.next_run_ms > now_ms:
                return
            self._run_one(script, now_ms)

    def _run_one(self, script: _Script, start_ms: int) -> None:
        result = self._run_fn(script.function, self._steps)
        status = _text(result[0] if isinstance(result, tuple) else result)
        values = result[1:] if isinstance(result, tuple) else ()
        if status == "again":
            function, delay = values
            script.function = function
            delay_ms = float(delay)
            # (uint64_t)luaL_checknumber: a negative delay wraps to one that never comes. A delay under 1 ms
            # runs it again 1 ms later: on the FC it would run back to back, here no time passes within a run.
            script.next_run_ms = start_ms + max(1, int(delay_ms)) if delay_ms >= 0.0 else float("inf")
            return
        self._scripts.remove(script)
        if status == "done":
            return
        if status == "overtime":
            self._error(f"{script.name} exceeded time limit")
        elif status == "error":
            self._error(_text(values[0]))
        elif status == "delay":
            self._error(f"{script.name} did not return a delay (0x{int(values[0])})")
        elif status == "function":
            self._error(f"{script.name} did not return a function (0x{int(values[0])})")
        else:
            self._error(f"{script.name} returned bad result count ({int(values[0])})")

    def _error(self, message: str) -> None:
        """``set_and_print_new_error_message``: ``Lua: <message>`` at CRITICAL."""
        self.errors.append(message)
        self._vehicle.script_text(_SEV_CRITICAL, f"Lua: {message}")

    # --- MAVLink receive queue ----------------------------------------------------------------

    def accepts(self, msg_id: int) -> bool:
        """Whether a script registered ``msg_id`` (checked before the frame is copied for :meth:`offer`)."""
        return msg_id in self._accept

    def offer(self, frame: bytes, msg_id: int, channel: int, now_ms: int) -> None:
        """A frame the autopilot received (``AP_Scripting::handle_message``): queued if its id is registered."""
        queue = self._queue
        if queue is None or msg_id not in self._accept:
            return
        if len(queue) >= self._queue_size:
            return  # ObjectBuffer::push fails on a full buffer: the new message is lost
        queue.append((message_struct(frame), channel, now_ms & 0xFFFFFFFF))

    def _rx_init(self, queue_size: int, count: int) -> None:
        if self._queue is None:
            self._queue = deque()
            self._queue_size = min(int(queue_size), _QUEUE_MAX)
        if not self._accept_size:
            self._accept_size = int(count)

    def _rx_register(self, msg_id: int) -> bool | None:
        if msg_id in self._accept:
            return False
        if len(self._accept) >= self._accept_size:
            return None
        self._accept.append(int(msg_id))
        return True

    def _rx_pop(self) -> tuple[bytes, int, int] | bool | None:
        if self._queue is None:
            return False
        if not self._queue:
            return None
        return self._queue.popleft()


def _text(value: object) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return str(value)
