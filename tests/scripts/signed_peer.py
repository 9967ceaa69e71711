#!/usr/bin/env python3
"""A pymavlink peer of marine-sitl's signed MAVLink endpoints (tests/signing.rs).

    python3 signed_peer.py CONNECTION SECONDS MODE [KEY_FILE]

KEY_FILE (32 bytes, or 64 hex digits) makes the peer sign what it sends and take only frames
signed with it, as pymavlink's setup_signing does; without one it sends unsigned frames and
takes anything. MODE:

- gcs: a ground station: HEARTBEAT and PARAM_REQUEST_LIST every second; counts the view's
  HEARTBEATs and PARAM_VALUE answers.
- hil: drives the HIL link: HIL_ACTUATOR_CONTROLS at 50 Hz (armed, no lockstep, every
  control at 0.6) and a HEARTBEAT every second; reports the first and last
  HIL_STATE_QUATERNION position.
- replay: one signed HEARTBEAT, then the same bytes sent again 5 times (a captured frame
  replayed), then as gcs.

Prints one JSON object: what came back, and pymavlink's own signature counters.
"""
import json
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

REPLAYS = 5


def read_key(path):
    raw = open(path, "rb").read()
    if len(raw) == 32:
        return raw
    return bytes.fromhex(raw.decode("ascii").strip())


def main() -> int:
    conn, seconds, mode = sys.argv[1], float(sys.argv[2]), sys.argv[3]
    key = read_key(sys.argv[4]) if len(sys.argv) > 4 else None
    m = mavutil.mavlink_connection(conn, source_system=255, source_component=190)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    mav = m.mav
    report = {"heartbeats": 0, "param_values": 0, "states": 0, "first": None, "last": None,
              "signed_in": 0, "errors": 0}
    if mode == "replay":
        hb = mav.heartbeat_encode(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        mav.send(hb)
        frame = bytes(hb.get_msgbuf())
        for _ in range(REPLAYS):
            time.sleep(0.05)
            m.write(frame)
        report["replayed"] = REPLAYS
    start = time.monotonic()
    next_hb = next_ctl = start
    while time.monotonic() - start < seconds:
        now = time.monotonic()
        if now >= next_hb:
            mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if mode != "hil":
                mav.param_request_list_send(0, 0)
            next_hb = now + 1.0
        if mode == "hil" and now >= next_ctl:
            mav.hil_actuator_controls_send(int((now - start) * 1e6), [0.6] * 16, 128, 0)
            next_ctl = now + 0.02
        try:
            msg = m.recv_match(blocking=True, timeout=0.01)
        except Exception:  # a frame pymavlink refused (its signature check) or could not parse
            report["errors"] += 1
            continue
        if msg is None or msg.get_type() == "BAD_DATA":
            continue
        if msg.get_signed():
            report["signed_in"] += 1
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.type != mavutil.mavlink.MAV_TYPE_GCS:
            report["heartbeats"] += 1
        elif kind == "PARAM_VALUE":
            report["param_values"] += 1
        elif kind == "HIL_STATE_QUATERNION":
            report["states"] += 1
            position = [msg.lat, msg.lon, msg.alt]
            report["first"] = report["first"] or position
            report["last"] = position
    signing = mav.signing
    report["goodsig"] = signing.goodsig_count
    report["badsig"] = signing.badsig_count
    report["unsigned"] = signing.unsigned_count
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
