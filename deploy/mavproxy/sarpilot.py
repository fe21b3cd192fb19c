"""sarpilot for MAVProxy: send observer reports and start, abort or resume the search from the
ground station, and see the drone's search status on the console.

Load it with the folder that holds this file on PYTHONPATH (the package installs it to
/usr/share/sarpilot/mavproxy; in the source tree it is deploy/mavproxy):

    PYTHONPATH=/usr/share/sarpilot/mavproxy mavproxy.py --master=... --cmd="module load sarpilot"

Commands:

    sar report LAT LON HEADING [SPEED]   a survivor at LAT LON, moving toward HEADING (deg)
    sar report here HEADING [SPEED]      ... at the map's last click (or `click LAT LON`)
    sar start | abort | resume           operator commands
    sar reload                           read the search area again (the fence or the file)
    sar confirm ID | reject ID           answer the drone's question about detection ID
    sar status                           the latest search status
    sar set observer N                   the observer id reports carry (default 1)
    sar set system N                     the drone's system id (default: the first heard)

Reports go as COMMAND_INT MAV_CMD_USER_1 to component 191 and are repeated until the drone
acknowledges them (it answers a repeat as it answered the first), and again a second after a
TEMPORARILY_REJECTED (the drone's rate limit: one report per observer a second). Every answer
is printed as the drone gave it, ACCEPTED only when the mission acted, with the reason of a
refusal (the drone's "refused: ..." STATUSTEXT just before its ACK).

A detection the drone asks about (SAR_DETECTION: id, position, uncertainty, class,
confidence) is printed with the commands that answer it. Signing is MAVProxy's own
(`signing key PASSPHRASE`): the drone's key file holds sha256(PASSPHRASE) in hex.

The status comes from SEARCH_STATUS (the drone's own radio link, sarpilot's dialect, generated
here with mavgen from sarpilot.xml) or from the NAMED_VALUE_INT values SAR_PHASE, SAR_CELLS,
SAR_RPT_OK, SAR_RPT_NO, SAR_AREA (m2), SAR_ACELLS, SAR_DET (the detection asked about) and
SAR_FOUND (survivors confirmed), routed by the autopilot. Each change of phase is printed.
"""

import hashlib
import importlib.util
import math
import os
import sys
import tempfile
import time

from pymavlink import mavutil
from MAVProxy.modules.lib import mp_module, mp_settings

SARPILOT_COMPONENT = 191
OPERATOR_COMMANDS = {"start": 1, "abort": 2, "resume": 3, "reload": 4}
ANSWERS = {"confirm": 5, "reject": 6}
DETECTION_CLASSES = {0: "person", 1: "hot spot"}
# A command unacknowledged this long is sent again, at most this often.
RESEND_AFTER_S = 1.0
MAX_SENDS = 5
USAGE = "usage: sar <report LAT LON HEADING [SPEED] | report here HEADING [SPEED] | start | abort | resume | reload | confirm ID | reject ID | status | set NAME VALUE>"


def dialect_file():
    """sarpilot.xml: $SARPILOT_DIALECT, the package's copy, or the source tree's."""
    here = os.path.dirname(os.path.abspath(__file__))
    candidates = [
        os.environ.get("SARPILOT_DIALECT", ""),
        "/usr/share/sarpilot/mavlink/sarpilot.xml",
        os.path.join(here, "..", "..", "mavlink", "sarpilot.xml"),
    ]
    for path in candidates:
        if path and os.path.isfile(path):
            return os.path.normpath(path)
    return None


def load_dialect(xml):
    """pymavlink code for sarpilot's dialect, generated once per version of the file."""
    from pymavlink.generator import mavgen

    with open(xml, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()[:16]
    outdir = os.path.join(tempfile.gettempdir(), f"sarpilot-mavproxy-{os.getuid()}-{digest}")
    generated = os.path.join(outdir, "sarpilot_dialect.py")
    if not os.path.isfile(generated):
        os.makedirs(outdir, exist_ok=True)
        opts = mavgen.Opts(generated, wire_protocol="2.0", language="Python3", validate=False)
        # mavgen reports on stdout, which is the operator's console.
        stdout, sys.stdout = sys.stdout, open(os.devnull, "w")
        try:
            ok = mavgen.mavgen(opts, [xml])
        finally:
            sys.stdout.close()
            sys.stdout = stdout
        if not ok:
            raise RuntimeError(f"mavgen failed on {xml}")
    spec = importlib.util.spec_from_file_location("sarpilot_dialect", generated)
    dialect = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(dialect)
    return dialect


def parse_report(args, click):
    """(lat, lon, heading, speed) from `report` arguments, or an error message."""
    if args and args[0] == "here":
        if click is None:
            return "no map click yet: click the map, or `click LAT LON`"
        numbers = args[1:]
        lat_lon = list(click)
    else:
        numbers = args[2:]
        lat_lon = args[:2]
    if len(lat_lon) != 2 or not 1 <= len(numbers) <= 2:
        return USAGE
    try:
        lat, lon = (float(v) for v in lat_lon)
        heading = float(numbers[0])
        speed = float(numbers[1]) if len(numbers) == 2 else math.nan
    except ValueError:
        return USAGE
    if not (math.isfinite(lat) and -90 <= lat <= 90 and math.isfinite(lon) and -180 <= lon <= 180):
        return f"{lat} {lon} is not a position"
    if not (math.isfinite(heading) and 0 <= heading < 360):
        return f"heading {heading} is not in [0, 360)"
    if len(numbers) == 2 and not (math.isfinite(speed) and speed >= 0):
        return f"speed {speed} is not a speed"
    return lat, lon, heading, speed


class SarpilotModule(mp_module.MPModule):
    def __init__(self, mpstate):
        # Multi-vehicle: MAVProxy passes single-vehicle modules only what comes from the
        # autopilot it locked on to, and on sarpilot's own radio link there is none.
        super().__init__(mpstate, "sarpilot", "sarpilot search control", public=True, multi_vehicle=True)
        # system 0: the system of the first sarpilot heard.
        self.sar_settings = mp_settings.MPSettings([("observer", int, 1), ("system", int, 0)])
        self.add_command("sar", self.cmd_sar, "sarpilot search",
                         ["<report|start|abort|resume|reload|confirm|reject|status|set>"])
        self.search = {}
        self.phase_names = {}
        self.pending = None
        self.queue = []
        # The reason of the drone's latest refusal, for the ACK that follows it.
        self.refusal = None
        self.detections_told = set()
        self.dialect = None
        xml = dialect_file()
        if xml is None:
            print("sarpilot: sarpilot.xml not found (set SARPILOT_DIALECT): no SEARCH_STATUS, NAMED_VALUE_INT only")
            return
        try:
            self.dialect = load_dialect(xml)
        except Exception as e:  # a broken dialect file must not stop the ground station
            print(f"sarpilot: cannot use {xml}: {e}")
            return
        self.phase_names = {
            value: entry.name.replace("SARPILOT_PHASE_", "").lower().replace("_", " ")
            for value, entry in self.dialect.enums["SARPILOT_PHASE"].items()
            if entry.name.startswith("SARPILOT_PHASE_") and not entry.name.endswith("ENUM_END")
        }
        self.teach_master()

    def teach_master(self):
        """Adds SEARCH_STATUS and OBSERVER_REPORT to the dialect MAVProxy decodes with, so they
        arrive as messages instead of unknown ones."""
        if self.dialect is None:
            return
        for link in self.mpstate.mav_master:
            known = sys.modules[type(link.mav).__module__].mavlink_map
            for message in (self.dialect.MAVLink_search_status_message, self.dialect.MAVLink_observer_report_message,
                            self.dialect.MAVLink_sar_detection_message):
                known.setdefault(message.id, message)

    def cmd_sar(self, args):
        if not args:
            print(USAGE)
        elif args[0] == "report":
            self.cmd_report(args[1:])
        elif args[0] in OPERATOR_COMMANDS:
            self.send_command("operator " + args[0], mavutil.mavlink.MAV_CMD_USER_2,
                              [OPERATOR_COMMANDS[args[0]], 0, 0, 0], 0, 0)
        elif args[0] in ANSWERS:
            if len(args) != 2 or not args[1].isdigit() or not 1 <= int(args[1]) < 2 ** 24:
                print(f"usage: sar {args[0]} ID (the detection's id, as the drone told it)")
                return
            self.send_command(f"{args[0]} {int(args[1])}", mavutil.mavlink.MAV_CMD_USER_2,
                              [ANSWERS[args[0]], float(int(args[1])), 0, 0], 0, 0)
        elif args[0] == "status":
            print("sarpilot status: " + (self.status_line() if self.search else "none heard yet"))
        elif args[0] == "set":
            self.sar_settings.command(args[1:])
        else:
            print(USAGE)

    def cmd_report(self, args):
        parsed = parse_report(args, self.mpstate.click_location)
        if isinstance(parsed, str):
            print("sarpilot: " + parsed)
            return
        lat, lon, heading, speed = parsed
        observer = self.sar_settings.observer
        # param4 NaN: the drone numbers the reports of this observer itself.
        self.send_command(f"report {lat:.6f} {lon:.6f} heading {heading:g}", mavutil.mavlink.MAV_CMD_USER_1,
                          [heading, speed, float(observer), math.nan],
                          int(round(lat * 1e7)), int(round(lon * 1e7)))

    def send_command(self, what, command, params, x, y):
        if self.sar_settings.system == 0:
            print(f"sarpilot: {what}: no sarpilot heard yet (or `sar set system N`)")
            return
        # One command in flight at a time (their answers are told apart by command id only);
        # the rest wait their turn, in the order typed.
        self.queue.append({"what": what, "command": command, "params": params, "x": x, "y": y,
                           "sends": 0, "last": 0.0})
        if self.pending is None:
            self.send_next()

    def send_next(self):
        self.pending = self.queue.pop(0) if self.queue else None
        if self.pending is not None:
            self.send_pending()

    def send_pending(self):
        p = self.pending
        self.refusal = None
        p["sends"] += 1
        p["last"] = time.monotonic()
        self.master.mav.command_int_send(
            self.sar_settings.system, SARPILOT_COMPONENT, mavutil.mavlink.MAV_FRAME_GLOBAL, p["command"], 0, 0,
            p["params"][0], p["params"][1], p["params"][2], p["params"][3], p["x"], p["y"], 0.0)

    def idle_task(self):
        p = self.pending
        if p is None or time.monotonic() - p["last"] < RESEND_AFTER_S:
            return
        if p["sends"] >= MAX_SENDS:
            print(f"sarpilot: {p['what']}: no answer from the drone")
            self.send_next()
        else:
            self.send_pending()

    def mavlink_packet(self, m):
        kind = m.get_type()
        if m.get_srcComponent() != SARPILOT_COMPONENT or \
                self.sar_settings.system not in (0, m.get_srcSystem()):
            return
        # The drone is known from the first of its messages, whichever comes first: its status
        # may arrive before its heartbeat, and a command typed after the status must go.
        if self.sar_settings.system == 0:
            self.sar_settings.system = m.get_srcSystem()
            print(f"sarpilot: drone {m.get_srcSystem()} heard")
        if kind == "HEARTBEAT":
            # A link added after loading (`link add`) decodes our messages too.
            self.teach_master()
        elif kind == "SEARCH_STATUS":
            self.update_status(phase=m.phase, cells=m.cells_searched, accepted=m.reports_accepted,
                               rejected=m.reports_rejected, detections=m.detections,
                               area=getattr(m, "area", 0), area_cells=getattr(m, "area_cells", 0))
        elif kind == "NAMED_VALUE_INT":
            name = m.name.rstrip("\x00") if isinstance(m.name, str) else m.name
            key = {"SAR_PHASE": "phase", "SAR_CELLS": "cells", "SAR_RPT_OK": "accepted",
                   "SAR_RPT_NO": "rejected", "SAR_AREA": "area", "SAR_ACELLS": "area_cells",
                   "SAR_FOUND": "found"}.get(name)
            if key is not None:
                self.update_status(**{key: m.value})
            elif name == "SAR_DET" and m.value > 0 and m.value not in self.detections_told:
                self.detections_told.add(m.value)
                print(f"sarpilot: detection {m.value} asked about: sar confirm {m.value} | sar reject {m.value}")
        elif kind == "SAR_DETECTION":
            if m.id not in self.detections_told:
                self.detections_told.add(m.id)
                what = DETECTION_CLASSES.get(m.class_id, f"class {m.class_id}")
                print(f"sarpilot: detection {m.id}: {what} {m.confidence:.2f} at {m.lat / 1e7:.7f} {m.lon / 1e7:.7f} "
                      f"+-{m.uncertainty:.1f} m: sar confirm {m.id} | sar reject {m.id}")
        elif kind == "STATUSTEXT":
            text = m.text.rstrip("\x00") if isinstance(m.text, str) else str(m.text)
            if text.startswith("refused: "):
                self.refusal = text[len("refused: "):]
        elif kind == "COMMAND_ACK" and self.pending is not None and m.command == self.pending["command"]:
            result = mavutil.mavlink.enums["MAV_RESULT"].get(m.result)
            name = result.name.replace("MAV_RESULT_", "").lower() if result else str(m.result)
            reason = f" ({self.refusal})" if self.refusal and m.result != mavutil.mavlink.MAV_RESULT_ACCEPTED else ""
            self.refusal = None
            if m.result == mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED and self.pending["sends"] < MAX_SENDS:
                # Too soon after this observer's last report, say: the drone decides afresh
                # on the next send.
                print(f"sarpilot: {self.pending['what']}: {name}{reason}, sending again")
                self.pending["last"] = time.monotonic()
                return
            print(f"sarpilot: {self.pending['what']}: {name}{reason}")
            self.send_next()

    def update_status(self, **values):
        before = self.search.get("phase")
        self.search.update(values)
        line = self.status_line()
        self.console.set_status("SAR", "SAR: " + line, row=4)
        if self.search.get("phase") != before:
            print("sarpilot status: " + line)

    def status_line(self):
        s = self.search
        phase = s.get("phase")
        name = self.phase_names.get(phase, f"phase {phase}") if phase is not None else "phase ?"
        parts = [name, f"cells searched {s.get('cells', '?')}",
                 f"reports {s.get('accepted', '?')} accepted {s.get('rejected', '?')} rejected"]
        if "detections" in s:
            parts.append(f"detections {s['detections']}")
        if s.get("found"):
            parts.append(f"survivors found {s['found']}")
        if s.get("area"):
            parts.append(f"area {s['area'] / 1e6:.2f} km2 in {s.get('area_cells', '?')} cells")
        return ", ".join(parts)


def init(mpstate):
    return SarpilotModule(mpstate)
