-- sarpilot companion-loss failsafe for ArduCopter.
--
-- ArduCopter holds a GUIDED position target for as long as the battery lasts: GUID_TIMEOUT
-- covers velocity, acceleration and attitude targets only, and the GCS failsafe watches the
-- ground station, not the companion computer. This script watches the HEARTBEAT that sarpilot
-- sends once a second from component SARC_COMPID (191) of this vehicle's system. When it has
-- been silent for SARC_TIMEOUT seconds while the copter is armed in GUIDED, the script switches
-- to RTL (SARC_ACTION 0), or to BRAKE for SARC_BRAKE_S seconds and then RTL (SARC_ACTION 1),
-- and says so in a STATUSTEXT. If RTL is refused it lands.
--
-- It acts once per loss: a pilot who takes the copter back, even into GUIDED, is not fought. A
-- new heartbeat from the companion arms it again. Before the companion has been heard at all
-- since boot it does nothing, so GUIDED flights without sarpilot are left alone.
--
-- For ArduCopter 4.5 to 4.7: every binding and parameter it uses exists in those releases.
-- Install: SCR_ENABLE 1, copy this file into the scripts folder of the SD card (APM/scripts),
-- reboot; the SARC_ parameters appear after the first boot with the script.

local PARAM_TABLE_KEY = 86
local PARAM_TABLE_PREFIX = "SARC_"

-- ArduCopter flight mode numbers (Copter's Mode::Number).
local MODE_GUIDED = 4
local MODE_RTL = 6
local MODE_LAND = 9
local MODE_BRAKE = 17

local HEARTBEAT_MSGID = 0
local SEVERITY_CRITICAL = 2
local SEVERITY_ERROR = 3
local SEVERITY_INFO = 6

local PERIOD_MS = 100
-- The receive queue is drained every period; a few messages per period is plenty at 1 Hz.
local RX_QUEUE_DEPTH = 10
local MAX_MESSAGES_PER_PERIOD = 10
-- mavlink_message_t as the bindings hand it over. Firmware with 32-bit system ids has a
-- structure of 298 bytes or more, with a 4-byte sysid; older firmware has 291 bytes.
local WIDE_SYSID_MIN_LENGTH = 298
local HEADER_LENGTH = 12

assert(param:add_table(PARAM_TABLE_KEY, PARAM_TABLE_PREFIX, 5), "sarpilot: SARC_ parameter table")
local function add_param(index, name, default)
    assert(param:add_param(PARAM_TABLE_KEY, index, name, default), "sarpilot: SARC_" .. name)
end
add_param(1, "ENABLE", 1)
add_param(2, "TIMEOUT", 5)
add_param(3, "ACTION", 0)
add_param(4, "BRAKE_S", 3)
add_param(5, "COMPID", 191)

local function get(name)
    return param:get(PARAM_TABLE_PREFIX .. name) or 0
end

-- This vehicle's MAVLink system id. ArduPilot 4.7 moved SYSID_THISMAV to MAV_SYSID and left
-- no alias: on 4.7 the old name reads as nil, on 4.5 and 4.6 the new one does.
local SYSID_PARAMETERS = { "MAV_SYSID", "SYSID_THISMAV" }
local function own_sysid()
    for _, name in ipairs(SYSID_PARAMETERS) do
        local sysid = param:get(name)
        if sysid ~= nil then
            return sysid
        end
    end
    return nil
end

mavlink:init(RX_QUEUE_DEPTH, 1)
mavlink:register_rx_msgid(HEARTBEAT_MSGID)

-- Sender and message id of a received mavlink_message_t, or nil if it is too short.
local function decode_header(message)
    if #message < HEADER_LENGTH then
        return nil
    end
    if #message >= WIDE_SYSID_MIN_LENGTH then
        local sysid, compid, msgid = string.unpack("<I4BI3", message, 8)
        return sysid, compid, msgid
    end
    local sysid, compid, msgid = string.unpack("<BBI3", message, 8)
    return sysid, compid, msgid
end

local heard_ms = nil -- the companion's last heartbeat; nil until it is first heard
local acted = false -- this loss has been acted on; a new heartbeat clears it
local brake_until_ms = nil
local home_refused_reported = false

local function is_companion_heartbeat(message)
    local sysid, compid, msgid = decode_header(message)
    return msgid == HEARTBEAT_MSGID
        and compid == get("COMPID")
        and sysid == own_sysid()
end

local function receive_heartbeats(now_ms)
    for _ = 1, MAX_MESSAGES_PER_PERIOD do
        local message = mavlink:receive_chan()
        if not message then
            return
        end
        if is_companion_heartbeat(message) then
            if acted then
                gcs:send_text(SEVERITY_INFO, "sarpilot: companion heard again")
            end
            heard_ms = now_ms
            acted = false
            brake_until_ms = nil
            home_refused_reported = false
        end
    end
end

local function go_home(reason)
    if vehicle:set_mode(MODE_RTL) then
        gcs:send_text(SEVERITY_CRITICAL, "sarpilot: " .. reason .. ", RTL")
        return true
    end
    if vehicle:set_mode(MODE_LAND) then
        gcs:send_text(SEVERITY_CRITICAL, "sarpilot: " .. reason .. ", RTL refused, LAND")
        return true
    end
    if not home_refused_reported then
        gcs:send_text(SEVERITY_ERROR, "sarpilot: " .. reason .. ", RTL and LAND refused")
        home_refused_reported = true
    end
    return false
end

local function update()
    local now_ms = millis():toint()
    receive_heartbeats(now_ms)
    if get("ENABLE") ~= 1 or heard_ms == nil then
        return
    end

    if brake_until_ms ~= nil then
        if vehicle:get_mode() ~= MODE_BRAKE then
            brake_until_ms = nil -- the pilot has taken over
        elseif now_ms >= brake_until_ms and go_home("companion lost, braked") then
            brake_until_ms = nil
        end
        return
    end
    if acted then
        return
    end

    local silent_ms = now_ms - heard_ms
    if silent_ms < get("TIMEOUT") * 1000 then
        return
    end
    if not arming:is_armed() or vehicle:get_mode() ~= MODE_GUIDED then
        return
    end

    local reason = string.format("companion silent %.1f s", silent_ms / 1000)
    if get("ACTION") == 1 and vehicle:set_mode(MODE_BRAKE) then
        gcs:send_text(SEVERITY_CRITICAL, "sarpilot: " .. reason .. ", BRAKE then RTL")
        brake_until_ms = now_ms + get("BRAKE_S") * 1000
        acted = true
    elseif go_home(reason) then
        acted = true
    end
end

-- An error in one period is reported and the watch goes on.
local function protected_update()
    local ok, err = pcall(update)
    if not ok then
        gcs:send_text(SEVERITY_ERROR, "sarpilot: companion-loss script: " .. tostring(err))
    end
    return protected_update, PERIOD_MS
end

if own_sysid() == nil then
    -- without its own system id the script cannot recognise the companion: say so, loudly
    gcs:send_text(SEVERITY_CRITICAL, "sarpilot: no MAV_SYSID/SYSID_THISMAV, failsafe off")
else
    gcs:send_text(SEVERITY_INFO, "sarpilot: companion-loss failsafe loaded")
end
return protected_update, PERIOD_MS
