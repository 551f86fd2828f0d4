--[[
  nsb_watchdog.lua - FC-side stop for the nsb-boat companion (ArduPilot Rover 4.5+ scripting).

  The companion (nsb-companion, MAVLink component 191 of this vehicle's own system) drives the
  thrusters with DO_SET_SERVO (OUT_PROFILE 0) or RC override (OUT_PROFILE 1). ArduPilot never times a
  DO_SET_SERVO out (AP_ServoRelayEvents::do_set_servo), and an expired RC override leaves the last
  value in place when there is no RC receiver: if the companion dies, the boat keeps its last thrust.
  This script watches the companion's HEARTBEAT; when none has arrived for NSBW_TIMEOUT seconds it
  forces the outputs in NSBW_MASK to their SERVOn_TRIM (SRV_Channels:set_output_pwm_chan_timeout, and
  for RC pass-through outputs their RC input too, rc:get_channel(n):set_override; refreshed while the
  companion is silent) and tells the ground station once. A DO_SET_SERVO that arrives meanwhile is
  ignored by ArduPilot (SRV_Channel::set_output_pwm does not overwrite an override). When the
  heartbeat returns the outputs are released (the companion's next command takes effect).

  It sends NAMED_VALUE_FLOAT "NSBW" once a second: the timeout in force (s), or 0 when disabled, so
  that the companion can see that an FC-side stop is installed and running.

  Install: copy to the SD card's APM/scripts/, set SCR_ENABLE 1, reboot; NSBW_* appear after the
  next parameter refresh. Nothing else (no MAVLink modules) is needed.

  Parameters (table key 87, prefix NSBW_):
    NSBW_ENABLE  1    0 = off (outputs released), anything else = on
    NSBW_TIMEOUT 2.0  s without a companion HEARTBEAT before the outputs go neutral (0.5 .. 30)
    NSBW_MASK    7    outputs to neutralise, bit 0 = SERVO1 (default SERVO1-3: thrusters and rudder)
    NSBW_COMPID  191  MAVLink component id of the companion (1 .. 255)
  A value out of range is not used: the default is, and the ground station is told once
  ("NSBW: NSBW_TIMEOUT=0 bad, using 2.0"). Texts stay within STATUSTEXT's 50 characters.
--]]

local PARAM_TABLE_KEY = 87
local PARAM_PREFIX = "NSBW_"
local UPDATE_MS = 100
local HOLD_MS = 300          -- each refresh of the override lasts this long (3 updates)
local BEACON_MS = 1000
local HEARTBEAT_ID = 0
local MAX_READS = 25         -- the queue depth asked of mavlink:init
local SEV_CRITICAL, SEV_WARNING, SEV_INFO = 2, 4, 6

local DEFAULT_TIMEOUT_S, MIN_TIMEOUT_S, MAX_TIMEOUT_S = 2.0, 0.5, 30.0
local DEFAULT_MASK = 7
local DEFAULT_COMPID = 191

assert(param:add_table(PARAM_TABLE_KEY, PARAM_PREFIX, 4), "NSBW: could not add param table")
local function bind(index, name, default)
  assert(param:add_param(PARAM_TABLE_KEY, index, name, default), "NSBW: could not add " .. name)
  return Parameter(PARAM_PREFIX .. name)
end
local NSBW_ENABLE = bind(1, "ENABLE", 1)
local NSBW_TIMEOUT = bind(2, "TIMEOUT", DEFAULT_TIMEOUT_S)
local NSBW_MASK = bind(3, "MASK", DEFAULT_MASK)
local NSBW_COMPID = bind(4, "COMPID", DEFAULT_COMPID)

mavlink:init(MAX_READS, 1)
mavlink:register_rx_msgid(HEARTBEAT_ID)

local last_heartbeat = nil   -- uint32 ms of the companion's last HEARTBEAT, nil: never seen
local lost = false           -- the outputs are being held at trim
local held = {}              -- output index (0-based) -> trim PWM, while lost
local next_beacon = nil
local warned = {}            -- parameter name -> the bad value already reported

-- a parameter's value if usable, else the default (the ground station is told once per bad value)
local function checked(name, value, ok, default, why)
  if ok then
    warned[name] = nil
    return value
  end
  local key = tostring(value)  -- (a NaN never equals itself)
  if warned[name] ~= key then
    warned[name] = key
    gcs:send_text(SEV_WARNING, string.format("NSBW: %s%s=%s %s, using %s", PARAM_PREFIX, name,
                                             tostring(value), why, tostring(default)))
  end
  return default
end

local function is_integer(v) return v ~= nil and v == v and math.tointeger(v) ~= nil end

local function timeout_ms()
  local v = NSBW_TIMEOUT:get()
  local ok = v ~= nil and v == v and v >= MIN_TIMEOUT_S and v <= MAX_TIMEOUT_S
  return checked("TIMEOUT", v, ok, DEFAULT_TIMEOUT_S, "bad") * 1000
end

local function mask()
  local v = NSBW_MASK:get()
  local ok = is_integer(v) and v >= 1 and v <= 0xFFFF
  return math.tointeger(checked("MASK", v, ok, DEFAULT_MASK, "bad"))
end

local function companion_id()
  local v = NSBW_COMPID:get()
  local ok = is_integer(v) and v >= 1 and v <= 255
  return math.tointeger(checked("COMPID", v, ok, DEFAULT_COMPID, "bad"))
end

local function own_sysid()
  return param:get("SYSID_THISMAV") or param:get("MAV_SYSID")
end

-- the header fields of a received mavlink_message_t (as mavlink:receive_chan returns it: the packed
-- C struct; 4.5 has a 1-byte sysid (291 bytes), MAVLink 2.1 firmware a 4-byte one (298 bytes))
local function header(msg)
  if #msg >= 298 then
    local sysid, compid, msgid = string.unpack("<I4BI3", msg, 8)
    return sysid, compid, msgid
  end
  local sysid, compid, msgid = string.unpack("<BBI3", msg, 8)
  return sysid, compid, msgid
end

local function read_heartbeats()
  local sysid = own_sysid()
  local compid = companion_id()
  for _ = 1, MAX_READS do
    local msg, _, stamp = mavlink:receive_chan()
    if not msg then
      return
    end
    local from_sys, from_comp, msgid = header(msg)
    if msgid == HEARTBEAT_ID and from_sys == sysid and from_comp == compid then
      last_heartbeat = stamp
    end
  end
end

local function outputs_text(outputs)
  local names = {}
  for index in pairs(outputs) do
    names[#names + 1] = index + 1
  end
  table.sort(names)
  return table.concat(names, ",")
end

-- the RC input an output passes through (SERVOn_FUNCTION 1: RC n, 51..66: RC 1..16), or nil
local function rc_source(index)
  local fn = param:get(string.format("SERVO%d_FUNCTION", index + 1))
  if fn == 1 then
    return index + 1
  elseif fn ~= nil and fn >= 51 and fn <= 66 then
    return math.tointeger(fn - 50)
  end
  return nil
end

-- force the outputs in the mask to trim, for HOLD_MS from now. A pass-through output copies its RC input
-- every loop (SRV_Channel::output_ch ignores the override unless a DO_SET_SERVO is pending), so its RC
-- input is overridden to trim as well (RC_Channel::set_override: OUT_PROFILE 1's RC override, expiring
-- after RC_OVERRIDE_TIME; without a receiver the input then stays at trim).
local function hold(bits)
  for index = 0, 15 do
    if bits & (1 << index) ~= 0 then
      local trim = held[index] or param:get(string.format("SERVO%d_TRIM", index + 1))
      if trim then
        held[index] = math.tointeger(trim) or math.floor(trim + 0.5)
        SRV_Channels:set_output_pwm_chan_timeout(index, held[index], HOLD_MS)
        local source = rc_source(index)
        local channel = source and rc:get_channel(source)
        if channel then
          channel:set_override(held[index])
        end
      end
    end
  end
end

-- end the overrides now (a zero time-out clears them; the output stays at trim until commanded)
local function release()
  for index, trim in pairs(held) do
    SRV_Channels:set_output_pwm_chan_timeout(index, trim, 0)
  end
  held = {}
  lost = false
end

local function update()
  local now = millis()
  read_heartbeats()
  local enabled = NSBW_ENABLE:get() ~= 0
  local limit_ms = timeout_ms()
  if next_beacon == nil or now >= next_beacon then
    next_beacon = now + BEACON_MS
    gcs:send_named_float("NSBW", enabled and limit_ms / 1000 or 0)
  end
  if not enabled then
    if lost then
      release()
      gcs:send_text(SEV_INFO, "NSBW: disabled, outputs released")
    end
    return
  end
  local silent = last_heartbeat ~= nil and (now - last_heartbeat):toint() > limit_ms
  if silent then
    local bits = mask()
    if not lost then
      lost = true
      hold(bits)
      gcs:send_text(SEV_CRITICAL, string.format("NSBW: no companion %.1fs, outputs %s neutral",
                                                limit_ms / 1000, outputs_text(held)))
    else
      hold(bits)
    end
  elseif lost then
    local outputs = outputs_text(held)
    release()
    gcs:send_text(SEV_INFO, string.format("NSBW: companion back, outputs %s released", outputs))
  end
end

local function loop()
  update()
  return loop, UPDATE_MS
end

gcs:send_text(SEV_INFO, "NSBW: companion watchdog running")
return loop, UPDATE_MS
