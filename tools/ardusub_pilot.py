#!/usr/bin/env python3
"""Fly a real ArduSub (SITL, against marine-sitl) like a pilot with a joystick, and report how
the vehicle held its attitude.

Start marine-sitl and ArduSub first (README, "ArduPilot"), then:

    python3 tools/ardusub_pilot.py --connect tcp:127.0.0.1:5760 --mode STABILIZE \
        --phase descend:8:0,0,250,0 --phase forward:15:500,0,450,0

Each --phase NAME:SECONDS:X,Y,Z,R holds MANUAL_CONTROL at those stick values (ArduSub's
scale: x forward and y right −1000..1000, z throttle 0..1000 with 500 neutral, r yaw) for that
long in ArduSub's own time (SYSTEM_TIME's boot time, so a faster-than-real-time run is judged
by the autopilot's clock). The script arms in the given mode with ArduSub's normal checks,
runs the phases, disarms, and prints per phase the largest |roll| and |pitch| from ATTITUDE,
the mean pitch over the phase's second half, and the depth from VFR_HUD/GLOBAL_POSITION_INT;
the last line is `result max_roll_deg=… max_pitch_deg=… steady_pitch_deg=…` for the last
phase. Needs pymavlink (pip install -r tools/requirements.txt).
"""
import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def parse_phase(text):
    try:
        name, secs, sticks = text.split(":")
        x, y, z, r = (int(v) for v in sticks.split(","))
        return name, float(secs), (x, y, z, r)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--phase {text}: expected NAME:SECONDS:X,Y,Z,R")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default="tcp:127.0.0.1:5760", help="pymavlink connection string of ArduSub")
    p.add_argument("--mode", default="STABILIZE", help="flight mode to arm and fly in (MANUAL, STABILIZE, ALT_HOLD)")
    p.add_argument("--phase", action="append", type=parse_phase, required=True, help="NAME:SECONDS:X,Y,Z,R")
    p.add_argument("--timeout", type=float, default=120.0, help="give up after this much wall-clock time (s)")
    args = p.parse_args()

    deadline = time.monotonic() + args.timeout
    m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
    hb = m.wait_heartbeat(timeout=30)
    if hb is None:
        print("no heartbeat from ArduSub", file=sys.stderr)
        return 2
    m.mav.request_data_stream_send(m.target_system, m.target_component, mavutil.mavlink.MAV_DATA_STREAM_ALL, 20, 1)

    state = {"boot_ms": 0, "roll": 0.0, "pitch": 0.0, "depth": float("nan")}

    def pump(block=False):
        msg = m.recv_match(blocking=block, timeout=0.05)
        while msg is not None:
            t = msg.get_type()
            if t == "SYSTEM_TIME":
                state["boot_ms"] = msg.time_boot_ms
            elif t == "ATTITUDE":
                state["boot_ms"] = max(state["boot_ms"], msg.time_boot_ms)
                state["roll"], state["pitch"] = msg.roll, msg.pitch
                yield "attitude"
            elif t == "GLOBAL_POSITION_INT":
                state["depth"] = -msg.relative_alt / 1000.0
            elif t == "STATUSTEXT":
                print(f"  ardusub: {msg.text}")
            msg = m.recv_match(blocking=False)

    def sticks(x, y, z, r):
        m.mav.manual_control_send(m.target_system, x, y, z, r, 0)

    # Mode, then arm with the normal checks (retry while the EKF settles).
    modes = m.mode_mapping()
    if args.mode not in modes:
        print(f"unknown mode {args.mode}; ArduSub has {sorted(modes)}", file=sys.stderr)
        return 2
    armed = False
    last_try = 0.0
    while not armed:
        if time.monotonic() > deadline:
            print("could not arm before the timeout", file=sys.stderr)
            return 3
        sticks(0, 0, 500, 0)
        if time.monotonic() - last_try > 2.0:
            m.set_mode(modes[args.mode])
            m.arducopter_arm()
            last_try = time.monotonic()
        for _ in pump():
            pass
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if hb is not None and hb.get_srcSystem() == m.target_system and hb.type != mavutil.mavlink.MAV_TYPE_GCS:
            armed = bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    print(f"armed in {args.mode}")

    result = None
    for name, secs, (x, y, z, r) in args.phase:
        start_ms = state["boot_ms"]
        half_ms = start_ms + secs * 500.0
        end_ms = start_ms + secs * 1000.0
        max_roll = max_pitch = 0.0
        steady = []
        last_send = 0.0
        while state["boot_ms"] < end_ms:
            if time.monotonic() > deadline:
                print("timeout during the phases", file=sys.stderr)
                return 3
            if time.monotonic() - last_send > 0.05:
                sticks(x, y, z, r)
                last_send = time.monotonic()
            for _ in pump(block=True):
                max_roll = max(max_roll, abs(state["roll"]))
                max_pitch = max(max_pitch, abs(state["pitch"]))
                if state["boot_ms"] >= half_ms:
                    steady.append(state["pitch"])
        steady_pitch = sum(steady) / len(steady) if steady else float("nan")
        print(
            f"phase {name}: {secs:.0f} s at x={x} y={y} z={z} r={r}: max |roll| {math.degrees(max_roll):.2f}°, "
            f"max |pitch| {math.degrees(max_pitch):.2f}°, steady pitch {math.degrees(steady_pitch):+.2f}°, "
            f"depth {state['depth']:.2f} m"
        )
        result = (max_roll, max_pitch, steady_pitch)
    sticks(0, 0, 500, 0)
    m.arducopter_disarm()
    max_roll, max_pitch, steady_pitch = result
    print(
        f"result max_roll_deg={math.degrees(max_roll):.3f} max_pitch_deg={math.degrees(max_pitch):.3f} "
        f"steady_pitch_deg={math.degrees(steady_pitch):.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
