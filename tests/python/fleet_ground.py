"""A ground station on the fleet bus, in Python with eclipse-zenoh: it reads the drones'
messages and sends them an observer report, signed as the fleet's key asks, plus one
signed with a wrong key that every drone must refuse.

Usage: fleet_ground.py FLEET KEY_HEX ENDPOINT LAT LON HEADING DRONES [MODE]
MODE "peer" (the default) listens on ENDPOINT for the drones; "client" connects to a
router there (`sarpilot fleet router`), as a ground station on the router's host would.
Prints one JSON line per message heard ({"key": ..., "message": ...}) and "ready" once
every drone's status has been heard; sends the reports when a line arrives on stdin, then
prints "sent"; exits after a drone's survivor, a detection confirmed (or after 120 s).
"""

import hashlib
import hmac
import json
import sys
import threading
import time

import zenoh

fleet, key_hex, endpoint, lat, lon, heading, drones = sys.argv[1:8]
mode = sys.argv[8] if len(sys.argv) > 8 else "peer"
key = bytes.fromhex(key_hex)
drones = int(drones)

if mode == "client":
    where = {"connect": {"endpoints": [endpoint]}}
else:
    where = {"listen": {"endpoints": [endpoint]}}
config = zenoh.Config.from_json5(json.dumps({
    "mode": mode,
    **where,
    "scouting": {"multicast": {"enabled": False}},
}))
session = zenoh.open(config)

heard = set()
found = threading.Event()
lock = threading.Lock()


def on_sample(sample):
    message = json.loads(sample.payload.to_bytes())
    with lock:
        print(json.dumps({"key": str(sample.key_expr), "message": message}), flush=True)
    body = message["body"]
    if "status" in body:
        heard.add(message["from"]["drone"])
    if body.get("detection", {}).get("state") == "confirmed":
        found.set()


subscriber = session.declare_subscriber(f"sarpilot/{fleet}/**", on_sample)

deadline = time.time() + 60
while len(heard) < drones and time.time() < deadline:
    time.sleep(0.1)
with lock:
    print("ready", flush=True)
sys.stdin.readline()


epoch = int(time.time() * 1e6)


def put_report(sign_with, seq):
    envelope = {
        "version": 3,
        "fleet": fleet,
        "from": {"ground": "python"},
        "epoch": epoch,
        "seq": seq,
        "sent_unix_s": time.time(),
        "body": {"report": {
            "time_unix_s": time.time(),
            "observer_id": 7,
            "sequence": seq,
            "lat_deg": float(lat),
            "lon_deg": float(lon),
            "heading_deg": float(heading),
            "speed_mps": None,
            "position_sigma_m": None,
            "heading_sigma_deg": None,
        }},
    }
    payload = json.dumps(envelope).encode()
    tag = hmac.new(sign_with, payload, hashlib.sha256).hexdigest()
    session.put(f"sarpilot/{fleet}/ground/python/report", payload, attachment=tag.encode())


put_report(bytes(32), 1)  # the wrong key: refused and counted
put_report(key, 2)
with lock:
    print("sent", flush=True)
found.wait(120)
time.sleep(0.5)
subscriber.undeclare()
session.close()
