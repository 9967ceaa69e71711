#!/usr/bin/env python3
"""Fly a real autopilot (ArduSub, ArduPilot Rover or PX4, in SITL against marine-sitl) as a pilot
and a ground station would: arm with its normal checks, hold the sticks for timed phases, fly
a mission in AUTO — and print, in the autopilot's own clock, when each thing happened, so that
the flight can be judged on marine-sitl's truth log.

    python3 tools/pilot.py --autopilot ardusub --connect tcp:127.0.0.1:5760 --mode MANUAL \\
        --phase descend:8:0,0,-0.5,0 --phase forward:10:0.5,0,0,0
    python3 tools/pilot.py --autopilot rover --connect tcp:127.0.0.1:5760 --mode MANUAL \\
        --phase forward:6:0.6,0,0,0 --phase right:6:0.3,0,0,1 \\
        --mission "-35.3629,149.1652;-35.3629,149.1656" --mission-timeout 200

A phase is NAME:SECONDS:FORWARD,LATERAL,VERTICAL,YAW with each stick in −1..1 (VERTICAL up
positive; YAW right positive), held for SECONDS of the autopilot's time. Sticks reach the
autopilot the way it takes them from a ground station:
  ardusub  MANUAL_CONTROL x, y = forward, lateral ×1000; z = 500 + 500·vertical; r = yaw ×1000
  rover    RC_CHANNELS_OVERRIDE ch1 steering, ch3 throttle, ch4 lateral (1500 ± 500)
  px4      MANUAL_CONTROL z = 500 + 500·forward (the throttle: rovers' and boats' speed,
           a UUV's forward thrust in MANUAL), y = yaw for rovers and boats (they steer
           with the roll stick; a UUV's roll stick is its roll torque), r = yaw; x (a
           UUV's pitch torque) 0. PX4 v1.16's UUV has no vertical or lateral stick in MANUAL.
A --phase whose NAME starts with `mode=` switches mode first (e.g. `mode=ALT_HOLD:15:0,0,0,0`).

--offboard flies the phases in PX4's OFFBOARD mode instead, with SET_ATTITUDE_TARGET: level,
a heading that turns at 30°/s × YAW from where it was, and FORWARD thrust (PX4 v1.16's UUV can
be driven no other way: in MANUAL and STABILIZED its attitude controller publishes nothing).

Output lines (times are the autopilot's boot time in ms):
  armed T            phase NAME START END            mission_start T
  reached SEQ T      mission_done T                  result ok
Needs pymavlink (pip install -r tools/requirements.txt).
"""
import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


# Sticks go out at 100 Hz of wall time: an autopilot running several times faster than real
# time still hears from its pilot well within its radio-loss timeout (PX4: 0.5 s).
STICK_PERIOD_S = 0.01


def parse_phase(text):
    try:
        name, secs, sticks = text.split(":")
        values = [float(v) for v in sticks.split(",")]
        if len(values) != 4 or any(abs(v) > 1.0 for v in values):
            raise ValueError
        return name, float(secs), values
    except ValueError:
        raise argparse.ArgumentTypeError(f"--phase {text}: expected NAME:SECONDS:F,L,V,Y with sticks in -1..1")


def parse_mission(text):
    try:
        return [tuple(float(v) for v in wp.split(",")) for wp in text.split(";") if wp]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--mission {text}: expected LAT,LON;LAT,LON;…")


class Pilot:
    def __init__(self, args):
        self.args = args
        self.kind = args.autopilot
        self.m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
        self.boot_ms = 0
        self.deadline = time.monotonic() + args.timeout
        self.reached = []
        self.last_heartbeat = 0.0
        self.yaw = 0.0
        # PX4 arms a UUV only with the throttle stick low ("Arming denied: high throttle").
        self.arming_uuv = False
        self.in_offboard = False
        self.yaw_sp = 0.0

    def out(self, line):
        print(line, flush=True)

    def check_time(self, what):
        if time.monotonic() > self.deadline:
            self.out(f"result fail timeout {what}")
            sys.exit(3)

    def pump(self, block=False):
        """Sends our ground-station heartbeat once a second (PX4 answers a UDP peer only once
        it has heard from it) and reads what has arrived; returns the messages."""
        if time.monotonic() - self.last_heartbeat > 0.2:
            self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_heartbeat = time.monotonic()
        msgs = []
        msg = self.m.recv_match(blocking=block, timeout=0.01)
        while msg is not None:
            ours = msg.get_srcSystem() == self.m.target_system and (
                msg.get_type() != "HEARTBEAT" or msg.get_srcComponent() == self.m.target_component)
            if ours:
                t = msg.get_type()
                if hasattr(msg, "time_boot_ms") and t in ("SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT"):
                    self.boot_ms = max(self.boot_ms, msg.time_boot_ms)
                if t == "ATTITUDE":
                    self.yaw = msg.yaw
                if t == "STATUSTEXT":
                    self.out(f"# {self.kind}: {msg.text}")
                if t == "MISSION_ITEM_REACHED":
                    if msg.seq not in self.reached:
                        self.reached.append(msg.seq)
                        self.out(f"reached {msg.seq} {self.boot_ms}")
                msgs.append(msg)
            msg = self.m.recv_match(blocking=False)
        return msgs

    def sticks(self, forward, lateral, vertical, yaw):
        m, k = self.m, self.kind
        if k == "ardusub":
            m.mav.manual_control_send(m.target_system, int(1000 * forward), int(1000 * lateral),
                                      int(500 + 500 * vertical), int(1000 * yaw), 0)
        elif k == "rover":
            ch = [65535] * 18
            ch[0] = int(1500 + 500 * yaw)
            ch[2] = int(1500 + 500 * forward)
            ch[3] = int(1500 + 500 * lateral)
            m.mav.rc_channels_override_send(m.target_system, m.target_component, *ch)
        else:  # px4
            roll = 0.0 if self.args.px4_uuv else yaw
            throttle = -1.0 if self.arming_uuv else forward
            m.mav.manual_control_send(m.target_system, 0, int(1000 * roll),
                                      int(500 + 500 * throttle), int(1000 * yaw), 0)

    def release_sticks(self):
        if self.kind == "rover":
            self.m.mav.rc_channels_override_send(self.m.target_system, self.m.target_component, *([0] * 18))
        else:
            self.sticks(0, 0, 0, 0)

    def hold(self, sticks, seconds_wall):
        end = time.monotonic() + seconds_wall
        while time.monotonic() < end:
            self.sticks(*sticks)
            self.pump(block=True)

    def set_mode(self, name):
        modes = self.m.mode_mapping()
        if name not in modes:
            self.out(f"result fail unknown mode {name} (known: {sorted(modes)})")
            sys.exit(2)
        if self.kind == "px4":
            main_mode, sub_mode = modes[name][1], modes[name][2]
            self.m.mav.command_long_send(self.m.target_system, self.m.target_component,
                                         mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                                         mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                         main_mode, sub_mode, 0, 0, 0, 0)
        else:
            self.m.set_mode(modes[name])

    def ensure_mode(self, name):
        """Asks for a mode until the autopilot's heartbeat shows it (AUTO waits for a position
        estimate, for example)."""
        self.ensure_mode_with(self.release_sticks, name)

    def ensure_mode_with(self, keep_alive, name):
        last_try = 0.0
        while True:
            self.check_time(f"mode {name}")
            if time.monotonic() - last_try > 2.0:
                self.set_mode(name)
                last_try = time.monotonic()
            keep_alive()
            for msg in self.pump(block=True):
                if msg.get_type() == "HEARTBEAT" and msg.type != mavutil.mavlink.MAV_TYPE_GCS:
                    if self.current_mode_is(msg, name):
                        return

    def current_mode_is(self, hb, name):
        try:
            return mavutil.mode_string_v10(hb) == name
        except Exception:
            return False

    def arm(self, mode):
        last_try = 0.0
        self.arming_uuv = self.kind == "px4" and self.args.px4_uuv
        while True:
            self.check_time("arming")
            self.sticks(0, 0, 0, 0)
            if time.monotonic() - last_try > 2.0:
                self.set_mode(mode)
                self.m.arducopter_arm()
                last_try = time.monotonic()
            for msg in self.pump(block=True):
                if msg.get_type() == "HEARTBEAT" and msg.type != mavutil.mavlink.MAV_TYPE_GCS:
                    armed = msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                    if armed and self.current_mode_is(msg, mode):
                        self.arming_uuv = False
                        self.out(f"armed {self.boot_ms}")
                        return

    def attitude_target(self, yaw, forward):
        """Level at `yaw` (rad) with `forward` thrust: PX4 puts a submarine's `thrust` on its
        body x axis (MavlinkReceiver::fill_thrust)."""
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        ignore_rates = 7
        self.m.mav.set_attitude_target_send(
            self.boot_ms, self.m.target_system, self.m.target_component, ignore_rates,
            [cy, 0.0, 0.0, sy], 0.0, 0.0, 0.0, forward)

    def hold_until(self, what, done, every):
        """Reads the autopilot until `done()`, calling `every()` each STICK_PERIOD_S: the
        sticks or setpoints it must keep hearing (PX4 takes silence for a lost radio)."""
        last = 0.0
        while not done():
            self.check_time(what)
            if time.monotonic() - last > STICK_PERIOD_S:
                every()
                last = time.monotonic()
            self.pump(block=True)

    def offboard_phase(self, name, seconds, sticks):
        forward, _lateral, _vertical, yaw_stick = sticks
        if not self.in_offboard:
            self.yaw_sp = self.yaw
            # PX4 takes OFFBOARD only once setpoints are flowing.
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                self.attitude_target(self.yaw_sp, 0)
                self.sticks(0, 0, 0, 0)
                self.pump(block=True)
            self.in_offboard = True
            def keep_alive():
                self.attitude_target(self.yaw_sp, 0)
                self.sticks(0, 0, 0, 0)  # or PX4 takes the silence for a lost radio
            self.ensure_mode_with(keep_alive, "OFFBOARD")
        start = self.boot_ms
        end = start + seconds * 1000.0
        last_ms = self.boot_ms

        def setpoints():
            nonlocal last_ms
            self.yaw_sp += math.radians(30.0) * yaw_stick * (self.boot_ms - last_ms) / 1000.0
            last_ms = self.boot_ms
            self.attitude_target(self.yaw_sp, forward)
            self.sticks(0, 0, 0, 0)

        self.hold_until(f"phase {name}", lambda: self.boot_ms >= end, setpoints)
        self.out(f"phase {name} {start} {self.boot_ms}")

    def phase(self, name, seconds, sticks):
        if self.args.offboard:
            return self.offboard_phase(name, seconds, sticks)
        if name.startswith("mode="):
            self.ensure_mode(name[len("mode="):])
        start = self.boot_ms
        end = start + seconds * 1000.0
        self.hold_until(f"phase {name}", lambda: self.boot_ms >= end, lambda: self.sticks(*sticks))
        self.out(f"phase {name} {start} {self.boot_ms}")

    def upload_mission(self, waypoints):
        """MISSION_COUNT, then MISSION_ITEM_INT for each request. ArduPilot's item 0 is home."""
        m = self.m
        items = []
        if self.kind != "px4":
            items.append(waypoints[0])  # placeholder home, replaced by the autopilot
        items.extend(waypoints)
        m.mav.mission_clear_all_send(m.target_system, m.target_component)
        # The clear's acknowledgement first, so that it is not taken for the upload's.
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            if any(msg.get_type() == "MISSION_ACK" for msg in self.pump(block=True)):
                break
        m.mav.mission_count_send(m.target_system, m.target_component, len(items))
        sent = set()
        while True:
            self.check_time("mission upload")
            for msg in self.pump(block=True):
                t = msg.get_type()
                if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    seq = msg.seq
                    lat, lon = items[seq]
                    m.mav.mission_item_int_send(
                        m.target_system, m.target_component, seq,
                        mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                        mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, float("nan"),
                        int(lat * 1e7), int(lon * 1e7), 0.0)
                    sent.add(seq)
                elif t == "MISSION_ACK" and len(sent) == len(items):
                    if msg.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
                        self.out(f"result fail mission rejected type {msg.type}")
                        sys.exit(4)
                    return len(items)

    def fly_mission(self, waypoints, timeout_s, at_s=None):
        n = self.upload_mission(waypoints)
        last_seq = n - 1
        if at_s is not None:
            # Not before this autopilot time: its clock is the simulation's in lockstep, so a
            # case in a sea meets the same waves at the start however long arming took.
            self.hold_until("mission start", lambda: self.boot_ms >= at_s * 1000.0, self.release_sticks)
        self.ensure_mode("AUTO" if self.kind != "px4" else "MISSION")
        if self.kind == "px4":
            self.m.mav.command_long_send(self.m.target_system, self.m.target_component,
                                         mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
        self.out(f"mission_start {self.boot_ms}")
        start = self.boot_ms

        def finished():
            if self.boot_ms - start > timeout_s * 1000.0:
                self.out(f"result fail mission not finished in {timeout_s} s (reached {self.reached})")
                sys.exit(5)
            return last_seq in self.reached

        # Rover: no override, the mission steers; PX4: centred sticks, or it takes the silence
        # for a lost radio and fails safe.
        self.hold_until("mission", finished, self.release_sticks)
        self.out(f"mission_done {self.boot_ms}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--autopilot", choices=["ardusub", "rover", "px4"], required=True)
    p.add_argument("--connect", required=True, help="pymavlink connection string")
    p.add_argument("--mode", required=True, help="mode to arm in and fly the phases in")
    p.add_argument("--phase", action="append", type=parse_phase, default=[], help="NAME:SECONDS:F,L,V,Y")
    p.add_argument("--mission", type=parse_mission, help="LAT,LON;LAT,LON;… flown in AUTO after the phases")
    p.add_argument("--mission-timeout", type=float, default=300.0, help="autopilot seconds for the mission")
    p.add_argument("--mission-first", action="store_true", help="fly the mission before the phases (from home)")
    p.add_argument("--mission-at", type=float, help="start the mission at this autopilot time (s), not sooner")
    p.add_argument("--px4-uuv", action="store_true", help="PX4 UUV: arm with the throttle low; no roll stick")
    p.add_argument("--offboard", action="store_true", help="PX4: fly the phases in OFFBOARD (attitude + body thrust)")
    p.add_argument("--timeout", type=float, default=180.0, help="wall-clock seconds for everything")
    args = p.parse_args()

    pilot = Pilot(args)
    start = time.monotonic()
    hb = None
    while hb is None and time.monotonic() - start < 60:
        pilot.pump()
        hb = pilot.m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        # The autopilot's own heartbeat: not a ground station's, nor a companion's that the
        # autopilot forwards (marine-sitl's side channel is one).
        if hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            hb = None
    if hb is None:
        pilot.out("result fail no heartbeat")
        return 2
    pilot.m.target_system, pilot.m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
    m = pilot.m
    m.mav.request_data_stream_send(m.target_system, m.target_component, mavutil.mavlink.MAV_DATA_STREAM_ALL, 10, 1)
    # Wait for the autopilot's clock to show.
    while pilot.boot_ms == 0:
        pilot.check_time("first message")
        pilot.sticks(0, 0, 0, 0)
        pilot.pump(block=True)
    pilot.arm(args.mode)
    if args.mission and args.mission_first:
        pilot.fly_mission(args.mission, args.mission_timeout, args.mission_at)
        pilot.ensure_mode(args.mode)
    for name, secs, sticks in args.phase:
        pilot.phase(name, secs, sticks)
    if args.mission and not args.mission_first:
        pilot.fly_mission(args.mission, args.mission_timeout, args.mission_at)
    pilot.release_sticks()
    m.arducopter_disarm()
    pilot.out("result ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
