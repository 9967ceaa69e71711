//! Every file of the fuzz corpora (fuzz/corpus/<target>/: the seeds, and each crash the
//! fuzzer found, minimised) replayed through the same harness the fuzz target runs
//! (src/fuzz_harness.rs), so that `cargo test` exercises them without the fuzzer. A file
//! named `seed-*` is real input and must be accepted; `garbage-*` must be refused or counted
//! as malformed; `crash-*` (a fixed crash or hang) only has to pass without a panic, plus
//! what its regression test in the same file says; `blowup-*` (a vehicle the fuzzer made that
//! loads and then blows up numerically) must be stopped by the blow-up guard.

use marine_sitl::fuzz_harness::{
    ardupilot_packets, mavlink_input, mavlink_signed_input, vehicle_file, ArduPilotOutcome,
    VehicleOutcome,
};
use marine_sitl::link::ardupilot::{parse_servo_packet, MAGIC_16, MAGIC_32};
use std::path::{Path, PathBuf};

fn corpus(target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(
        files.len() >= 5,
        "{}: the corpus should hold its seeds",
        dir.display()
    );
    files
        .into_iter()
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect()
}

/// The datagrams of a harness input, as `ardupilot_packets` splits them.
fn datagrams(mut data: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    while let Some((&len, tail)) = data.split_first() {
        let n = usize::from(len).min(tail.len());
        out.push(&tail[..n]);
        data = &tail[n..];
    }
    out
}

/// A servo packet is valid iff it has one of the two lengths, that length's magic and a
/// frame rate above zero (SIM_JSON.cpp's checks), written out independently of the parser.
fn is_valid_servo_packet(d: &[u8]) -> bool {
    let magic = match d.len() {
        40 => MAGIC_16,
        72 => MAGIC_32,
        _ => return false,
    };
    u16::from_le_bytes([d[0], d[1]]) == magic && u16::from_le_bytes([d[2], d[3]]) != 0
}

#[test]
fn ardupilot_packet_corpus_replays() {
    for (name, data) in corpus("ardupilot_packet") {
        let out: ArduPilotOutcome = ardupilot_packets(&data);
        let grams = datagrams(&data);
        assert_eq!(out.datagrams, grams.len() as u64, "{name}");
        let valid = grams.iter().filter(|d| is_valid_servo_packet(d)).count() as u64;
        for d in &grams {
            assert_eq!(
                parse_servo_packet(d).is_ok(),
                is_valid_servo_packet(d),
                "{name}: {d:?}"
            );
        }
        assert_eq!(out.parsed, valid, "{name}");
        assert_eq!(out.malformed, out.datagrams - valid, "{name}");
        assert_eq!(out.replies, valid, "{name}: every valid packet is answered");
        if name.starts_with("seed-") {
            assert_eq!(out.malformed, 0, "{name}: a real packet was refused");
        }
        if name.starts_with("garbage-") {
            assert!(out.malformed > 0, "{name}: garbage was not counted");
        }
    }
}

#[test]
fn mavlink_input_corpus_replays() {
    for (name, data) in corpus("mavlink_input") {
        // The harness itself asserts that 7-byte chunks and one push decode alike and that
        // every command passed the clamp.
        let out = mavlink_input(&data);
        if name.starts_with("seed-") {
            assert!(out.messages > 0, "{name}: no message decoded");
            assert_eq!(out.malformed, 0, "{name}: a real frame was dropped");
        }
        if name.starts_with("garbage-") {
            assert_eq!(
                out.actuator_messages, 0,
                "{name}: garbage moved an actuator"
            );
        }
    }
}

/// The signed link's corpus: `seed-*` is signed with the corpus key (or is a RADIO_STATUS, taken
/// unsigned) and all taken; `garbage-*` (unsigned, another key, a forged signature, a 2015
/// timestamp) is all refused and moves nothing; `replay-*` (one captured frame sent three
/// times) is taken once and refused twice.
#[test]
fn mavlink_signed_corpus_replays() {
    for (name, data) in corpus("mavlink_signed") {
        let out = mavlink_signed_input(&data);
        assert_eq!(
            out.malformed, 0,
            "{name}: a whole frame was called malformed"
        );
        if name.starts_with("seed-") {
            assert!(out.messages > 0, "{name}: no message taken");
            assert_eq!(out.refused, 0, "{name}: a signed frame was refused");
        }
        if name.starts_with("garbage-") {
            assert_eq!(
                (out.messages, out.actuator_messages),
                (0, 0),
                "{name}: {out:?}"
            );
            assert!(out.refused > 0, "{name}: nothing refused");
        }
        if name.starts_with("replay-") {
            assert_eq!((out.messages, out.refused), (1, 2), "{name}: {out:?}");
        }
        // Unsigned, the same bytes are all taken (none is refused).
        assert_eq!(mavlink_input(&data).refused, 0, "{name}");
    }
}

#[test]
fn vehicle_file_corpus_replays() {
    for (name, data) in corpus("vehicle_file") {
        let out = vehicle_file(&data);
        if name.starts_with("seed-") {
            assert_eq!(
                out,
                VehicleOutcome::Built { blew_up: false },
                "{name}: a shipped vehicle"
            );
        }
        if name.starts_with("garbage-") {
            assert!(
                matches!(out, VehicleOutcome::Parse(_) | VehicleOutcome::Invalid(_)),
                "{name}: garbage was accepted: {out:?}"
            );
        }
        if name.starts_with("blowup-") {
            assert_eq!(out, VehicleOutcome::Built { blew_up: true }, "{name}");
        }
    }
}

/// A refusal says where: the parse error names the fuzzed file's path and a line.
#[test]
fn a_refused_vehicle_file_says_where() {
    match vehicle_file(b"[vehicle]\nname = \"x\"\nkind = \"surface\"\nwheels = 4\n") {
        VehicleOutcome::Parse(m) => {
            assert!(m.contains("fuzzed.toml") && m.contains("line 4"), "{m}")
        }
        other => panic!("{other:?}"),
    }
}

/// Regression (found while writing the ArduPilot harness, which would hang on it): a packet
/// whose frame count jumps far ahead — a stray sender, a corrupted count — made the link
/// simulate every "missed" frame: from frame 0 to 4 294 967 295 at 1 Hz is 136 years of
/// physics in one call. A jump beyond a minute is stepped as one frame and told once; a real
/// gap is still stepped and counted.
#[test]
fn a_frame_count_jump_of_years_is_not_simulated() {
    use marine_sitl::link::ardupilot::{encode_servo_packet, ArduPilotLink};
    use std::time::Instant;
    let mut sim =
        marine_sitl::Simulation::new(marine_sitl::fuzz_harness::base_vehicle().clone(), 1000);
    let mut link = ArduPilotLink::new();
    let from = "127.0.0.1:9003".parse().unwrap();
    let hover = [1500u16; 8];
    link.handle(&encode_servo_packet(1, 0, &hover), from, &mut sim)
        .unwrap();
    let started = Instant::now();
    link.handle(&encode_servo_packet(1, u32::MAX, &hover), from, &mut sim)
        .unwrap();
    assert!(started.elapsed().as_secs_f64() < 5.0);
    assert_eq!(sim.time_us, 1_000_000, "one frame of 1 s, not 136 years");
    let notice = link.notice.take().expect("told");
    assert!(
        notice.contains("frame count jumped from 0 to 4294967295")
            && notice.contains("not simulated"),
        "{notice}"
    );
    assert_eq!(link.stats.missed, 0);

    // At 1 kHz: a 10 s gap is real missed frames, stepped and counted; then a jump of a day.
    let mut sim =
        marine_sitl::Simulation::new(marine_sitl::fuzz_harness::base_vehicle().clone(), 1000);
    let mut link = ArduPilotLink::new();
    link.handle(&encode_servo_packet(1000, 0, &hover), from, &mut sim)
        .unwrap();
    link.handle(&encode_servo_packet(1000, 10_000, &hover), from, &mut sim)
        .unwrap();
    assert_eq!((sim.time_us, link.stats.missed), (10_000_000, 9_999));
    assert!(link.notice.is_none());
    link.handle(
        &encode_servo_packet(1000, 86_410_000, &hover),
        from,
        &mut sim,
    )
    .unwrap();
    assert_eq!(sim.time_us, 10_001_000);
    link.handle(
        &encode_servo_packet(1000, 86_410_001, &hover),
        from,
        &mut sim,
    )
    .unwrap();
    assert_eq!(sim.time_us, 10_002_000, "and on frame by frame from there");
    assert_eq!(link.stats.missed, 9_999);
}

/// Regression (a hang, found by reading the loader while the vehicle-file fuzzer ran, which
/// had not reached it in its 130 000 inputs): `strips` of the cross-flow drag was summed strip
/// by strip at every evaluation then, and `strips = 100000000` on the Otter made 10 ms of
/// simulation take over 20 s. Now refused, with the key.
#[test]
fn a_cross_flow_integral_of_a_hundred_million_strips_is_refused() {
    let data = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fuzz/corpus/vehicle_file/crash-cross-flow-strips-hang.toml"),
    )
    .unwrap();
    match vehicle_file(&data) {
        VehicleOutcome::Invalid(m) => assert!(
            m.contains("hydrodynamics.cross_flow.strips") && m.contains("at most 1000"),
            "{m}"
        ),
        other => panic!("{other:?}"),
    }
}

/// The blow-up message for a vehicle of the corpus, simulated as the harness does.
fn blow_up_message(file: &str) -> String {
    use marine_sitl::config::{build_vehicle, parse_vehicle_str};
    let path = marine_sitl::fuzz_harness::vehicle_path();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fuzz/corpus/vehicle_file")
            .join(file),
    )
    .unwrap();
    let vehicle = build_vehicle(&parse_vehicle_str(&text, &path).unwrap(), &path).unwrap();
    let mut sim = marine_sitl::Simulation::new(vehicle, 10_000);
    for i in 0..sim.vehicle.actuators.len() {
        sim.set_command(i, if i % 2 == 0 { 0.7 } else { -0.4 });
    }
    for _ in 0..100 {
        sim.step();
    }
    sim.blow_up().expect("it blows up").to_string()
}

/// Found by the vehicle-file fuzzer: vehicles that are stable at rest but not in motion, or
/// that turn too far in one step, were told "within the limit at rest … try a smaller --dt".
/// The diagnosis now linearises the last finite state too, and names the rotation per step.
#[test]
fn blow_ups_the_fuzzer_found_get_their_own_cause() {
    // The rudder 6.6 m aft: its lift under way makes yaw stiff (zero at rest).
    let m = blow_up_message("blowup-asv-rudder-far-aft.toml");
    assert!(
        m.contains("within the limit at rest, but not in motion")
            && m.contains("the stiffest mode is yaw")
            && m.contains("use --dt 0.0013 or less"),
        "{m}"
    );
    // 5 m wheels: 135 rad/s, 1.35 rad per 10 ms step.
    let m = blow_up_message("blowup-rover-giant-wheels.toml");
    assert!(
        m.contains("the body turned 1.35 rad in one step") && m.contains("use --dt 0.0037 or less"),
        "{m}"
    );
    // Water 3e33 times too dense: no step of a microsecond or more holds its heave.
    let m = blow_up_message("blowup-remus-dense-water.toml");
    assert!(
        m.contains("stiffest mode (heave") && m.contains("no --dt can hold it"),
        "{m}"
    );
    assert!(!m.contains("inf m/s") && !m.contains("NaN"), "{m}");
}
