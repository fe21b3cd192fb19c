"""An independent MAVLink peer (pymavlink) playing an ArduCopter with default stream rates:
it sends HEARTBEAT and nothing else unless asked, as ArduPilot's SRn_*/MAVn_* = 0 make it,
and answers commands with COMMAND_ACK. It never sends the messages it is asked for, so a
companion that checks what arrives must ask again.

Usage: silent_ardupilot.py PORT SECONDS. Prints one JSON object: the commands it received,
each with the time since start, its id and params.
"""
import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

port, seconds = int(sys.argv[1]), float(sys.argv[2])
mav = mavutil.mavlink_connection(
    f"udpin:127.0.0.1:{port}", source_system=1, source_component=1, dialect="ardupilotmega"
)
GUIDED = 4
commands = []
start = time.time()
last_beat = 0.0
while time.time() - start < seconds:
    now = time.time()
    if now - last_beat >= 1.0:
        mav.mav.heartbeat_send(
            mavutil.mavlink.MAV_TYPE_QUADROTOR,
            mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            GUIDED,
            mavutil.mavlink.MAV_STATE_STANDBY,
        )
        last_beat = now
    msg = mav.recv_match(blocking=True, timeout=0.05)
    if msg is None or msg.get_type() != "COMMAND_LONG":
        continue
    commands.append({
        "t": now - start,
        "command": msg.command,
        "param1": msg.param1,
        "param2": msg.param2,
        "source_component": msg.get_srcComponent(),
    })
    mav.mav.command_ack_send(msg.command, mavutil.mavlink.MAV_RESULT_ACCEPTED)

print(json.dumps({"commands": commands}))
