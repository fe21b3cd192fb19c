"""An independent ground station (pymavlink) that uploads a geofence to the autopilot as
QGroundControl's Plan view does: MISSION_COUNT with mission_type FENCE, one MISSION_ITEM_INT
(MAV_FRAME_GLOBAL) for each MISSION_REQUEST or MISSION_REQUEST_INT, until MISSION_ACK.

Usage: fence_ground_station.py PORT ITEMS, ITEMS a JSON list of [command, param1, lat, lon];
an empty list sends MISSION_CLEAR_ALL instead. Prints one JSON object: the MISSION_ACK's
result and opaque_id, the requests seen (name and seq), and the autopilot's STATUSTEXTs.
"""
import json
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

FENCE = mavutil.mavlink.MAV_MISSION_TYPE_FENCE
port = int(sys.argv[1])
items = json.loads(sys.argv[2])
mav = mavutil.mavlink_connection(
    f"udpout:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
)
result = {"ack": None, "opaque_id": None, "requests": [], "texts": []}


def beat():
    mav.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def start():
    if items:
        mav.mav.mission_count_send(1, 1, len(items), FENCE)
    else:
        mav.mav.mission_clear_all_send(1, 1, FENCE)


# The autopilot's telemetry port answers whoever it heard last: speak first.
beat()
deadline = time.time() + 20
last_start = 0.0
while time.time() < deadline and result["ack"] is None:
    if not result["requests"] and time.time() - last_start > 1.0:
        # QGroundControl sends MISSION_COUNT again when no request comes.
        beat()
        start()
        last_start = time.time()
    msg = mav.recv_match(blocking=True, timeout=0.1)
    if msg is None or msg.get_srcComponent() != 1:
        continue
    kind = msg.get_type()
    if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT") and msg.mission_type == FENCE:
        result["requests"].append([kind, msg.seq])
        command, param1, lat, lon = items[msg.seq]
        mav.mav.mission_item_int_send(
            1, 1, msg.seq, mavutil.mavlink.MAV_FRAME_GLOBAL, command, 0, 1,
            param1, 0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0, FENCE,
        )
    elif kind == "MISSION_ACK" and msg.mission_type == FENCE:
        result["ack"] = msg.type
        result["opaque_id"] = getattr(msg, "opaque_id", None)
    elif kind == "STATUSTEXT":
        result["texts"].append(msg.text)

print(json.dumps(result))
