-- Tests of deploy/ardupilot/sarpilot_companion_loss.lua under a stock Lua interpreter. The
-- ArduPilot bindings the script uses (param, mavlink, gcs, vehicle, arming, millis) are
-- stubbed here with the behaviour ArduPilot documents for them; the scheduler is this file's
-- loop calling the returned function after the returned delay.
--
-- Usage: lua5.4 companion_loss.lua path/to/sarpilot_companion_loss.lua HEARTBEAT_HEX
-- HEARTBEAT_HEX: a MAVLink 2 HEARTBEAT frame as sarpilot sends it, in hex.

local script_path = assert(arg[1], "usage: companion_loss.lua SCRIPT HEARTBEAT_HEX")
local sarpilot_frame = assert(arg[2], "usage: companion_loss.lua SCRIPT HEARTBEAT_HEX")
    :gsub("%x%x", function(byte) return string.char(tonumber(byte, 16)) end)
local chunk_source = assert(io.open(script_path)):read("a")

local GUIDED, LOITER, RTL, LAND, BRAKE = 4, 5, 6, 9, 17
local HEARTBEAT, ATTITUDE = 0, 30
local OWN_SYSID = 1

-- One vehicle with the script loaded; `options` overrides parameters and refusals.
local function vehicle_with_script(options)
    options = options or {}
    local sim = {
        now_ms = 0,
        mode = GUIDED,
        armed = true,
        queue = {},
        texts = {},
        mode_changes = {},
        refused = options.refused or {},
        params = { SYSID_THISMAV = OWN_SYSID },
        tables = {},
        registered = {},
    }

    local env = setmetatable({}, { __index = _G })
    env.millis = function()
        local now = sim.now_ms
        return { toint = function() return now end }
    end
    env.param = {
        add_table = function(_, key, prefix, count)
            sim.tables[key] = { prefix = prefix, count = count }
            return true
        end,
        add_param = function(_, key, index, name, default)
            local t = assert(sim.tables[key], "add_param before add_table")
            assert(index >= 1 and index <= t.count, "parameter index out of the table")
            local full = t.prefix .. name
            assert(#full <= 16, "ArduPilot parameter names are at most 16 characters: " .. full)
            if sim.params[full] == nil then
                sim.params[full] = default
            end
            return true
        end,
        get = function(_, name) return sim.params[name] end,
    }
    for name, value in pairs(options.params or {}) do
        sim.params[name] = value
    end
    env.mavlink = {
        init = function(_, depth, ids) sim.queue_depth = depth; sim.rx_ids = ids end,
        register_rx_msgid = function(_, id) sim.registered[id] = true; return true end,
        receive_chan = function(_)
            local item = table.remove(sim.queue, 1)
            if item then return item, 0, sim.now_ms end
            return nil
        end,
    }
    env.gcs = {
        send_text = function(_, severity, text)
            sim.texts[#sim.texts + 1] = { severity = severity, text = text, at = sim.now_ms }
        end,
    }
    env.vehicle = {
        get_mode = function(_) return sim.mode end,
        set_mode = function(_, mode)
            if sim.refused[mode] then return false end
            sim.mode = mode
            sim.mode_changes[#sim.mode_changes + 1] = { mode = mode, at = sim.now_ms }
            return true
        end,
    }
    env.arming = { is_armed = function(_) return sim.armed end }

    local chunk = assert(load(chunk_source, "=" .. script_path, "t", env))
    local callback, delay = chunk()
    assert(type(callback) == "function" and delay > 0, "the script returns its update and period")
    sim.next_call_ms = delay
    sim.callback = callback
    return sim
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
    sim.queue[#sim.queue + 1] = message(
        options.msgid or HEARTBEAT,
        options.sysid or OWN_SYSID,
        options.compid or 191,
        options.wide
    )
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

tests["parameters and the heartbeat subscription are set up"] = function()
    local sim = vehicle_with_script()
    assert(sim.params.SARC_ENABLE == 1 and sim.params.SARC_TIMEOUT == 5)
    assert(sim.params.SARC_ACTION == 0 and sim.params.SARC_BRAKE_S == 3)
    assert(sim.params.SARC_COMPID == 191)
    assert(sim.registered[HEARTBEAT], "HEARTBEAT registered")
    assert(sim.queue_depth >= 1 and sim.queue_depth <= 25, "ArduPilot takes a queue of 0..25")
    assert(#texts_matching(sim, "loaded") == 1)
end

tests["a silent companion in GUIDED gets an RTL after SARC_TIMEOUT, once, with a critical text"] = function()
    local sim = vehicle_with_script()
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

tests["sarpilot's own heartbeat is recognised"] = function()
    local sim = vehicle_with_script()
    for second = 1, 10 do
        sim.queue[#sim.queue + 1] = structure_from_frame(sarpilot_frame)
        run(sim, second * 1000)
    end
    run(sim, 30000)
    -- the last beat is read at 9.1 s
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].at >= 14000 and sim.mode_changes[1].at <= 14200,
        "sarpilot's heartbeat was not taken for the companion's")
end

tests["SARC_TIMEOUT sets the wait"] = function()
    local sim = vehicle_with_script({ params = { SARC_TIMEOUT = 12 } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].at >= 31000 and sim.mode_changes[1].at <= 31100)
end

tests["a restart shorter than the timeout does nothing"] = function()
    local sim = vehicle_with_script()
    run(sim, 20000, 20000)
    -- the last beat at 19 s, the next at 23 s: four silent seconds (a daemon restarted by
    -- systemd), less than the 5 s timeout
    run(sim, 22000)
    run(sim, 60000, 60001)
    assert(#sim.mode_changes == 0)
end

tests["a pilot's mode is left alone"] = function()
    local sim = vehicle_with_script()
    run(sim, 20000, 20000)
    sim.mode = LOITER
    run(sim, 60000)
    assert(#sim.mode_changes == 0)
end

tests["a disarmed copter is left alone"] = function()
    local sim = vehicle_with_script()
    run(sim, 20000, 20000)
    sim.armed = false
    run(sim, 60000)
    assert(#sim.mode_changes == 0)
end

tests["nothing happens before the companion is first heard"] = function()
    local sim = vehicle_with_script()
    run(sim, 120000)
    assert(#sim.mode_changes == 0)
end

tests["SARC_ENABLE 0 turns it off"] = function()
    local sim = vehicle_with_script({ params = { SARC_ENABLE = 0 } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 0)
end

tests["heartbeats of other components, other systems and other messages do not count"] = function()
    for _, other in ipairs({ { compid = 1 }, { compid = 190 }, { sysid = 2 }, { msgid = ATTITUDE } }) do
        local sim = vehicle_with_script()
        run(sim, 10000, 10000)
        -- the companion stops; only the other sender goes on
        run(sim, 60000, 60000, other)
        assert(#sim.mode_changes == 1 and sim.mode_changes[1].at <= 15100,
            "switched despite the other sender's messages")
    end
end

tests["the structure with 32-bit system ids is read too"] = function()
    local sim = vehicle_with_script()
    run(sim, 10000, 10000, { wide = true })
    run(sim, 12000)
    assert(#sim.mode_changes == 0, "the wide heartbeats were counted")
    run(sim, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].at >= 14000 and sim.mode_changes[1].at <= 14100)
end

tests["short or garbled messages are ignored without an error"] = function()
    local sim = vehicle_with_script()
    run(sim, 10000, 10000)
    sim.queue[#sim.queue + 1] = ""
    sim.queue[#sim.queue + 1] = "\1\2\3"
    run(sim, 20000)
    assert(#sim.mode_changes == 1)
    no_error_texts(sim)
end

tests["a pilot who takes back GUIDED after the RTL is not fought; a new heartbeat re-arms"] = function()
    local sim = vehicle_with_script()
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

tests["SARC_ACTION 1 brakes for SARC_BRAKE_S, then RTL"] = function()
    local sim = vehicle_with_script({ params = { SARC_ACTION = 1, SARC_BRAKE_S = 4 } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 2, "got " .. #sim.mode_changes .. " switches")
    assert(sim.mode_changes[1].mode == BRAKE and sim.mode_changes[2].mode == RTL)
    local braked = sim.mode_changes[2].at - sim.mode_changes[1].at
    assert(braked >= 4000 and braked <= 4100, "braked for " .. braked .. " ms")
    assert(#texts_matching(sim, "BRAKE then RTL") == 1 and #texts_matching(sim, "braked, RTL") == 1)
end

tests["a pilot who leaves BRAKE keeps control"] = function()
    local sim = vehicle_with_script({ params = { SARC_ACTION = 1 } })
    run(sim, 25000, 20000)
    assert(sim.mode == BRAKE)
    sim.mode = LOITER
    run(sim, 60000)
    assert(#sim.mode_changes == 1 and sim.mode == LOITER)
end

tests["BRAKE refused: RTL straight away"] = function()
    local sim = vehicle_with_script({ params = { SARC_ACTION = 1 }, refused = { [BRAKE] = true } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].mode == RTL)
end

tests["RTL refused (no home, no GPS): LAND"] = function()
    local sim = vehicle_with_script({ refused = { [RTL] = true } })
    run(sim, 60000, 20000)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].mode == LAND)
    assert(#texts_matching(sim, "RTL refused, LAND") == 1)
end

tests["RTL and LAND refused: said once, tried again every period"] = function()
    local sim = vehicle_with_script({ refused = { [RTL] = true, [LAND] = true } })
    run(sim, 30000, 20000)
    assert(#sim.mode_changes == 0)
    assert(#texts_matching(sim, "RTL and LAND refused") == 1)
    sim.refused[LAND] = false
    run(sim, 30100)
    assert(#sim.mode_changes == 1 and sim.mode_changes[1].mode == LAND)
end

local names = {}
for name in pairs(tests) do names[#names + 1] = name end
table.sort(names)
local failed = 0
for _, name in ipairs(names) do
    local ok, err = pcall(tests[name])
    if ok then
        print("ok     " .. name)
    else
        failed = failed + 1
        print("FAILED " .. name .. ": " .. tostring(err))
    end
end
print(string.format("%d passed, %d failed", #names - failed, failed))
os.exit(failed == 0 and 0 or 1)
