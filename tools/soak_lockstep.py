#!/usr/bin/env python3
"""Lockstep soak of the ArduPilot JSON link: a scripted ArduPilot (servo packets byte for byte
as SIM_JSON.cpp sends them, over loopback UDP) against `marine-sitl run` for a wall-clock
duration, as fast as the lockstep turns.

Each frame is sent once and its reply awaited; a reply that does not come within the timeout
is a lost frame, and the same frame is sent again (as ArduPilot does: it resends until a
reply parses). Every reply must parse as JSON, be finite, and carry the timestamp of its frame
(frame / rate, to the microsecond). At the end it prints frames, lost frames, duplicates
answered, the frame rate and the worst round trip, and exits non-zero if a reply was wrong.

    cargo build --release
    python3 tools/soak_lockstep.py --duration 600            # 10 minutes, bluerov2_heavy
    python3 tools/soak_lockstep.py --binary target/debug/marine-sitl --duration 30
"""
import argparse
import json
import math
import os
import socket
import struct
import subprocess
import sys
import time

MAGIC_16 = 18458


def servo_packet(rate, frame, pwm):
    pwm = list(pwm) + [0] * (16 - len(pwm))
    return struct.pack("<HHI16H", MAGIC_16, rate, frame, *pwm)


def pattern(frame, rate):
    """A varying command: each of 8 channels on its own slow sine around 1500 µs."""
    t = frame / rate
    return [int(1500 + 300 * math.sin(2 * math.pi * t / (5 + 1.7 * i) + i)) for i in range(8)]


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.dirname(here)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--binary", default=os.path.join(repo, "target", "release", "marine-sitl"))
    ap.add_argument("--vehicle", default=os.path.join(repo, "params", "vehicles", "bluerov2_heavy.toml"))
    ap.add_argument("--duration", type=float, default=600.0, help="wall-clock seconds")
    ap.add_argument("--rate", type=int, default=1000, help="frame rate ArduPilot announces (Hz)")
    ap.add_argument("--timeout", type=float, default=0.1, help="a reply later than this (s) is a lost frame")
    args = ap.parse_args()
    if args.duration <= 0 or args.rate <= 0:
        sys.exit("soak_lockstep.py: --duration and --rate must be positive")
    if not os.path.exists(args.binary):
        sys.exit(f"soak_lockstep.py: {args.binary} not found (cargo build --release, or --binary)")

    proc = subprocess.Popen(
        [args.binary, "run", args.vehicle, "--port", "0", "--exit-after", str(args.duration + 30)],
        stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()
        addr = next((w for w in first.split() if w.count(":") == 1 and w[0].isdigit()), None)
        if addr is None:
            sys.exit(f"soak_lockstep.py: no address in {first!r}")
        host, port = addr.split(":")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(args.timeout)
        target = (host, int(port))

        frames = lost = bad = late = 0
        worst = 0.0
        frame = 0
        started = time.monotonic()
        while time.monotonic() - started < args.duration:
            packet = servo_packet(args.rate, frame, pattern(frame, args.rate))
            sent = time.monotonic()
            sock.sendto(packet, target)
            expected = round(frame * 1_000_000 / args.rate) / 1e6
            reply = None
            try:
                while reply is None:
                    data, _ = sock.recvfrom(4096)
                    try:
                        parsed = json.loads(data.decode())
                        ts = parsed["timestamp"]
                    except (ValueError, KeyError, TypeError) as e:
                        bad += 1
                        if bad <= 3:
                            print(f"frame {frame}: unreadable reply ({e}): {data!r}", file=sys.stderr)
                        break
                    if ts < expected - 1e-7:
                        late += 1  # the answer to a frame already resent
                        continue
                    reply = parsed
            except socket.timeout:
                lost += 1
                continue  # resend the same frame, as ArduPilot does
            if reply is None:
                frame += 1
                continue
            worst = max(worst, time.monotonic() - sent)
            values = [ts] + reply["position"] + reply["velocity"] + reply["quaternion"] \
                + reply["imu"]["gyro"] + reply["imu"]["accel_body"]
            if not all(math.isfinite(v) for v in values) or abs(ts - expected) > 1e-6:
                bad += 1
                if bad <= 3:
                    print(f"frame {frame}: timestamp {ts}, expected {expected}: {data!r}", file=sys.stderr)
            frames += 1
            frame += 1
        wall = time.monotonic() - started
    finally:
        proc.terminate()
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
    dup = 0
    for line in err.splitlines():
        if "dup " in line:
            try:
                dup = int(line.split("dup ")[1].split()[0])
            except (IndexError, ValueError):
                pass
    print(f"{frames} frames in {wall:.0f} s ({frames / wall:.0f} frames/s, {frames / args.rate:.0f} s simulated), "
          f"{lost} lost (resent), {late} late replies skipped, {bad} bad replies, worst round trip {worst * 1e3:.2f} ms"
          + (f", simulator counted {dup} duplicates" if dup else ""))
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
