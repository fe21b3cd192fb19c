"""An independent ground station (pymavlink) against `sarpilot vehicle-sim`: it arms the
simulated autopilot and reads its telemetry.

Usage: ground_station.py PORT. Prints one JSON object with what it saw.
"""
import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

port = int(sys.argv[1])
mav = mavutil.mavlink_connection(
    f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
)
seen = {}
result = {"autopilot": None, "armed": False, "arm_result": None, "telemetry": seen}


def beat():
    mav.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


deadline = time.time() + 20
last_beat = 0.0
gps_ok = False
# A ground station arms once the autopilot says its pre-arm checks pass (QGroundControl's
# "Ready To Fly"): the SYS_STATUS health bit, as PX4 and ArduPilot set it.
prearm_ok = False
arm_sent = 0.0
while time.time() < deadline:
    if time.time() - last_beat > 0.5:
        beat()
        last_beat = time.time()
    msg = mav.recv_match(blocking=True, timeout=0.1)
    if msg is None:
        continue
    kind = msg.get_type()
    if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
        result["autopilot"] = msg.autopilot
        if msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            result["armed"] = True
    elif kind == "GPS_RAW_INT":
        gps_ok = msg.fix_type >= 3
    elif kind == "GLOBAL_POSITION_INT":
        seen["lat"] = msg.lat / 1e7
        seen["lon"] = msg.lon / 1e7
    elif kind == "SYS_STATUS":
        seen["battery_remaining"] = msg.battery_remaining
        prearm_ok = bool(msg.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK)
    elif kind == "LOCAL_POSITION_NED":
        seen["local_z"] = msg.z
    elif kind == "COMMAND_ACK" and msg.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        result["arm_result"] = msg.result
    if gps_ok and prearm_ok and result["arm_result"] is None and time.time() - arm_sent > 1.0:
        mav.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        arm_sent = time.time()
    if result["armed"] and len(seen) >= 4:
        break

print(json.dumps(result))
