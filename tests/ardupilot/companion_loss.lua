-- Tests of deploy/ardupilot/sarpilot_companion_loss.lua under a stock Lua interpreter, once
-- for each ArduPilot release the script is meant for. Each release's scripting engine is
-- modelled as strictly as its sources define it: the sandbox's globals, the bindings the script
-- may call (with their argument counts and ranges), and the firmware parameters `param:get`
-- finds. A name the release lacks is nil here as it is there (a missing parameter reads as nil,
-- a missing binding fails when called), so a script that relies on it fails these tests.
-- The scheduler is this file's loop calling the returned function after the returned delay.
--
-- Usage: lua5.4 companion_loss.lua path/to/sarpilot_companion_loss.lua HEARTBEAT_HEX [RELEASE...]
-- HEARTBEAT_HEX: a MAVLink 2 HEARTBEAT frame as sarpilot sends it, in hex.
-- RELEASE: 4.5, 4.6 or 4.7 (all three when none is given).

local script_path = assert(arg[1], "usage: companion_loss.lua SCRIPT HEARTBEAT_HEX [RELEASE...]")
local sarpilot_frame = assert(arg[2], "usage: companion_loss.lua SCRIPT HEARTBEAT_HEX [RELEASE...]")
    :gsub("%x%x", function(byte) return string.char(tonumber(byte, 16)) end)
local chunk_source = assert(io.open(script_path)):read("a")

local GUIDED, LOITER, RTL, LAND, BRAKE = 4, 5, 6, 9, 17
local HEARTBEAT, ATTITUDE = 0, 30
local OWN_SYSID = 1

-- What each release gives a script, from ArduPilot's sources at these tags and commits:
-- libraries/AP_Scripting/generator/description/bindings.desc (the bindings),
-- libraries/AP_Scripting/lua_bindings.cpp (the mavlink and millis functions),
-- libraries/AP_Scripting/lua_scripts.cpp and lua/src/lbaselib.c (the sandbox),
-- ArduCopter/Parameters.cpp and libraries/GCS_MAVLink/GCS.cpp (the system id parameter).
-- The bindings the script uses are the same in all three; the system id parameter is not:
-- 4.7 moved SYSID_THISMAV into the MAV_ group as MAV_SYSID, with no alias for the old name.
local RELEASES = {
    ["4.5"] = {
        checked = "tags Copter-4.5.0 to Copter-4.5.7",
        system_id_parameter = "SYSID_THISMAV",
        libraries = { "math", "table", "string", "io", "utf8", "package" },
    },
    ["4.6"] = {
        checked = "tags Copter-4.6.0 to Copter-4.6.3",
        system_id_parameter = "SYSID_THISMAV",
        libraries = { "math", "table", "string", "io", "utf8", "package" },
    },
    ["4.7"] = {
        checked = "master at 4.7.0-beta1 (0655825bb4) and at 4.8.0-dev (e0fde388a1)",
        system_id_parameter = "MAV_SYSID",
        libraries = { "math", "table", "string", "io", "package" },
    },
}
-- The base library of the sandbox (luaopen_base_sandbox): no print, select, rawget, os, ...
local SANDBOX_BASE = {
    "assert", "error", "ipairs", "load", "next", "pairs", "pcall", "setmetatable", "tonumber",
    "tostring", "type",
}
-- MAV_SEVERITY, the range send_text accepts.
local SEVERITY_EMERGENCY, SEVERITY_DEBUG = 0, 7
-- AP_Param: a name with its table's prefix is at most AP_MAX_NAME_SIZE characters.
local MAX_PARAMETER_NAME = 16

-- The argument checks of the generated bindings (binding_argcheck, get_uint32 and its kin).
local function check_count(name, expected, ...)
    local count = select("#", ...)
    if count > expected then
        error(name .. ": too many arguments", 3)
    elseif count < expected then
        error(name .. ": too few arguments", 3)
    end
end

local function check_integer(name, value, low, high)
    local integer = math.tointeger(value)
    if integer == nil then
        error(name .. ": number has no integer representation: " .. tostring(value), 3)
    end
    if integer < low or integer > high then
        error(name .. ": argument out of range: " .. integer, 3)
    end
    return integer
end

local function check_string(name, value)
    if type(value) ~= "string" and type(value) ~= "number" then
        error(name .. ": string expected, got " .. type(value), 3)
    end
    return tostring(value)
end

-- millis() and the receive timestamp are boxed uint32_t values, read with :toint().
local uint32_metatable = {}
uint32_metatable.__index = {
    toint = function(self, ...)
        check_count("uint32_t:toint", 0, ...)
        return self.value
    end,
}
local function uint32(value)
    return setmetatable({ value = value & 0xFFFFFFFF }, uint32_metatable)
end

-- One vehicle of `release` with the script loaded; `options` sets parameters (`params`, where
-- false removes one) and refused modes (`refused`).
local function vehicle_with_script(release_name, options)
    options = options or {}
    local release = assert(RELEASES[release_name], "unknown release " .. tostring(release_name))
    local sim = {
        release = release_name,
        now_ms = 0,
        mode = GUIDED,
        armed = true,
        queue = {},
        texts = {},
        mode_changes = {},
        refused = options.refused or {},
        params = { [release.system_id_parameter] = OWN_SYSID },
        tables = {},
        rx_ids = nil,
    }
    for name, value in pairs(options.params or {}) do
        sim.params[name] = value or nil
    end

    local env = {}
    for _, name in ipairs(SANDBOX_BASE) do
        env[name] = _G[name]
    end
    for _, name in ipairs(release.libraries) do
        env[name] = _G[name]
    end

    env.millis = function(...)
        check_count("millis", 0, ...)
        return uint32(sim.now_ms)
    end

    -- AP_Param: add_table and add_param return false where AP_Param refuses; get is nil for a
    -- name no parameter has.
    env.param = {
        add_table = function(...)
            check_count("param:add_table", 4, ...)
            local _, key, prefix, count = ...
            key = check_integer("param:add_table", key, 0, 200)
            prefix = check_string("param:add_table", prefix)
            count = check_integer("param:add_table", count, 1, 63)
            local existing = sim.tables[key]
            if existing and (existing.prefix ~= prefix or count > existing.count) then
                return false
            end
            sim.tables[key] = existing or { prefix = prefix, count = count }
            return true
        end,
        add_param = function(...)
            check_count("param:add_param", 5, ...)
            local _, key, index, name, default = ...
            key = check_integer("param:add_param", key, 0, 200)
            index = check_integer("param:add_param", index, 1, 63)
            name = check_string("param:add_param", name)
            local t = sim.tables[key]
            if t == nil or index > t.count then
                return false
            end
            local full = t.prefix .. name
            if #full > MAX_PARAMETER_NAME then
                return false
            end
            if sim.params[full] == nil then
                sim.params[full] = default
            end
            return true
        end,
        get = function(...)
            check_count("param:get", 2, ...)
            local _, name = ...
            -- every parameter reads as a float
            local value = sim.params[check_string("param:get", name)]
            return value and value + 0.0
        end,
    }

    -- The mavlink functions of lua_bindings.cpp: `:` or `.` access, a receive queue of
    -- 0..25 messages and 0..25 message ids, only registered ids queued.
    local function mavlink_args(...)
        if select(1, ...) == env.mavlink then
            return select(2, ...)
        end
        return ...
    end
    env.mavlink = {}
    env.mavlink.init = function(...)
        check_count("mavlink:init", 2, mavlink_args(...))
        local depth, ids = mavlink_args(...)
        depth = check_integer("mavlink:init", depth, 0, 25)
        ids = check_integer("mavlink:init", ids, 0, 25)
        if sim.queue_depth == nil then
            sim.queue_depth = depth
            sim.rx_ids = { size = ids }
        end
    end
    env.mavlink.register_rx_msgid = function(...)
        check_count("mavlink:register_rx_msgid", 1, mavlink_args(...))
        local id = check_integer("mavlink:register_rx_msgid", mavlink_args(...), 0, (1 << 24) - 1)
        local registered = sim.rx_ids or { size = 0 }
        for _, known in ipairs(registered) do
            if known == id then
                return false
            end
        end
        if #registered >= registered.size then
            error("mavlink:register_rx_msgid: no registrations free", 2)
        end
        registered[#registered + 1] = id
        return true
    end
    env.mavlink.receive_chan = function(...)
        check_count("mavlink:receive_chan", 0, mavlink_args(...))
        if sim.queue_depth == nil then
            error("mavlink:receive_chan: RX not initialized", 2)
        end
        local item = table.remove(sim.queue, 1)
        if item then
            return item.structure, 0, uint32(item.at)
        end
    end

    env.gcs = {
        send_text = function(...)
            check_count("gcs:send_text", 3, ...)
            local _, severity, text = ...
            severity = check_integer("gcs:send_text", severity, SEVERITY_EMERGENCY, SEVERITY_DEBUG)
            text = check_string("gcs:send_text", text)
            sim.texts[#sim.texts + 1] = { severity = severity, text = text, at = sim.now_ms }
        end,
    }
    env.vehicle = {
        get_mode = function(...)
            check_count("vehicle:get_mode", 1, ...)
            return sim.mode
        end,
        set_mode = function(...)
            check_count("vehicle:set_mode", 2, ...)
            local _, mode = ...
            mode = check_integer("vehicle:set_mode", mode, 0, 255)
            if sim.refused[mode] then
                return false
            end
            sim.mode = mode
            sim.mode_changes[#sim.mode_changes + 1] = { mode = mode, at = sim.now_ms }
            return true
        end,
    }
    env.arming = {
        is_armed = function(...)
            check_count("arming:is_armed", 1, ...)
            return sim.armed
        end,
    }

    local chunk = assert(load(chunk_source, "=" .. script_path, "t", env))
    local callback, delay = chunk()
    assert(type(callback) == "function" and type(delay) == "number" and delay > 0,
        "the script returns its update and period")
    sim.next_call_ms = delay
    sim.callback = callback
    return sim
end

-- What ArduPilot's MAVLink handler does with a received message (AP_Scripting::handle_message):
-- it queues it for the script if its id is registered and the queue has room.
local function deliver(sim, structure, msgid)
    if sim.queue_depth == nil or #sim.queue >= sim.queue_depth then
        return
    end
    for _, id in ipairs(sim.rx_ids) do
        if id == msgid then
            sim.queue[#sim.queue + 1] = { structure = structure, at = sim.now_ms }
            return
        end
    end
end

-- The mavlink_message_t a binding hands over: checksum, magic, len, incompat, compat, seq,
-- sysid, compid, msgid (3 bytes), payload, padded as the structure is.
local function message(msgid, sysid, compid, wide)
    local payload = string.pack("<I4BBBBB", 0, 18, 8, 0, 4, 3)
    local header
    if wide then
        header = string.pack("<I2BBBBBI4BI3", 0, 0xFD, #payload, 0, 0, 0, sysid, compid, msgid)
    else
        header = string.pack("<I2BBBBBBBI3", 0, 0xFD, #payload, 0, 0, 0, sysid, compid, msgid)
    end
    local length = wide and 298 or 291
    return header .. payload .. string.rep("\0", length - #header - #payload)
end

-- The structure ArduPilot (narrow layout) builds from a wire frame: the checksum (the two bytes
-- after the payload) first, then the wire header and the payload.
local function structure_from_frame(frame)
    local payload_length = string.byte(frame, 2)
    local checksum = string.sub(frame, 11 + payload_length, 12 + payload_length)
    local body = string.sub(frame, 1, 10 + payload_length)
    local structure = checksum .. body
    return structure .. string.rep("\0", 291 - #structure)
end

local function companion_heartbeat(sim, options)
    options = options or {}
    local msgid = options.msgid or HEARTBEAT
    deliver(sim, message(msgid, options.sysid or OWN_SYSID, options.compid or 191, options.wide), msgid)
end

-- Runs the scheduler to `until_ms`; `beat_until_ms` sends a companion heartbeat every second
-- before it (sarpilot's rate).
local function run(sim, until_ms, beat_until_ms, beat_options)
    while sim.next_call_ms <= until_ms do
        sim.now_ms = sim.next_call_ms
        if beat_until_ms and sim.now_ms < beat_until_ms and sim.now_ms % 1000 == 0 then
            companion_heartbeat(sim, beat_options)
        end
        local callback, delay = sim.callback()
        assert(type(callback) == "function" and delay > 0, "the update reschedules itself")
        sim.callback = callback
        sim.next_call_ms = sim.now_ms + delay
    end
end

local function texts_matching(sim, pattern)
    local found = {}
    for _, t in ipairs(sim.texts) do
        if t.text:find(pattern) then found[#found + 1] = t end
    end
    return found
end

local function no_error_texts(sim)
    for _, t in ipairs(sim.texts) do
        assert(not t.text:find("script:"), "the script raised an error: " .. t.text)
    end
end

local tests = {}

tests["parameters and the heartbeat subscription are set up"] = function(release)
    local sim = vehicle_with_script(release)
    assert(sim.params.SARC_ENABLE == 1 and sim.params.SARC_TIMEOUT == 5)
    assert(sim.params.SARC_ACTION == 0 and sim.params.SARC_BRAKE_S == 3)
    assert(sim.params.SARC_COMPID == 191)
    assert(#sim.rx_ids == 1 and sim.rx_ids[1] == HEARTBEAT, "HEARTBEAT registered")
    assert(sim.queue_depth >= 1, "a receive queue")
    assert(#texts_matching(sim, "loaded") == 1)
    no_error_texts(sim)
end

tests["the engine lacks the other releases' system id parameter"] = function(release)
    local sim = vehicle_with_script(release)
    local own = RELEASES[release].system_id_parameter
    for _, name in ipairs({ "MAV_SYSID", "SYSID_THISMAV" }) do
        local value = sim.params[name]
        assert((name == own) == (value ~= nil), name .. " on " .. release .. ": " .. tostring(value))
    end
end

tests["the vehicle's own system id is read from its release's parameter"] = function(release)
    local own = RELEASES[release].system_id_parameter
    local sim = vehicle_with_script(release, { params = { [own] = 42 } })
    -- heartbeats from component 191 of system 1, which is not this vehicle, do not count
    run(sim, 10000, 10000, { sysid = 1 })
    assert(#sim.mode_changes == 0, "another system's companion was heard")
    run(sim, 20000, 20000, { sysid = 42 })
    run(sim, 40000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].at >= 24000 and sim.mode_changes[1].at <= 24100,
        "the companion of system 42 was not heard")
    no_error_texts(sim)
end

tests["MAV_SYSID is read before SYSID_THISMAV"] = function(release)
    local sim = vehicle_with_script(release, { params = { MAV_SYSID = 7, SYSID_THISMAV = 3 } })
    run(sim, 10000, 10000, { sysid = 7 })
    run(sim, 30000)
    assert(#sim.mode_changes == 1, "the companion of system 7 (MAV_SYSID) was not heard")
end

tests["without a system id parameter the script says so, once, and does nothing"] = function(release)
    local own = RELEASES[release].system_id_parameter
    local sim = vehicle_with_script(release, { params = { [own] = false } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 0)
    local said = texts_matching(sim, "MAV_SYSID")
    assert(#said == 1 and said[1].severity <= 3, "one error text naming the parameters")
    no_error_texts(sim)
end

tests["a silent companion in GUIDED gets an RTL after SARC_TIMEOUT, once, with a critical text"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1, "one switch, got " .. #sim.mode_changes)
    local change = sim.mode_changes[1]
    assert(change.mode == RTL)
    -- last beat at 19 000 ms, 5 s timeout, 100 ms period
    assert(change.at >= 24000 and change.at <= 24100, "switched at " .. change.at)
    local said = texts_matching(sim, "companion silent 5%.%d s, RTL")
    assert(#said == 1 and said[1].severity == 2, "one critical STATUSTEXT")
    no_error_texts(sim)
end

tests["sarpilot's own heartbeat is recognised"] = function(release)
    local sim = vehicle_with_script(release)
    for second = 1, 10 do
        deliver(sim, structure_from_frame(sarpilot_frame), string.unpack("<I3", sarpilot_frame, 8))
        run(sim, second * 1000)
    end
    run(sim, 30000)
    -- the last beat is read at 9.1 s
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].at >= 14000 and sim.mode_changes[1].at <= 14200,
        "sarpilot's heartbeat was not taken for the companion's")
end

tests["SARC_TIMEOUT sets the wait"] = function(release)
    local sim = vehicle_with_script(release, { params = { SARC_TIMEOUT = 12 } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].at >= 31000 and sim.mode_changes[1].at <= 31100)
end

tests["a restart shorter than the timeout does nothing"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 20000, 20000)
    -- the last beat at 19 s, the next at 23 s: four silent seconds (a daemon restarted by
    -- systemd), less than the 5 s timeout
    run(sim, 22000)
    run(sim, 60000, 60001)
    assert(#sim.mode_changes == 0)
end

tests["a pilot's mode is left alone"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 20000, 20000)
    sim.mode = LOITER
    run(sim, 60000)
    assert(#sim.mode_changes == 0)
end

tests["a disarmed copter is left alone"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 20000, 20000)
    sim.armed = false
    run(sim, 60000)
    assert(#sim.mode_changes == 0)
end

tests["nothing happens before the companion is first heard"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 120000)
    assert(#sim.mode_changes == 0)
end

tests["SARC_ENABLE 0 turns it off"] = function(release)
    local sim = vehicle_with_script(release, { params = { SARC_ENABLE = 0 } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 0)
end

tests["heartbeats of other components, other systems and other messages do not count"] = function(release)
    for _, other in ipairs({ { compid = 1 }, { compid = 190 }, { sysid = 2 }, { msgid = ATTITUDE } }) do
        local sim = vehicle_with_script(release)
        run(sim, 10000, 10000)
        -- the companion stops; only the other sender goes on
        run(sim, 60000, 60000, other)
        assert(#sim.mode_changes == 1 and sim.mode_changes[1].at <= 15100,
            "switched despite the other sender's messages")
    end
end

tests["the structure with 32-bit system ids is read too"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 10000, 10000, { wide = true })
    run(sim, 12000)
    assert(#sim.mode_changes == 0, "the wide heartbeats were counted")
    run(sim, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].at >= 14000 and sim.mode_changes[1].at <= 14100)
end

tests["short or garbled messages are ignored without an error"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 10000, 10000)
    -- not what the engine hands over, but the script must survive it
    sim.queue[#sim.queue + 1] = { structure = "", at = sim.now_ms }
    sim.queue[#sim.queue + 1] = { structure = "\1\2\3", at = sim.now_ms }
    run(sim, 20000)
    assert(#sim.mode_changes == 1)
    no_error_texts(sim)
end

tests["a pilot who takes back GUIDED after the RTL is not fought; a new heartbeat re-arms"] = function(release)
    local sim = vehicle_with_script(release)
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1)
    sim.mode = GUIDED
    run(sim, 90000)
    assert(#sim.mode_changes == 1, "switched twice on one loss")
    -- the companion comes back, then dies again
    run(sim, 100000, 100000)
    assert(#texts_matching(sim, "companion heard again") == 1)
    run(sim, 130000)
    assert(#sim.mode_changes == 2 and sim.mode_changes[2].mode == RTL)
    assert(sim.mode_changes[2].at >= 104000 and sim.mode_changes[2].at <= 104100)
end

tests["SARC_ACTION 1 brakes for SARC_BRAKE_S, then RTL"] = function(release)
    local sim = vehicle_with_script(release, { params = { SARC_ACTION = 1, SARC_BRAKE_S = 4 } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 2, "got " .. #sim.mode_changes .. " switches")
    assert(sim.mode_changes[1].mode == BRAKE and sim.mode_changes[2].mode == RTL)
    local braked = sim.mode_changes[2].at - sim.mode_changes[1].at
    assert(braked >= 4000 and braked <= 4100, "braked for " .. braked .. " ms")
    assert(#texts_matching(sim, "BRAKE then RTL") == 1 and #texts_matching(sim, "braked, RTL") == 1)
end

tests["a pilot who leaves BRAKE keeps control"] = function(release)
    local sim = vehicle_with_script(release, { params = { SARC_ACTION = 1 } })
    run(sim, 25000, 20000)
    assert(sim.mode == BRAKE)
    sim.mode = LOITER
    run(sim, 60000)
    assert(#sim.mode_changes == 1 and sim.mode == LOITER)
end

tests["BRAKE refused: RTL straight away"] = function(release)
    local sim = vehicle_with_script(release, { params = { SARC_ACTION = 1 }, refused = { [BRAKE] = true } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].mode == RTL)
end

tests["RTL refused (no home, no GPS): LAND"] = function(release)
    local sim = vehicle_with_script(release, { refused = { [RTL] = true } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].mode == LAND)
    assert(#texts_matching(sim, "RTL refused, LAND") == 1)
end

tests["RTL and LAND refused: said once, tried again every period"] = function(release)
    local sim = vehicle_with_script(release, { refused = { [RTL] = true, [LAND] = true } })
    run(sim, 30000, 20000)
    assert(#sim.mode_changes == 0)
    assert(#texts_matching(sim, "RTL and LAND refused") == 1)
    sim.refused[LAND] = false
    run(sim, 30100)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].mode == LAND)
end

local releases = { table.unpack(arg, 3) }
if #releases == 0 then
    releases = { "4.5", "4.6", "4.7" }
end
local names = {}
for name in pairs(tests) do names[#names + 1] = name end
table.sort(names)
local passed, failed = 0, 0
for _, release in ipairs(releases) do
    assert(RELEASES[release], "unknown release " .. release)
    print("ArduPilot " .. release .. " (" .. RELEASES[release].checked .. ")")
    for _, name in ipairs(names) do
        local ok, err = pcall(tests[name], release)
        if ok then
            passed = passed + 1
            print("ok     " .. release .. " " .. name)
        else
            failed = failed + 1
            print("FAILED " .. release .. " " .. name .. ": " .. tostring(err))
        end
    end
end
print(string.format("%d passed, %d failed", passed, failed))
os.exit(failed == 0 and 0 or 1)
