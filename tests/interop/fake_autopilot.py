"""An independent MAVLink peer (pymavlink) playing a PX4 autopilot against sarpilot.

Usage: fake_autopilot.py PORT SECONDS. Prints one JSON object: our heartbeat's fields and
the SET_POSITION_TARGET_LOCAL_NED messages it recorded.
"""
import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

port, seconds = int(sys.argv[1]), float(sys.argv[2])
mav = mavutil.mavlink_connection(
    f"udpin:127.0.0.1:{port}", source_system=1, source_component=1, dialect="common"
)
result = {"heartbeat": None, "setpoints": [], "errors": []}

deadline = time.time() + 10
while result["heartbeat"] is None and time.time() < deadline:
    msg = mav.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
    if msg is not None:
        result["heartbeat"] = {
            "type": msg.type,
            "autopilot": msg.autopilot,
            "system": msg.get_srcSystem(),
            "component": msg.get_srcComponent(),
            "mavlink2": msg.get_header().mlen is not None and mav.WIRE_PROTOCOL_VERSION == "2.0",
        }

start = time.time()
last_beat = 0.0
while time.time() - start < seconds:
    now = time.time()
    if now - last_beat >= 0.5:
        mav.mav.heartbeat_send(
            mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3
        )
        last_beat = now
    msg = mav.recv_match(blocking=True, timeout=0.05)
    if msg is None:
        continue
    if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
        result["setpoints"].append({
            "t": time.time(),
            "frame": msg.coordinate_frame,
            "type_mask": msg.type_mask,
            "x": msg.x, "y": msg.y, "z": msg.z,
            "target_system": msg.target_system,
            "target_component": msg.target_component,
        })
    elif msg.get_type() == "BAD_DATA":
        result["errors"].append(str(msg))

print(json.dumps(result))
