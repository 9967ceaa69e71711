#!/usr/bin/env python3
"""Drive a marine-sitl vehicle over MAVLink with SERVO_OUTPUT_RAW and print what comes back.

Start the simulator with a MAVLink UDP link, then point this script at it:

    marine-sitl run params/vehicles/bluerov2.toml --link mavlink:udpin:127.0.0.1:14560
    python3 tools/mavlink_drive.py --connect udpout:127.0.0.1:14560 \
        --pwm 1380,1380,1620,1620,1500,1500 --duration 5

The PWM values go to SERVO1..N (the vehicle's [mavlink_pwm] map, by default the same as its
[ardupilot] map). Every second it prints the vehicle's state (HIL_STATE_QUATERNION), depth
(SCALED_PRESSURE2) and GPS (HIL_GPS); at the end one line `final north=… east=… down=…`.
Needs pymavlink (pip install -r tools/requirements.txt).
"""
import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default="udpout:127.0.0.1:14560", help="pymavlink connection string")
    p.add_argument("--pwm", default="1500,1500,1500,1500,1500,1500", help="comma-separated µs for SERVO1..")
    p.add_argument("--duration", type=float, default=5.0, help="seconds of wall-clock time to drive")
    p.add_argument("--rate", type=float, default=50.0, help="SERVO_OUTPUT_RAW per second")
    args = p.parse_args()

    pwm = [int(x) for x in args.pwm.split(",") if x.strip()]
    if not pwm or len(pwm) > 16 or any(not 0 <= v <= 3000 for v in pwm):
        print(f"--pwm {args.pwm}: give 1 to 16 pulse widths in µs", file=sys.stderr)
        return 2
    pwm += [0] * (16 - len(pwm))

    link = mavutil.mavlink_connection(args.connect, source_system=1, source_component=1)
    start = time.monotonic()
    next_send = start
    next_print = start + 1.0
    state = depth = gps = None
    count = 0
    while time.monotonic() - start < args.duration:
        now = time.monotonic()
        if now >= next_send:
            link.mav.servo_output_raw_send(int((now - start) * 1e6) & 0xFFFFFFFF, 0, *pwm)
            next_send += 1.0 / args.rate
        msg = link.recv_match(blocking=True, timeout=0.005)
        while msg is not None:
            kind = msg.get_type()
            if kind == "HIL_STATE_QUATERNION":
                state = msg
                count += 1
            elif kind == "SCALED_PRESSURE2":
                depth = msg
            elif kind == "HIL_GPS":
                gps = msg
            msg = link.recv_match(blocking=False)
        if now >= next_print and state is not None:
            next_print += 1.0
            speed = math.sqrt(state.vx ** 2 + state.vy ** 2 + state.vz ** 2) / 100.0
            line = f"t={state.time_usec / 1e6:8.3f} s  lat={state.lat / 1e7:.7f} lon={state.lon / 1e7:.7f} alt={state.alt / 1000:.2f} m  speed={speed:.2f} m/s"
            if depth is not None:
                line += f"  p={depth.press_abs:.1f} hPa"
            if gps is not None:
                line += f"  gps fix={gps.fix_type}"
            print(line, flush=True)
    if state is None:
        print("no HIL_STATE_QUATERNION received: is the simulator running with --link mavlink:udpin:…?", file=sys.stderr)
        return 1
    # Position relative to the first message is not known here; report velocity and the
    # last global position, plus the NED velocity, which a test can check the sign of.
    print(f"final vn={state.vx / 100:.3f} ve={state.vy / 100:.3f} vd={state.vz / 100:.3f} m/s messages={count}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
