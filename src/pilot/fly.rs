//! The pilot's flight, as a pilot and a ground station would fly it: find the autopilot, arm it
//! with its normal checks, hold the sticks for timed phases, fly a mission in AUTO — and note,
//! in the autopilot's own clock, when each thing happened, so that the flight can be judged on
//! the simulator's truth. The same steps as `tools/pilot.py`, which stays as the pymavlink
//! example.

use super::autopilot::{self, Flavour, Sticks};
use super::plan::{Phase, Waypoint};
use crate::link::mavlink_codec::{MavDecoder, MavEncoder};
use crate::link::peer_socket::{PeerAddr, PeerSocket};
use mavlink::dialects::ardupilotmega::*;
use mavlink::MavHeader;
use std::time::{Duration, Instant};

/// Sticks go out at 100 Hz of wall time: an autopilot running several times faster than real
/// time still hears from its pilot well within its radio-loss timeout (PX4: 0.5 s).
const STICK_PERIOD: Duration = Duration::from_millis(10);
/// How often a command the autopilot has not yet obeyed (a mode, arming) is sent again.
const RETRY: Duration = Duration::from_secs(2);

/// What to fly.
#[derive(Debug, Clone)]
pub struct Options {
    pub flavour: Flavour,
    /// `tcp:HOST:PORT` (ArduPilot's SERIAL0) or `udpout:HOST:PORT` (PX4's ground-station port).
    pub connect: String,
    /// The mode to arm in and fly the phases in.
    pub mode: String,
    pub phases: Vec<Phase>,
    pub mission: Option<Vec<Waypoint>>,
    /// Fly the mission before the phases (from home).
    pub mission_first: bool,
    /// Start the mission at this autopilot time (s), not sooner.
    pub mission_at_s: Option<f64>,
    /// Autopilot seconds the mission may take.
    pub mission_timeout_s: f64,
    /// PX4: fly the phases in OFFBOARD with attitude and thrust setpoints.
    pub offboard: bool,
    /// Wall-clock seconds for everything.
    pub timeout: Duration,
}

/// What happened, in seconds of the autopilot's clock.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Flight {
    pub armed_s: Option<f64>,
    /// (name, start, end).
    pub phases: Vec<(String, f64, f64)>,
    /// (start, end) of the mission.
    pub mission: Option<(f64, f64)>,
    /// (sequence number, time) of each MISSION_ITEM_REACHED.
    pub reached: Vec<(u32, f64)>,
    /// The autopilot's STATUSTEXTs, with their time.
    pub texts: Vec<(f64, String)>,
    /// Flown to the end (disarmed after).
    pub ok: bool,
    /// Why not.
    pub failure: Option<String>,
}

impl Flight {
    #[cfg(test)]
    fn with_texts(armed_s: f64, texts: &[(f64, &str)]) -> Flight {
        Flight {
            armed_s: Some(armed_s),
            texts: texts.iter().map(|(t, s)| (*t, s.to_string())).collect(),
            ..Flight::default()
        }
    }

    pub fn phase(&self, name: &str) -> Option<(f64, f64)> {
        self.phases
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, a, b)| (*a, *b))
    }

    /// The failsafes the autopilot said it entered once armed (ArduPilot's `… Failsafe`,
    /// PX4's `Failsafe activated`); the ones it says are cleared (Rover prints `EKF failsafe
    /// cleared` as it boots) are not events.
    pub fn failsafes(&self) -> Vec<&str> {
        let armed = self.armed_s.unwrap_or(f64::INFINITY);
        self.texts
            .iter()
            .filter(|(t, _)| *t >= armed)
            .map(|(_, t)| t.as_str())
            .filter(|t| {
                let t = t.to_ascii_lowercase();
                t.contains("failsafe") && !t.contains("clear")
            })
            .collect()
    }
}

/// Why a flight stopped short.
struct Stop(String);

/// Flies `opts` and returns what happened; `say` gets each event as a line (as
/// `tools/pilot.py` prints them: `armed T`, `phase NAME START END`, `mission_start T`,
/// `reached SEQ T`, `mission_done T`, `result ok`; times in ms of the autopilot's clock).
pub fn fly(opts: &Options, say: &mut dyn FnMut(&str)) -> Flight {
    let mut pilot = match Pilot::connect(opts) {
        Ok(p) => p,
        Err(e) => {
            return Flight {
                failure: Some(e),
                ..Flight::default()
            }
        }
    };
    let result = pilot.run(opts, say);
    let mut flight = std::mem::take(&mut pilot.flight);
    match result {
        Ok(()) => {
            flight.ok = true;
            say("result ok");
        }
        Err(Stop(why)) => {
            say(&format!("result fail {why}"));
            flight.failure = Some(why);
        }
    }
    flight
}

struct Pilot {
    flavour: Flavour,
    socket: PeerSocket,
    decoder: MavDecoder,
    encoder: MavEncoder,
    incoming: Vec<u8>,
    outgoing: Vec<u8>,
    target: (u8, u8),
    boot_ms: u64,
    yaw: f64,
    deadline: Instant,
    last_heartbeat: Instant,
    /// PX4 arms a UUV only with the throttle stick low.
    arming: bool,
    in_offboard: bool,
    /// The heading OFFBOARD holds, turned by the yaw stick.
    offboard_yaw: f64,
    flight: Flight,
}

impl Pilot {
    fn connect(opts: &Options) -> Result<Pilot, String> {
        let addr = PeerAddr::parse(&opts.connect).map_err(|e| format!("--connect {e}"))?;
        let socket = PeerSocket::open(&addr).map_err(|e| format!("{}: {e}", opts.connect))?;
        Ok(Pilot {
            flavour: opts.flavour,
            socket,
            decoder: MavDecoder::new(),
            encoder: MavEncoder::new(255, 190),
            incoming: Vec::with_capacity(4096),
            outgoing: Vec::with_capacity(1024),
            target: (0, 0),
            boot_ms: 0,
            yaw: 0.0,
            deadline: Instant::now() + opts.timeout,
            last_heartbeat: Instant::now() - Duration::from_secs(1),
            arming: false,
            in_offboard: false,
            offboard_yaw: 0.0,
            flight: Flight::default(),
        })
    }

    fn now_s(&self) -> f64 {
        self.boot_ms as f64 / 1000.0
    }

    fn check_time(&self, what: &str) -> Result<(), Stop> {
        if Instant::now() > self.deadline {
            return Err(Stop(format!("timeout {what}")));
        }
        Ok(())
    }

    fn send(&mut self, msg: &MavMessage) {
        self.encoder.encode(msg, &mut self.outgoing);
    }

    /// Sends what is queued and our heartbeat (5 Hz: PX4 answers a UDP peer only once it has
    /// heard from it), and waits up to `wait` for messages from the autopilot.
    fn pump(&mut self, wait: Duration) -> Vec<MavMessage> {
        let until = Instant::now() + wait;
        let mut got = Vec::new();
        loop {
            if self.last_heartbeat.elapsed() > Duration::from_millis(200) {
                self.send(&autopilot::gcs_heartbeat());
                self.last_heartbeat = Instant::now();
            }
            self.incoming.clear();
            let out = std::mem::take(&mut self.outgoing);
            self.socket.exchange(&out, &mut self.incoming);
            self.outgoing = out;
            self.outgoing.clear();
            if !self.incoming.is_empty() {
                self.decoder.push(&self.incoming);
                while let Some(item) = self.decoder.next_message() {
                    if let Ok((header, msg)) = item {
                        if let Some(m) = self.take(header, msg) {
                            got.push(m);
                        }
                    }
                }
            }
            if !got.is_empty() || Instant::now() >= until {
                return got;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Keeps the autopilot's messages (and its clock, reached waypoints and texts); `None` for
    /// everyone else's (a ground station's, a companion's that the autopilot forwards).
    fn take(&mut self, header: MavHeader, msg: MavMessage) -> Option<MavMessage> {
        let (sys, comp) = (header.system_id as u8, header.component_id);
        if self.target == (0, 0) {
            // Not yet found: only a heartbeat of an autopilot.
            if let MavMessage::HEARTBEAT(h) = &msg {
                if h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                    && h.mavtype != MavType::MAV_TYPE_GCS
                {
                    self.target = (sys, comp);
                    return Some(msg);
                }
            }
            return None;
        }
        let ours = sys == self.target.0
            && (!matches!(msg, MavMessage::HEARTBEAT(_)) || comp == self.target.1);
        if !ours {
            return None;
        }
        let t = match &msg {
            MavMessage::SYSTEM_TIME(m) => Some(m.time_boot_ms),
            MavMessage::ATTITUDE(m) => Some(m.time_boot_ms),
            MavMessage::GLOBAL_POSITION_INT(m) => Some(m.time_boot_ms),
            _ => None,
        };
        if let Some(t) = t {
            self.boot_ms = self.boot_ms.max(u64::from(t));
        }
        match &msg {
            MavMessage::ATTITUDE(m) => self.yaw = f64::from(m.yaw),
            MavMessage::STATUSTEXT(m) => {
                let text = m.text.to_str().unwrap_or("").trim_end_matches('\0').trim();
                self.flight.texts.push((self.now_s(), text.to_string()));
            }
            MavMessage::MISSION_ITEM_REACHED(m) => {
                let seq = u32::from(m.seq);
                if !self.flight.reached.iter().any(|(s, _)| *s == seq) {
                    self.flight.reached.push((seq, self.now_s()));
                }
            }
            _ => {}
        }
        Some(msg)
    }

    fn sticks(&mut self, s: Sticks) {
        let m = autopilot::sticks(self.flavour, self.target.0, self.target.1, s, self.arming);
        self.send(&m);
    }

    fn release(&mut self) {
        let m = autopilot::release(self.flavour, self.target.0, self.target.1);
        self.send(&m);
    }

    fn set_mode(&mut self, name: &str) -> Result<(), Stop> {
        let mode = self.flavour.mode(name).map_err(Stop)?;
        let m = autopilot::set_mode(self.flavour, self.target.0, self.target.1, mode);
        self.send(&m);
        Ok(())
    }

    fn heartbeat_mode(&self, msgs: &[MavMessage], name: &str) -> Option<(bool, bool)> {
        let mode = self.flavour.mode(name).ok()?;
        msgs.iter().rev().find_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some((
                self.flavour.in_mode(h.custom_mode, mode),
                h.base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
            )),
            _ => None,
        })
    }

    fn run(&mut self, opts: &Options, say: &mut dyn FnMut(&str)) -> Result<(), Stop> {
        // The autopilot's own heartbeat.
        let found = Instant::now();
        while self.target == (0, 0) {
            if found.elapsed() > Duration::from_secs(60) || Instant::now() > self.deadline {
                return Err(Stop("no heartbeat from the autopilot".into()));
            }
            self.pump(Duration::from_millis(100));
        }
        let (sys, comp) = self.target;
        // Its clock first: every time below is on it. ATTITUDE at 10 Hz carries it (and the
        // heading), asked for until it comes.
        let mut asked: Option<Instant> = None;
        while self.boot_ms == 0 {
            self.check_time("first message")?;
            if asked.is_none_or(|t| t.elapsed() > RETRY) {
                self.send(&autopilot::command(
                    sys,
                    comp,
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    [30.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ));
                asked = Some(Instant::now());
            }
            self.sticks(Sticks::CENTRED);
            self.pump(STICK_PERIOD);
        }
        self.arm(&opts.mode, say)?;
        if let (Some(wps), true) = (&opts.mission, opts.mission_first) {
            self.fly_mission(wps, opts, say)?;
            self.ensure_mode(&opts.mode, |p| p.release())?;
        }
        for phase in &opts.phases {
            if opts.offboard {
                self.offboard_phase(phase, say)?;
            } else {
                self.phase(phase, say)?;
            }
        }
        if let (Some(wps), false) = (&opts.mission, opts.mission_first) {
            self.fly_mission(wps, opts, say)?;
        }
        self.release();
        let m = autopilot::arm(sys, comp, false);
        self.send(&m);
        self.pump(Duration::from_millis(50));
        Ok(())
    }

    fn arm(&mut self, mode: &str, say: &mut dyn FnMut(&str)) -> Result<(), Stop> {
        self.flavour.mode(mode).map_err(Stop)?;
        self.arming = matches!(self.flavour, Flavour::Px4 { uuv: true });
        let mut last_try: Option<Instant> = None;
        loop {
            self.check_time("arming")?;
            self.sticks(Sticks::CENTRED);
            if last_try.is_none_or(|t| t.elapsed() > RETRY) {
                self.set_mode(mode)?;
                let m = autopilot::arm(self.target.0, self.target.1, true);
                self.send(&m);
                last_try = Some(Instant::now());
            }
            let msgs = self.pump(STICK_PERIOD);
            if let Some((true, true)) = self.heartbeat_mode(&msgs, mode) {
                self.arming = false;
                self.flight.armed_s = Some(self.now_s());
                say(&format!("armed {}", self.boot_ms));
                return Ok(());
            }
        }
    }

    /// Asks for a mode until the autopilot's heartbeat shows it (AUTO waits for a position
    /// estimate, for example), doing `keep_alive` meanwhile.
    fn ensure_mode(&mut self, name: &str, keep_alive: impl Fn(&mut Pilot)) -> Result<(), Stop> {
        let mut last_try: Option<Instant> = None;
        loop {
            self.check_time(&format!("mode {name}"))?;
            if last_try.is_none_or(|t| t.elapsed() > RETRY) {
                self.set_mode(name)?;
                last_try = Some(Instant::now());
            }
            keep_alive(self);
            let msgs = self.pump(STICK_PERIOD);
            if let Some((true, _)) = self.heartbeat_mode(&msgs, name) {
                return Ok(());
            }
        }
    }

    /// Reads the autopilot until `done`, calling `every` each stick period: the sticks or
    /// setpoints it must keep hearing.
    fn hold_until(
        &mut self,
        what: &str,
        done: impl Fn(&Pilot) -> Result<bool, Stop>,
        every: impl Fn(&mut Pilot),
    ) -> Result<(), Stop> {
        let mut last: Option<Instant> = None;
        while !done(self)? {
            self.check_time(what)?;
            if last.is_none_or(|t| t.elapsed() >= STICK_PERIOD) {
                every(self);
                last = Some(Instant::now());
            }
            self.pump(STICK_PERIOD);
        }
        Ok(())
    }

    fn phase(&mut self, phase: &Phase, say: &mut dyn FnMut(&str)) -> Result<(), Stop> {
        if let Some(mode) = &phase.mode {
            self.ensure_mode(mode, |p| p.release())?;
        }
        let start = self.boot_ms;
        let end = start + (phase.seconds * 1000.0).round() as u64;
        let sticks = phase.sticks;
        self.hold_until(
            &format!("phase {}", phase.name),
            |p| Ok(p.boot_ms >= end),
            |p| p.sticks(sticks),
        )?;
        self.record_phase(&phase.name, start, say);
        Ok(())
    }

    fn record_phase(&mut self, name: &str, start: u64, say: &mut dyn FnMut(&str)) {
        self.flight.phases.push((
            name.to_string(),
            start as f64 / 1000.0,
            self.boot_ms as f64 / 1000.0,
        ));
        say(&format!("phase {name} {start} {}", self.boot_ms));
    }

    /// Level at `yaw` (rad) with `forward` thrust: PX4 puts a submarine's `thrust` on its body
    /// x axis (MavlinkReceiver::fill_thrust).
    fn attitude_target(&mut self, yaw: f64, forward: f64) {
        let (cy, sy) = ((yaw / 2.0).cos() as f32, (yaw / 2.0).sin() as f32);
        let m = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: self.boot_ms as u32,
            q: [cy, 0.0, 0.0, sy],
            body_roll_rate: 0.0,
            body_pitch_rate: 0.0,
            body_yaw_rate: 0.0,
            thrust: forward as f32,
            target_system: self.target.0,
            target_component: self.target.1,
            // Ignore the body rates.
            type_mask: AttitudeTargetTypemask::from_bits_truncate(7),
            thrust_body: [0.0; 3],
        });
        self.send(&m);
    }

    /// A phase in PX4's OFFBOARD: level, a heading that turns at 30°/s × YAW from where it
    /// was, FORWARD thrust (PX4 v1.16's UUV can be driven no other way).
    fn offboard_phase(&mut self, phase: &Phase, say: &mut dyn FnMut(&str)) -> Result<(), Stop> {
        let yaw_stick = phase.sticks.yaw;
        let forward = phase.sticks.forward;
        if !self.in_offboard {
            let yaw = self.yaw;
            // PX4 takes OFFBOARD only once setpoints are flowing.
            let until = Instant::now() + Duration::from_secs(1);
            while Instant::now() < until {
                self.attitude_target(yaw, 0.0);
                self.sticks(Sticks::CENTRED);
                self.pump(STICK_PERIOD);
            }
            self.in_offboard = true;
            self.ensure_mode("OFFBOARD", move |p| {
                p.attitude_target(yaw, 0.0);
                // Or PX4 takes the silence for a lost radio.
                p.sticks(Sticks::CENTRED);
            })?;
            self.offboard_yaw = yaw;
        }
        let start = self.boot_ms;
        let end = start + (phase.seconds * 1000.0).round() as u64;
        let mut last_ms = self.boot_ms;
        while self.boot_ms < end {
            self.check_time(&format!("phase {}", phase.name))?;
            self.offboard_yaw +=
                30f64.to_radians() * yaw_stick * (self.boot_ms - last_ms) as f64 / 1000.0;
            last_ms = self.boot_ms;
            let yaw = self.offboard_yaw;
            self.attitude_target(yaw, forward);
            self.sticks(Sticks::CENTRED);
            self.pump(STICK_PERIOD);
        }
        self.record_phase(&phase.name, start, say);
        Ok(())
    }

    /// MISSION_COUNT, then MISSION_ITEM_INT for each request, until MISSION_ACK; the count is
    /// sent again if no request comes within 2 s. ArduPilot's item 0 is home (a placeholder it
    /// replaces).
    fn upload_mission(&mut self, waypoints: &[Waypoint]) -> Result<usize, Stop> {
        let (sys, comp) = self.target;
        let mut items: Vec<Waypoint> = Vec::new();
        if !self.flavour.is_px4() {
            items.push(waypoints[0]);
        }
        items.extend_from_slice(waypoints);
        self.send(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: sys,
            target_component: comp,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }));
        // The clear's acknowledgement first, so that it is not taken for the upload's.
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            let msgs = self.pump(STICK_PERIOD);
            if msgs.iter().any(|m| matches!(m, MavMessage::MISSION_ACK(_))) {
                break;
            }
        }
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: sys,
            target_component: comp,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        });
        self.send(&count);
        let mut sent = vec![false; items.len()];
        let mut last_request = Instant::now();
        let mut tries = 0;
        loop {
            self.check_time("mission upload")?;
            if last_request.elapsed() > RETRY && !sent.iter().all(|&s| s) {
                tries += 1;
                if tries > 5 {
                    return Err(Stop("mission upload: no request for its items".into()));
                }
                self.send(&count);
                last_request = Instant::now();
            }
            for msg in self.pump(STICK_PERIOD) {
                #[allow(deprecated)] // what older autopilots still ask with
                let seq = match &msg {
                    MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
                    MavMessage::MISSION_REQUEST(r) => Some(r.seq),
                    _ => None,
                };
                if let Some(seq) = seq {
                    last_request = Instant::now();
                    let Some(wp) = items.get(usize::from(seq)) else {
                        continue;
                    };
                    self.send(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                        param1: 0.0,
                        param2: 1.0,
                        param3: 0.0,
                        param4: f32::NAN,
                        x: (wp.lat_deg * 1e7).round() as i32,
                        y: (wp.lon_deg * 1e7).round() as i32,
                        z: 0.0,
                        seq,
                        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                        target_system: sys,
                        target_component: comp,
                        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                        current: 0,
                        autocontinue: 1,
                        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                    }));
                    sent[usize::from(seq)] = true;
                }
                if let MavMessage::MISSION_ACK(a) = &msg {
                    if sent.iter().all(|&s| s) {
                        if a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED {
                            return Err(Stop(format!("mission rejected: {:?}", a.mavtype)));
                        }
                        return Ok(items.len());
                    }
                }
            }
        }
    }

    fn fly_mission(
        &mut self,
        waypoints: &[Waypoint],
        opts: &Options,
        say: &mut dyn FnMut(&str),
    ) -> Result<(), Stop> {
        let n = self.upload_mission(waypoints)?;
        let last_seq = (n - 1) as u32;
        if let Some(at) = opts.mission_at_s {
            // Not before this autopilot time: in lockstep its clock is the simulation's, so a
            // case in a sea meets the same waves at the start however long arming took.
            let at_ms = (at * 1000.0) as u64;
            self.hold_until("mission start", |p| Ok(p.boot_ms >= at_ms), |p| p.release())?;
        }
        self.ensure_mode(self.flavour.mission_mode(), |p| p.release())?;
        if self.flavour.is_px4() {
            let m = autopilot::command(
                self.target.0,
                self.target.1,
                MavCmd::MAV_CMD_MISSION_START,
                [0.0; 7],
            );
            self.send(&m);
        }
        say(&format!("mission_start {}", self.boot_ms));
        let start = self.boot_ms;
        let limit_ms = (opts.mission_timeout_s * 1000.0) as u64;
        // Rover: no override, the mission steers; PX4: centred sticks, or it takes the silence
        // for a lost radio and fails safe.
        self.hold_until(
            "mission",
            |p| {
                if p.boot_ms - start > limit_ms {
                    let seqs: Vec<u32> = p.flight.reached.iter().map(|r| r.0).collect();
                    return Err(Stop(format!(
                        "mission not finished in {} s (reached {seqs:?})",
                        opts.mission_timeout_s
                    )));
                }
                Ok(p.flight.reached.iter().any(|(s, _)| *s == last_seq))
            },
            |p| p.release(),
        )?;
        for (seq, t) in &self.flight.reached {
            say(&format!("reached {seq} {:.0}", t * 1000.0));
        }
        self.flight.mission = Some((start as f64 / 1000.0, self.now_s()));
        say(&format!("mission_done {}", self.boot_ms));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failsafes_are_the_ones_entered_once_armed() {
        let f = Flight::with_texts(
            10.0,
            &[
                (2.0, "EKF failsafe cleared"),
                (5.0, "Radio Failsafe"),
                (20.0, "Failsafe: battery low"),
                (30.0, "Radio Failsafe Cleared"),
                (40.0, "Failsafe activated"),
            ],
        );
        assert_eq!(
            f.failsafes(),
            vec!["Failsafe: battery low", "Failsafe activated"]
        );
    }
}
