//! Every file of the fuzz corpora (fuzz/corpus/<target>/: the seeds, and each crash the
//! fuzzer found, minimised) replayed through the same harness the fuzz target runs
//! (src/fuzz_harness.rs), so that `cargo test` exercises them without the fuzzer. A file
//! named `seed-*` is real input and must be accepted; `garbage-*` must be refused or counted
//! as malformed; `crash-*` (a fixed crash) only has to pass without a panic, plus what its
//! regression test in the same file says.

use marine_sitl::fuzz_harness::{
    ardupilot_packets, mavlink_input, vehicle_file, ArduPilotOutcome, VehicleOutcome,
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
