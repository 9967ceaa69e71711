#!/usr/bin/env python3
"""A ground station's first minute with a new vehicle, as QGroundControl has it, against
marine-sitl's ground-station view (tests/ground_station.rs).

    python3 gcs_probe.py CONNECTION SECONDS

Sends its own HEARTBEAT (a GCS), waits for a vehicle's HEARTBEAT from component 1, asks what
QGroundControl asks (AUTOPILOT_VERSION, the parameter list, the mission/fence/rally lists, a
command the view does not do), listens for SECONDS, then prints one JSON object: what came
from the vehicle, per message type, with the last of each and the rates in wall time.
"""
import json
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def main() -> int:
    conn, seconds = sys.argv[1], float(sys.argv[2])
    m = mavutil.mavlink_connection(conn, source_system=255, source_component=190)
    mav = m.mav
    start = time.monotonic()
    vehicle = None
    while vehicle is None and time.monotonic() - start < 15:
        mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcComponent() == 1 and hb.type != mavutil.mavlink.MAV_TYPE_GCS:
            vehicle = hb
    if vehicle is None:
        print(json.dumps({"error": "no vehicle heartbeat"}))
        return 1
    sysid = vehicle.get_srcSystem()
    mav.command_long_send(sysid, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    mav.param_request_list_send(sysid, 1)
    for mission_type in (0, 1, 2):
        mav.mission_request_list_send(sysid, 1, mission_type)
    mav.command_long_send(sysid, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    mav.param_set_send(sysid, 1, b"MS_SYSID", 7.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    # MAVProxy's first try at the parameters: MAVLink FTP, OpenFileRO of @PARAM/param.pck
    # (header: seq 41, session 0, opcode 4, size, req_opcode, burst, pad, offset; then the path).
    path = b"@PARAM/param.pck"
    ftp = bytearray(251)
    ftp[0:2] = (41).to_bytes(2, "little")
    ftp[3], ftp[4] = 4, len(path)
    ftp[12:12 + len(path)] = path
    mav.file_transfer_protocol_send(0, sysid, 1, ftp)

    seen = {}
    listen_from = time.monotonic()
    last_hb = time.monotonic()
    while time.monotonic() - listen_from < seconds:
        if time.monotonic() - last_hb > 1.0:
            mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            last_hb = time.monotonic()
        msg = m.recv_match(blocking=True, timeout=0.1)
        if msg is None or msg.get_srcSystem() != sysid:
            continue
        t = msg.get_type()
        entry = seen.setdefault(t, {"count": 0, "first": time.monotonic(), "all": []})
        entry["count"] += 1
        entry["last"] = msg.to_dict()
        if t in ("PARAM_VALUE", "MISSION_COUNT", "COMMAND_ACK"):
            entry["all"].append(msg.to_dict())
        if t == "FILE_TRANSFER_PROTOCOL":
            entry["all"].append({"target_system": msg.target_system, "payload": list(msg.payload[:13])})
    elapsed = time.monotonic() - listen_from
    out = {"sysid": sysid, "component": vehicle.get_srcComponent(), "type": vehicle.type,
           "autopilot": vehicle.autopilot, "seconds": elapsed, "messages": {}}
    for t, e in seen.items():
        out["messages"][t] = {"count": e["count"], "rate_hz": e["count"] / elapsed,
                              "last": e["last"], "all": e["all"]}
    print(json.dumps(out, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
