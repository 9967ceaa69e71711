//! The code paths the fuzz targets (`fuzz/`) drive, shared with `tests/fuzz_corpus.rs` so that
//! every corpus file the fuzzer kept is replayed by `cargo test` through exactly the same
//! code. Each entry point takes arbitrary bytes, must never panic or hang, and returns what
//! happened so that the replay can check it against what the input is.

use crate::config::{build_vehicle, parse_vehicle_str, ConfigError};
use crate::link::ardupilot::{parse_servo_packet, ArduPilotLink};
use crate::link::hil::{HilSession, SENSOR_STEP_US};
use crate::link::mavlink_codec::{FrameError, MavDecoder};
use crate::link::signing::{LinkSigning, SigningKey};
use crate::sensors::SensorSuite;
use crate::sim::Simulation;
use crate::vehicle::Vehicle;
use std::net::{Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The vehicle the link harnesses drive: 8 thrusters, ArduPilot and MAVLink PWM channel maps
/// and a PX4 control map, so every mapping path is taken.
pub fn base_vehicle() -> &'static Vehicle {
    static VEHICLE: OnceLock<Vehicle> = OnceLock::new();
    VEHICLE.get_or_init(|| {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/bluerov2_heavy.toml");
        crate::config::load_vehicle(&path).expect("the shipped bluerov2_heavy.toml loads")
    })
}

/// Simulated time after which the ArduPilot harness stops feeding datagrams (µs): the
/// fuzzer looks for crashes in parsing, lockstep and mapping, not in minutes of physics (a
/// packet at 1 Hz is a second of it, a gap up to a minute).
const MAX_SIM_US: u64 = 10_000_000;

/// A coarse physics step (20 ms, a fourteenth of the catalogue's stability limit): the
/// fuzzer runs more inputs, and it is still a real simulation.
const HARNESS_DT_US: u64 = 20_000;

/// Steps the MAVLink harness takes at most (one per chunk that brought actuator messages,
/// as the HIL runner steps in lockstep).
const MAX_HIL_STEPS: u32 = 64;

/// What the ArduPilot harness saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ArduPilotOutcome {
    pub datagrams: u64,
    /// Datagrams that [`parse_servo_packet`] accepted.
    pub parsed: u64,
    /// What the link counted as malformed.
    pub malformed: u64,
    /// Replies the link sent.
    pub replies: u64,
}

/// Splits the input into datagrams, each prefixed by its length (one byte: a 40- or 72-byte
/// servo packet fits), parses each with [`parse_servo_packet`] and hands it to an
/// [`ArduPilotLink`] driving a simulation, as the UDP server does. Every reply must be a
/// finite state.
pub fn ardupilot_packets(data: &[u8]) -> ArduPilotOutcome {
    let mut sim = Simulation::new(base_vehicle().clone(), HARNESS_DT_US);
    let mut link = ArduPilotLink::new();
    let from = SocketAddr::from((Ipv4Addr::LOCALHOST, 9003));
    let mut out = ArduPilotOutcome::default();
    let mut rest = data;
    while let Some((&len, tail)) = rest.split_first() {
        let n = usize::from(len).min(tail.len());
        let (datagram, tail) = tail.split_at(n);
        rest = tail;
        out.datagrams += 1;
        let parsed = parse_servo_packet(datagram);
        if parsed.is_ok() {
            out.parsed += 1;
        }
        // (None inside: a reply a `link:drop` fault withheld; there are none here.)
        if let Some((Some(reply), _)) = link.handle(datagram, from, &mut sim) {
            out.replies += 1;
            let reply = String::from_utf8_lossy(reply);
            assert!(
                !reply.contains("NaN") && !reply.contains("inf"),
                "a reply that is not finite: {reply}"
            );
        }
        if sim.time_us > MAX_SIM_US {
            break;
        }
    }
    out.malformed = link.stats.malformed;
    out
}

/// What the MAVLink harness saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MavlinkOutcome {
    /// Messages the session decoded (and applied).
    pub messages: u64,
    /// Frames it dropped as malformed (bad checksum or payload).
    pub malformed: u64,
    /// Frames a signed session refused (unsigned, bad signature, old timestamp).
    pub refused: u64,
    /// Actuator messages among the messages.
    pub actuator_messages: u64,
}

/// Feeds the input to a [`HilSession`] driving a simulation, in chunks of 7 bytes so that
/// frames straddle reads as on a serial line; after a chunk that brought actuator messages
/// it advances one sensor step and emits, as the HIL runner does in lockstep (up to
/// [`MAX_HIL_STEPS`]). The same bytes all at once through a bare [`MavDecoder`] must give the
/// same messages and drops: framing may not depend on how the bytes arrive.
pub fn mavlink_input(data: &[u8]) -> MavlinkOutcome {
    hil_input(data, None)
}

/// The key of the signed corpus (`fuzz/corpus/mavlink_signed/`): public, it signs nothing
/// but test input.
pub const FUZZ_KEY: [u8; 32] = [0x42; 32];

/// [`mavlink_input`] through a session signed with [`FUZZ_KEY`]: the signature checks on every
/// frame the framing finds, each refusal counted, never a panic. The bare decoder of the same
/// bytes all at once checks with a signing of its own (the same key) and must agree, replays
/// and all.
pub fn mavlink_signed_input(data: &[u8]) -> MavlinkOutcome {
    hil_input(data, Some(SigningKey::new(FUZZ_KEY)))
}

fn hil_input(data: &[u8], key: Option<SigningKey>) -> MavlinkOutcome {
    let signing = |key: &Option<SigningKey>| {
        key.as_ref()
            .map(|k| std::sync::Arc::new(LinkSigning::new(k, 1)))
    };
    let vehicle = base_vehicle();
    let mut sim = Simulation::new(vehicle.clone(), HARNESS_DT_US);
    let sensors = SensorSuite::for_vehicle(vehicle, Some(1)).expect("sensors of the base vehicle");
    let mut session = HilSession::new(sensors, vehicle.kind, 1_700_000_000_000_000);
    session.sign_with(signing(&key));
    let (mut actuators, mut steps) = (0u64, 0u32);
    let _ = session.emit(&sim);
    session.sent();
    for chunk in data.chunks(7) {
        let n = session.receive(chunk, &mut sim) as u64;
        actuators += n;
        if n > 0 && steps < MAX_HIL_STEPS {
            steps += 1;
            sim.advance(SENSOR_STEP_US);
            let _ = session.emit(&sim);
            session.sent();
        }
    }
    for (i, c) in sim.commands().iter().enumerate() {
        assert!(
            c.is_finite() && (-1.0..=1.0).contains(c),
            "command {i} = {c} passed the clamp"
        );
    }
    let mut whole = MavDecoder::new();
    whole.verify_with(signing(&key));
    whole.push(data);
    let (mut ok, mut bad, mut refused) = (0u64, 0u64, 0u64);
    while let Some(item) = whole.next_message() {
        match item {
            Ok(_) => ok += 1,
            Err(FrameError::Refused(_)) => refused += 1,
            Err(_) => bad += 1,
        }
    }
    let st = &session.stats;
    let session_refused = session.refused().map_or(0, |r| r.total());
    assert_eq!(
        (st.messages_in, st.malformed, session_refused),
        (ok, bad, refused),
        "decoding in 7-byte chunks and all at once disagree"
    );
    MavlinkOutcome {
        messages: st.messages_in,
        malformed: st.malformed,
        refused: session_refused,
        actuator_messages: actuators,
    }
}

/// What the vehicle-file harness made of the text.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleOutcome {
    /// Not TOML, or not the schema (line, column and key in the message).
    Parse(String),
    /// The schema, but physically invalid (key and reason in the message).
    Invalid(String),
    /// A vehicle: `check`'s report was written and it was simulated for a second, blowing up
    /// or not.
    Built { blew_up: bool },
}

/// Where the fuzzed text pretends to live: beside the shipped vehicles, so that the
/// relative table paths they name resolve.
pub fn vehicle_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/fuzzed.toml")
}

/// Parses the bytes (invalid UTF-8 replaced) as a vehicle file, validates it, and if it is a
/// vehicle, writes `check`'s report (equilibrium, natural periods, stability) and simulates
/// it for a second at 10 ms: a file that loads must not panic anywhere after.
pub fn vehicle_file(data: &[u8]) -> VehicleOutcome {
    let text = String::from_utf8_lossy(data);
    let path = vehicle_path();
    let file = match parse_vehicle_str(&text, &path) {
        Ok(f) => f,
        Err(e) => return VehicleOutcome::Parse(e.to_string()),
    };
    let vehicle = match build_vehicle(&file, &path) {
        Ok(v) => v,
        Err(e @ ConfigError::Parse { .. }) => return VehicleOutcome::Parse(e.to_string()),
        Err(e) => return VehicleOutcome::Invalid(e.to_string()),
    };
    let _ = crate::cli::check_report(&vehicle);
    let mut sim = Simulation::new(vehicle, 10_000);
    for i in 0..sim.vehicle.actuators.len() {
        sim.set_command(i, if i % 2 == 0 { 0.7 } else { -0.4 });
    }
    for _ in 0..100 {
        sim.step();
    }
    let k = sim.kinematics();
    assert!(
        k.position_ned.iter().all(|x| x.is_finite())
            && k.velocity_body.iter().all(|x| x.is_finite())
            && k.specific_force_body.iter().all(|x| x.is_finite()),
        "a state that is not finite got past the blow-up guard: {k:?}"
    );
    VehicleOutcome::Built {
        blew_up: sim.blow_up().is_some(),
    }
}
