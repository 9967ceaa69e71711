#!/usr/bin/env python3
"""What an ArduPilot's navigation makes of its inputs, read as a ground station on its SERIAL0
(tests/interop.rs, the signed side channel):

    python3 nav_probe.py CONNECTION SECONDS

Prints one JSON object: GPS_RAW_INT's best fix type and how many 3D fixes, the last
EKF_STATUS_REPORT flags, and every STATUSTEXT.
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
    report = {"best_fix": 0, "fixes_3d": 0, "ekf_flags": None, "texts": []}
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "GPS_RAW_INT":
            report["best_fix"] = max(report["best_fix"], msg.fix_type)
            report["fixes_3d"] += int(msg.fix_type >= 3)
        elif kind == "EKF_STATUS_REPORT":
            report["ekf_flags"] = msg.flags
        elif kind == "STATUSTEXT":
            report["texts"].append(msg.text)
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
