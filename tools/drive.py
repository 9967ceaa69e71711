#!/usr/bin/env python3
"""Drive a vehicle served by `marine-sitl run … --link mavlink:…` from a script: a pattern of
servo pulses (SERVO_OUTPUT_RAW) or normalised controls (HIL_ACTUATOR_CONTROLS) over time.
Prints the vehicle's state once a second, saves what came back (--out), and ends with a line
`final north=… east=… down=… vn=… ve=… vd=… messages=…`.

    marine-sitl run params/vehicles/bluerov2.toml --link mavlink:udpin:127.0.0.1:14560
    python3 tools/drive.py --connect udpout:127.0.0.1:14560 --vehicle params/vehicles/bluerov2.toml \\
        --pwm 1380,1380,1620,1620,1500,1500@0:10 --pwm 1500,1500,1500,1500,1700,1700@10:15 \\
        --out result.csv

The pattern (one kind per run):
  --pwm US,US,…[@T0:T1]      pulse widths for SERVO1, SERVO2, … (the vehicle's [mavlink_pwm]
                             map, by default its [ardupilot] map); 0 = no pulse (command 0).
  --controls C,C,…[@T0:T1]   HIL_ACTUATOR_CONTROLS controls[0], [1], … in −1..1, which the
                             vehicle's [px4] map takes (without one: actuators in file order).
  --csv FILE                 a `t` column, then one column per output; each row is held
                             until the next. PWM or controls is told by the values (all in
                             −1..1: controls), or by --kind.
A segment without @T0:T1 lasts the whole run. Where segments overlap the later one wins;
outside every segment (and after the end) everything is 0: the vehicle's commands go to 0.
The run lasts --duration seconds, by default until the last segment ends or the CSV's last
row. Times are the vehicle's simulated seconds since its first message (so `run --speedup 4`
drives four times faster than the wall clock), or wall seconds with --clock wall.

--out FILE.csv has the columns of `marine-sitl simulate --out`, so tools/plot.py reads it:
t,x,y,z (NED metres from the origin),phi,theta,psi (rad),u,v,w (body m/s),p,q,r (rad/s),
then depth (m, from SCALED_PRESSURE2) and the values sent (servo1… or control0…). The
origin is the vehicle file's home with --vehicle, or --home, or else the first position
received. Depth needs the water's density: the vehicle file's with --vehicle, else 1025 kg/m³.

Needs pymavlink (pip install -r tools/requirements.txt).
"""
import argparse
import csv
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

# SERVO_OUTPUT_RAW carries 16 channels per port; marine-sitl takes ports 0 and 1.
MAX_PWM_CHANNELS = 32
# HIL_ACTUATOR_CONTROLS has 16 controls.
MAX_CONTROLS = 16
# A vehicle that says nothing for this long (wall seconds) is gone.
SILENCE_S = 5.0
# marine-sitl's defaults (src/config/schema.rs) when no vehicle file is given.
DEFAULT_WATER_DENSITY = 1025.0
DEFAULT_GRAVITY = 9.81
DEFAULT_AIR_PRESSURE_PA = 101_325.0


class UsageError(Exception):
    """A mistake in the arguments or an input file: printed as one line, exit status 2."""


class LinkError(Exception):
    """The vehicle could not be reached or went silent: one line, exit status 1."""


# ---------------------------------------------------------------------------- the pattern


@dataclass
class Segment:
    values: list
    start: float
    end: float  # math.inf: until the end of the run


@dataclass
class Pattern:
    kind: str  # "pwm" or "controls"
    width: int  # outputs per message
    segments: list  # for the command line; later ones win
    rows: list  # for a CSV: (t, values), t increasing

    def at(self, t):
        """The outputs to send at pattern time t."""
        values = [0] * self.width
        for seg in self.segments:
            if seg.start <= t < seg.end:
                values = seg.values
        for row_t, row_values in self.rows:
            if row_t > t:
                break
            values = row_values
        return values

    def end(self):
        """When the pattern ends by itself, or None if it never does."""
        if self.rows:
            return self.rows[-1][0]
        ends = [s.end for s in self.segments if math.isfinite(s.end)]
        return max(ends) if ends else None

    def column_names(self):
        # Named as the autopilot names them: SERVOn counts from 1, controls[i] from 0.
        if self.kind == "pwm":
            return [f"servo{i + 1}" for i in range(self.width)]
        return [f"control{i}" for i in range(self.width)]


def check_values(values, kind, where):
    """Range checks that catch a mixed-up pattern before it reaches the vehicle."""
    if kind == "pwm":
        if len(values) > MAX_PWM_CHANNELS:
            raise UsageError(f"{where}: {len(values)} channels; SERVO_OUTPUT_RAW carries at most {MAX_PWM_CHANNELS}")
        for v in values:
            if not 0 <= v <= 3000:
                raise UsageError(f"{where}: {v:g} µs is not a pulse width (0..3000, 0 = no pulse)")
        return [int(round(v)) for v in values]
    if len(values) > MAX_CONTROLS:
        raise UsageError(f"{where}: {len(values)} controls; HIL_ACTUATOR_CONTROLS carries at most {MAX_CONTROLS}")
    for v in values:
        if not -1.0 <= v <= 1.0:
            raise UsageError(f"{where}: control {v:g} is outside -1..1")
    return values


def parse_numbers(text, where):
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise UsageError(f"{where}: expected numbers separated by commas")
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"{where}: values must be finite")
    return values


def parse_segment(text, kind):
    """VALUES[@T0:T1] as given to --pwm or --controls."""
    flag = "--pwm" if kind == "pwm" else "--controls"
    where = f"{flag} {text}"
    values_text, at, window = text.partition("@")
    values = check_values(parse_numbers(values_text, where), kind, where)
    if not at:
        return Segment(values, 0.0, math.inf)
    bad_window = UsageError(f"{where}: the window must be @T0:T1 with 0 <= T0 < T1 seconds")
    start_text, colon, end_text = window.partition(":")
    try:
        start, end = float(start_text), float(end_text)
    except ValueError:
        raise bad_window
    if not colon or not 0.0 <= start < end < math.inf:
        raise bad_window
    return Segment(values, start, end)


def read_csv_pattern(path, kind):
    """A CSV pattern: `#` comments, a header `t,…`, then rows of numbers."""
    try:
        with open(path, newline="") as f:
            lines = [(n, line) for n, line in enumerate(f, start=1) if line.strip() and not line.startswith("#")]
    except OSError as e:
        raise UsageError(f"--csv {path}: {e.strerror}")
    if not lines:
        raise UsageError(f"--csv {path}: no header (expected t,OUTPUT1,OUTPUT2,…)")
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    if header[0] != "t" or len(header) < 2:
        raise UsageError(f"--csv {path}: the header must be t then one column per output, not {','.join(header)}")
    rows = []
    for n, line in lines[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != len(header):
            raise UsageError(f"--csv {path} line {n}: {len(cells)} values for {len(header)} columns")
        values = []
        for name, cell in zip(header, cells):
            try:
                values.append(float(cell))
            except ValueError:
                raise UsageError(f"--csv {path} line {n}: column {name}: {cell.strip()!r} is not a number")
        if rows and values[0] <= rows[-1][0]:
            raise UsageError(f"--csv {path} line {n}: t={values[0]:g} does not come after t={rows[-1][0]:g}")
        rows.append((values[0], values[1:]))
    if not rows:
        raise UsageError(f"--csv {path}: no rows after the header")
    if kind is None:
        # Normalised controls never leave −1..1; pulse widths are hundreds of µs.
        every = [v for _, vs in rows for v in vs]
        kind = "controls" if all(-1.0 <= v <= 1.0 for v in every) else "pwm"
    rows = [(t, check_values(vs, kind, f"--csv {path} (t={t:g})")) for t, vs in rows]
    return Pattern(kind, len(header) - 1, [], rows)


def build_pattern(args):
    sources = [bool(args.pwm), bool(args.controls), bool(args.csv)]
    if sum(sources) != 1:
        raise UsageError("give one kind of pattern: --pwm segments, --controls segments, or --csv FILE")
    if args.csv:
        return read_csv_pattern(args.csv, args.kind)
    kind = "pwm" if args.pwm else "controls"
    segments = [parse_segment(s, kind) for s in (args.pwm or args.controls)]
    widths = {len(s.values) for s in segments}
    if len(widths) != 1:
        raise UsageError(f"every --{kind} segment must give the same number of values (got {sorted(widths)})")
    return Pattern(kind, widths.pop(), segments, [])


# ---------------------------------------------------------------------------- geometry


WGS84_A = 6_378_137.0
WGS84_F = 1.0 / 298.257_223_563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def geodetic_to_ecef(lat_deg, lon_deg, alt_m):
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
    return (
        (n + alt_m) * math.cos(lat) * math.cos(lon),
        (n + alt_m) * math.cos(lat) * math.sin(lon),
        (n * (1.0 - WGS84_E2) + alt_m) * math.sin(lat),
    )


class Origin:
    """NED metres from a geodetic origin, through ECEF as marine-sitl's own frame does
    (src/math/geodesy.rs), so that positions match its truth log."""

    def __init__(self, lat_deg, lon_deg, alt_m):
        self.ecef = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
        self.rows = ((-sl * co, -sl * so, cl), (-so, co, 0.0), (-cl * co, -cl * so, -sl))

    def ned(self, lat_deg, lon_deg, alt_m):
        p = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
        d = [p[i] - self.ecef[i] for i in range(3)]
        return tuple(sum(r[i] * d[i] for i in range(3)) for r in self.rows)


def euler_zyx(w, x, y, z):
    """Roll, pitch, yaw (rad) of a body→NED quaternion [w, x, y, z]."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def ned_to_body(q, v):
    """Rotates an NED vector into the body frame: Rᵀ·v with R the quaternion's matrix."""
    w, x, y, z = q
    r = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return tuple(sum(r[j][i] * v[j] for j in range(3)) for i in range(3))


def unwrap(previous, angle):
    """The angle nearest `previous` equal to `angle` modulo 2π: a turning heading stays
    continuous, as in marine-sitl's CSV."""
    if previous is None:
        return angle
    return angle + 2.0 * math.pi * round((previous - angle) / (2.0 * math.pi))


# ---------------------------------------------------------------------------- the environment


@dataclass
class Environment:
    origin: object  # Origin, or None until the first position
    water_density: float
    gravity: float
    air_pressure_pa: float

    def depth(self, press_abs_hpa):
        return (press_abs_hpa * 100.0 - self.air_pressure_pa) / (self.water_density * self.gravity)


def load_environment(args):
    env = Environment(None, DEFAULT_WATER_DENSITY, DEFAULT_GRAVITY, DEFAULT_AIR_PRESSURE_PA)
    if args.vehicle:
        try:
            with open(args.vehicle, "rb") as f:
                file = tomllib.load(f)
        except OSError as e:
            raise UsageError(f"--vehicle {args.vehicle}: {e.strerror}")
        except tomllib.TOMLDecodeError as e:
            raise UsageError(f"--vehicle {args.vehicle}: not a vehicle file ({e})")
        e = file.get("environment", {})
        env.water_density = e.get("water_density_kg_m3", env.water_density)
        env.gravity = e.get("gravity_m_s2", env.gravity)
        env.air_pressure_pa = e.get("air_pressure_pa", env.air_pressure_pa)
        home = e.get("home")
        if home is not None:
            env.origin = Origin(home["lat_deg"], home["lon_deg"], home.get("alt_m", 0.0))
    if args.home:
        where = f"--home {args.home}"
        values = parse_numbers(args.home, where)
        if len(values) not in (2, 3):
            raise UsageError(f"{where}: expected LAT,LON[,ALT]")
        env.origin = Origin(values[0], values[1], values[2] if len(values) == 3 else 0.0)
    return env


# ---------------------------------------------------------------------------- the link


def import_mavutil():
    try:
        from pymavlink import mavutil
    except ImportError:
        raise LinkError("pymavlink is not installed (pip install -r tools/requirements.txt)")
    return mavutil


def read_signing_key(args):
    """The key of `--signing-key FILE` (32 bytes or 64 hex digits) or the SHA-256 of
    `--signing-passphrase-file FILE`'s first line (MAVProxy's), as marine-sitl reads them."""
    import hashlib
    path = args.signing_key or args.signing_passphrase_file
    if path is None:
        return None
    try:
        raw = open(path, "rb").read()
    except OSError as e:
        raise UsageError(f"{path}: {e.strerror}")
    if args.signing_passphrase_file:
        return hashlib.sha256(raw.splitlines()[0] if raw else b"").digest()
    if len(raw) == 32:
        return raw
    try:
        key = bytes.fromhex(raw.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != 32:
        raise UsageError(f"--signing-key {path}: not a key (expected 32 bytes or 64 hex digits)")
    return key


def open_link(mavutil, connect, key=None):
    try:
        link = mavutil.mavlink_connection(connect, source_system=1, source_component=1)
        if key is not None:
            # Everything sent signed; only frames signed with the key taken.
            link.setup_signing(key, sign_outgoing=True)
        return link
    except OSError as e:
        raise LinkError(f"--connect {connect}: {e.strerror or e}")
    except Exception as e:  # pymavlink raises bare Exceptions for a malformed string
        raise LinkError(f"--connect {connect}: {e}")


def send_outputs(link, kind, values, time_usec):
    if kind == "pwm":
        # Port 0 carries SERVO1–16, port 1 SERVO17–32 (marine-sitl takes both).
        padded = list(values) + [0] * (MAX_PWM_CHANNELS - len(values))
        ports = 1 if len(values) <= 16 else 2
        for port in range(ports):
            link.mav.servo_output_raw_send(time_usec & 0xFFFFFFFF, port, *padded[16 * port:16 * port + 16])
    else:
        # Armed, no lockstep flag: marine-sitl then runs in real time × its --speedup
        # instead of waiting for this script at every 4 ms step.
        controls = list(values) + [0.0] * (MAX_CONTROLS - len(values))
        link.mav.hil_actuator_controls_send(time_usec, controls, 128, 0)


# ---------------------------------------------------------------------------- what comes back


class Observer:
    """Turns the vehicle's messages into state rows, printed once a second and saved."""

    def __init__(self, env, out_writer, width):
        self.env = env
        self.out = out_writer
        self.sent = [0] * width  # the outputs last sent, saved beside each state
        self.first_time_us = None
        self.now_us = None
        self.state = None  # the latest row as a dict
        self.press_hpa = None
        self.depth = math.nan
        self.gps_fix = None
        self.messages = 0
        self.last_psi = None
        self.last_heard = time.monotonic()

    def sim_time(self):
        """Seconds since the first message, on the vehicle's clock (0 before any)."""
        if self.first_time_us is None:
            return 0.0
        return (self.now_us - self.first_time_us) * 1e-6

    def clock(self, time_usec):
        if self.first_time_us is None:
            self.first_time_us = time_usec
        self.now_us = max(self.now_us or 0, time_usec)

    def take(self, msg):
        kind = msg.get_type()
        self.last_heard = time.monotonic()
        if kind == "HIL_SENSOR":
            self.clock(msg.time_usec)  # every 4 ms of simulated time: the finest clock
        elif kind == "HIL_STATE_QUATERNION":
            self.clock(msg.time_usec)
            self.take_state(msg)
        elif kind == "SCALED_PRESSURE2":
            self.press_hpa = msg.press_abs
            self.depth = self.env.depth(msg.press_abs)
        elif kind == "HIL_GPS":
            self.gps_fix = msg.fix_type

    def take_state(self, msg):
        lat, lon, alt = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0
        if self.env.origin is None:
            self.env.origin = Origin(lat, lon, alt)
        north, east, down = self.env.origin.ned(lat, lon, alt)
        q = msg.attitude_quaternion
        roll, pitch, yaw = euler_zyx(*q)
        yaw = unwrap(self.last_psi, yaw)
        self.last_psi = yaw
        v_ned = (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)
        u, v, w = ned_to_body(q, v_ned)
        t = self.sim_time()
        self.state = dict(t=t, x=north, y=east, z=down, phi=roll, theta=pitch, psi=yaw, u=u, v=v, w=w,
                          p=msg.rollspeed, q=msg.pitchspeed, r=msg.yawspeed, vn=v_ned[0], ve=v_ned[1], vd=v_ned[2])
        self.messages += 1
        if self.out is not None:
            row = [t, north, east, down, roll, pitch, yaw, u, v, w, msg.rollspeed, msg.pitchspeed, msg.yawspeed, self.depth]
            self.out.writerow([f"{x:.6f}" for x in row] + [f"{x:g}" for x in self.sent])

    def print_line(self):
        s = self.state
        line = (f"t={s['t']:7.2f} s  north={s['x']:8.3f} east={s['y']:8.3f} down={s['z']:7.3f} m  "
                f"roll={math.degrees(s['phi']):6.1f} pitch={math.degrees(s['theta']):6.1f} "
                f"yaw={math.degrees(s['psi']):7.1f}°  u={s['u']:6.3f} v={s['v']:6.3f} w={s['w']:6.3f} m/s")
        if self.press_hpa is not None:
            line += f"  depth={self.depth:.2f} m (p={self.press_hpa:.1f} hPa)"
        if self.gps_fix is not None:
            line += f"  gps fix={self.gps_fix}"
        print(line, flush=True)


# ---------------------------------------------------------------------------- main loop


def drive(args, pattern, env, out_writer):
    mavutil = import_mavutil()
    link = open_link(mavutil, args.connect, read_signing_key(args))
    watch = Observer(env, out_writer, pattern.width)
    end = args.duration if args.duration is not None else pattern.end()
    timeout = args.timeout if args.timeout is not None else 10.0 + 3.0 * end
    started = time.monotonic()

    def now():
        return time.monotonic() - started if args.clock == "wall" else watch.sim_time()

    next_send = next_print = 0.0
    next_heartbeat = started
    while now() < end:
        wall = time.monotonic()
        if wall - started > timeout:
            raise LinkError(f"{now():.1f} s of {end:g} s driven in {timeout:g} s of wall time (--timeout)")
        if wall - watch.last_heard > SILENCE_S:
            what = "went silent" if watch.messages else "sent nothing"
            raise LinkError(f"{args.connect}: the vehicle {what} for {SILENCE_S:g} s: is `marine-sitl run … "
                            f"--link mavlink:udpin:…` (or tcpin) running on that port?")
        if wall >= next_heartbeat:
            # A ground station's heartbeat: a UDP server learns where we are from our
            # first packet, and marine-sitl shows who is connected.
            link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_heartbeat = wall + 1.0
        if wall - started >= next_send:
            watch.sent = pattern.at(now())
            send_outputs(link, pattern.kind, watch.sent, int(now() * 1e6))
            # One period on, or now if the loop fell behind: never a burst of stale ones.
            next_send = max(next_send + 1.0 / args.rate, wall - started)
        receive(link, watch, stop=lambda: now() >= end)
        if watch.state is not None and watch.sim_time() >= next_print:
            watch.print_line()
            next_print += 1.0
    # Leave the vehicle with nothing commanded rather than the last pattern's outputs.
    for _ in range(3):
        send_outputs(link, pattern.kind, [0] * pattern.width, int(now() * 1e6))
    if watch.state is None:
        raise LinkError(f"{args.connect}: no HIL_STATE_QUATERNION received in {end:g} s")
    s = watch.state
    print(f"final north={s['x']:.3f} east={s['y']:.3f} down={s['z']:.3f} "
          f"vn={s['vn']:.3f} ve={s['ve']:.3f} vd={s['vd']:.3f} messages={watch.messages}", flush=True)


def receive(link, watch, stop):
    """Takes every message waiting, after waiting a few ms for the first, until `stop()` says
    the run is over: a loaded machine can leave a backlog of many vehicle seconds, and the
    rows past the end must not be taken."""
    try:
        msg = link.recv_match(blocking=True, timeout=0.005)
        while msg is not None:
            watch.take(msg)
            if stop():
                return
            msg = link.recv_match(blocking=False)
    except ConnectionError as e:
        # udpout to a port nobody listens on: the kernel's "connection refused".
        raise LinkError(f"nobody answers there ({e.strerror or e}): is marine-sitl running?")


# Options whose values may start with a minus sign ("--controls -0.3,0.3"), which argparse
# would take for an option of their own.
SIGNED_OPTIONS = ("--pwm", "--controls", "--home")


def join_signed_values(argv):
    """Rewrites `--controls -0.3,…` as `--controls=-0.3,…` so that argparse keeps it whole."""
    def negative(text):
        return text.startswith("-") and (text[1:2].isdigit() or text[1:2] == ".")

    out, i = [], 0
    while i < len(argv):
        if argv[i] in SIGNED_OPTIONS and i + 1 < len(argv) and negative(argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def parse_args(argv):
    p = argparse.ArgumentParser(prog="drive.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default="udpout:127.0.0.1:14560",
                   help="pymavlink connection string: udpout:HOST:PORT for `--link mavlink:udpin:…`, "
                        "tcp:HOST:PORT for tcpin (default %(default)s)")
    p.add_argument("--pwm", action="append", metavar="US,US,…[@T0:T1]", help="pulse widths for SERVO1.. (repeat for segments)")
    p.add_argument("--controls", action="append", metavar="C,C,…[@T0:T1]", help="HIL_ACTUATOR_CONTROLS in -1..1 (repeat for segments)")
    p.add_argument("--csv", metavar="FILE", help="pattern file: t, then one column per output")
    p.add_argument("--kind", choices=["pwm", "controls"], help="what the --csv values are (default: told by their range)")
    p.add_argument("--duration", type=float, help="seconds to drive (default: the pattern's end)")
    p.add_argument("--clock", choices=["sim", "wall"], default="sim",
                   help="pattern times in the vehicle's simulated seconds (default) or wall-clock seconds")
    p.add_argument("--rate", type=float, default=50.0, help="actuator messages per wall second (default %(default)s)")
    p.add_argument("--vehicle", metavar="FILE.toml", help="the vehicle file: its home is the origin, its water density gives depth")
    p.add_argument("--home", metavar="LAT,LON[,ALT]", help="origin of north/east/down (default: the first position received)")
    p.add_argument("--out", metavar="FILE.csv", help="save the state received (columns as marine-sitl simulate --out)")
    p.add_argument("--timeout", type=float, help="give up after this many wall seconds (default 10 + 3 × duration)")
    p.add_argument("--signing-key", metavar="FILE", help="sign with this MAVLink 2 key (32 bytes or 64 hex digits), as marine-sitl run --signing-key")
    p.add_argument("--signing-passphrase-file", metavar="FILE", help="sign with the key made from this file's passphrase (SHA-256, as MAVProxy)")
    args = p.parse_args(join_signed_values(sys.argv[1:] if argv is None else argv))
    if args.duration is not None and not 0.0 < args.duration < math.inf:
        raise UsageError(f"--duration {args.duration:g}: must be a positive number of seconds")
    if not 0.0 < args.rate <= 1000.0:
        raise UsageError(f"--rate {args.rate:g}: must be in (0, 1000] messages per second")
    return args


# The columns of `marine-sitl simulate --out`, then the pressure sensor's depth.
OUT_COLUMNS = "t,x,y,z,phi,theta,psi,u,v,w,p,q,r,depth".split(",")


def open_output(path):
    try:
        return open(path, "w", newline="")
    except OSError as e:
        raise UsageError(f"--out {path}: {e.strerror}")


def main(argv=None):
    try:
        args = parse_args(argv)
        pattern = build_pattern(args)
        if args.duration is None and pattern.end() is None:
            raise UsageError("the pattern has no end: give --duration or windows @T0:T1")
        if args.duration is None and pattern.end() <= 0.0:
            raise UsageError("the pattern ends at 0 s: give --duration or a later last row")
        env = load_environment(args)
        out_file = open_output(args.out) if args.out else None
        try:
            writer = None
            if out_file is not None:
                writer = csv.writer(out_file)
                writer.writerow(OUT_COLUMNS + pattern.column_names())
            drive(args, pattern, env, writer)
        finally:
            if out_file is not None:
                out_file.close()
    except UsageError as e:
        print(f"drive.py: {e}", file=sys.stderr)
        return 2
    except LinkError as e:
        print(f"drive.py: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
