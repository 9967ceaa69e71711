#!/usr/bin/env python3
"""Writes the fuzz targets' seed inputs (corpus/*/seed-*, garbage-*): real packets and frames
as ArduPilot and PX4 send them, and the shipped vehicle files. Run from fuzz/; needs pymavlink
(tools/requirements.txt). The seeds are committed; this records how they were made."""
import os, random, shutil, struct

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402
from pymavlink.dialects.v10 import ardupilotmega as mav1  # noqa: E402

def write(target, name, data):
    with open(os.path.join("corpus", target, name), "wb") as f:
        f.write(data)

# ArduPilot JSON: one length byte, then the datagram (src/fuzz_harness.rs).
def servo(rate, count, pwm, magic=None):
    n = 32 if len(pwm) > 16 else 16
    magic = magic if magic is not None else (29569 if n == 32 else 18458)
    pwm = list(pwm) + [0] * (n - len(pwm))
    return struct.pack("<HHI%dH" % n, magic, rate, count, *pwm)

def framed(*datagrams):
    return b"".join(bytes([len(d)]) + d for d in datagrams)

hover = [1500] * 8
fwd = [1700, 1700, 1300, 1300, 1500, 1500, 1500, 1500]
write("ardupilot_packet", "seed-16ch-first", framed(servo(1000, 0, hover)))
write("ardupilot_packet", "seed-lockstep-run",
      framed(*[servo(1000, i, fwd if i > 3 else hover) for i in range(12)]))
write("ardupilot_packet", "seed-duplicate-gap-restart",
      framed(servo(400, 10, hover), servo(400, 10, hover), servo(400, 14, fwd), servo(400, 2, hover)))
write("ardupilot_packet", "seed-rate-change", framed(servo(1000, 0, fwd), servo(1000, 1, fwd), servo(50, 2, fwd), servo(50, 3, fwd)))
write("ardupilot_packet", "seed-32ch", framed(servo(1200, 0, fwd + [1500] * 20), servo(1200, 1, fwd + [1900] * 20)))
write("ardupilot_packet", "seed-pwm-extremes", framed(servo(1000, 0, [0, 1, 65535, 900, 2100, 1100, 1900, 1500])))
write("ardupilot_packet", "garbage-short", framed(b"\x1a\x48\xe8\x03"))
write("ardupilot_packet", "garbage-bad-magic", framed(servo(1000, 0, hover, magic=12345)))
write("ardupilot_packet", "garbage-zero-rate", framed(servo(0, 0, hover)))
write("ardupilot_packet", "garbage-text", framed(b'{"timestamp":1.0}', b"hello"))

# MAVLink HIL input, as PX4 sends it (MAVLink 2) and an older script might (MAVLink 1).
m2 = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
m1 = mav1.MAVLink(None, srcSystem=1, srcComponent=1)
def hil_controls(t, controls, mode=128 | 64, flags=1):
    return m2.hil_actuator_controls_encode(t, controls, mode, flags).pack(m2)
half = [0.5, 0.5, -0.5, -0.5, 0.2, -0.2, 0.0, 0.1] + [0.0] * 8
write("mavlink_input", "seed-heartbeat-and-controls",
      m2.heartbeat_encode(6, 12, 0, 0, 3).pack(m2) + b"".join(hil_controls(4000 * i, half) for i in range(6)))
write("mavlink_input", "seed-controls-out-of-range",
      hil_controls(0, [2.0, -3.0, float("nan"), float("inf"), -float("inf"), 1e30, -1e-30, 0.99] + [5.0] * 8))
write("mavlink_input", "seed-servo-output-raw",
      m2.servo_output_raw_encode(1000, 0, *([1700] * 8), *([1500] * 8)).pack(m2)
      + m2.servo_output_raw_encode(2000, 1, *([1100] * 8), *([1900] * 8)).pack(m2)
      + m2.servo_output_raw_encode(3000, 255, *([65535] * 16)).pack(m2))
write("mavlink_input", "seed-set-message-interval",
      b"".join(m2.command_long_encode(1, 51, 511, 0, p1, p2, 0, 0, 0, 0, 0).pack(m2)
               for p1, p2 in [(115, 10000), (331, -1), (113, 0), (132, 1), (137, 3.4e38), (0, float("nan")), (9999, 5)]))
write("mavlink_input", "seed-mavlink1",
      m1.heartbeat_encode(6, 12, 0, 0, 3).pack(m1) + m1.servo_output_raw_encode(1000, 0, *([1600] * 8)).pack(m1))
rng = random.Random(14)
write("mavlink_input", "garbage-random", bytes(rng.randrange(256) for _ in range(300)))
bad = bytearray(hil_controls(0, half))
bad[-1] ^= 0xFF
write("mavlink_input", "garbage-bad-checksum", bytes(bad))
write("mavlink_input", "garbage-truncated-frame", hil_controls(0, half)[:20])

# The same on a signed link (src/fuzz_harness.rs's FUZZ_KEY, 0x42 × 32). The timestamps are
# in 2059 (2^47 × 10 µs after 2015): a receiver refuses a new stream more than a minute older
# than its clock, so frames stamped today would turn into "old timestamp" by next week.
FUZZ_KEY = bytes([0x42] * 32)
FUTURE = 1 << 47
def signer(key, timestamp=FUTURE):
    m = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    m.signing.secret_key = key
    m.signing.sign_outgoing = True
    m.signing.timestamp = timestamp
    m.signing.link_id = 7
    return m
os.makedirs(os.path.join("corpus", "mavlink_signed"), exist_ok=True)
s2 = signer(FUZZ_KEY)
def signed_controls(m, t, controls):
    return m.hil_actuator_controls_encode(t, controls, 128 | 64, 1).pack(m)
write("mavlink_signed", "seed-signed-heartbeat-and-controls",
      s2.heartbeat_encode(6, 12, 0, 0, 3).pack(s2) + b"".join(signed_controls(s2, 4000 * i, half) for i in range(6)))
# RADIO_STATUS comes from the radio, which has no key: taken unsigned (the spec's exception).
write("mavlink_signed", "seed-radio-status-unsigned",
      m2.radio_status_encode(200, 190, 90, 10, 5, 0, 0).pack(m2) + signed_controls(s2, 30000, half))
write("mavlink_signed", "garbage-unsigned-controls", b"".join(hil_controls(4000 * i, half) for i in range(4)))
write("mavlink_signed", "garbage-another-key",
      b"".join(signed_controls(signer(bytes([0x24] * 32)), 4000 * i, half) for i in range(4)))
forged = bytearray(signed_controls(s2, 50000, half))
forged[-1] ^= 0x01
write("mavlink_signed", "garbage-forged-signature", bytes(forged))
write("mavlink_signed", "garbage-2015-timestamp", signed_controls(signer(FUZZ_KEY, 1), 0, half))
# A captured frame sent again: taken once, then refused as a replay.
captured = signed_controls(s2, 60000, half)
write("mavlink_signed", "replay-controls", captured + captured + captured)

# Vehicle files: the shipped catalogue, and a few that must be refused.
vehicles = "../params/vehicles"
for f in sorted(os.listdir(vehicles)):
    if f.endswith(".toml"):
        shutil.copy(os.path.join(vehicles, f), os.path.join("corpus", "vehicle_file", "seed-" + f))
write("vehicle_file", "garbage-not-toml", b"[vehicle\nname = = 3\n")
write("vehicle_file", "garbage-unknown-key", b'[vehicle]\nname = "x"\nkind = "surface"\nwheels = 4\n')
write("vehicle_file", "garbage-empty", b"")
