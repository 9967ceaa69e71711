//! MAVLink 2 signing (`--signing-key`): the framing signs and checks with the crate's signing,
//! each refusal counted by its reason; without a key the bytes are what they were; and the
//! binary's endpoints as pymavlink (tests/scripts/signed_peer.py) sees them over loopback:
//! with the key it reads the signed ground-station view and drives the signed HIL link,
//! without it or with another key it is ignored and counted, and a captured frame sent again
//! is dropped as a replay. Each test its own ports; every child stopped by its pid.

mod common;
use common::*;
use marine_sitl::link::mavlink_codec::{FrameError, MavDecoder, MavEncoder};
use marine_sitl::link::signing::{LinkSigning, Rejection, SigningKey};
use mavlink::dialects::ardupilotmega::*;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

fn signing(byte: u8, link_id: u8) -> Arc<LinkSigning> {
    Arc::new(LinkSigning::new(&SigningKey::new([byte; 32]), link_id))
}

fn encoder(signing: Option<Arc<LinkSigning>>) -> MavEncoder {
    let mut e = MavEncoder::new(255, 190);
    e.sign_with(signing);
    e
}

/// What a decoder with `signing` makes of `bytes`: messages taken, refusals by reason.
fn decode(decoder: &mut MavDecoder, bytes: &[u8]) -> (usize, Vec<Rejection>) {
    decoder.push(bytes);
    let (mut taken, mut refused) = (0, Vec::new());
    while let Some(item) = decoder.next_message() {
        match item {
            Ok(_) => taken += 1,
            Err(FrameError::Refused(r)) => refused.push(r.reason),
            Err(e) => panic!("{e}"),
        }
    }
    (taken, refused)
}

#[test]
fn frames_signed_with_the_key_pass_and_every_other_is_refused_by_its_reason() {
    let mut ours = MavDecoder::new();
    ours.verify_with(Some(signing(1, 3)));
    let mut signed = Vec::new();
    let mut sender = encoder(Some(signing(1, 9)));
    sender.encode(&heartbeat(), &mut signed);
    assert_eq!(signed[2] & 1, 1, "the signed flag");
    assert_eq!(signed.len(), 10 + 9 + 2 + 13);
    assert_eq!(decode(&mut ours, &signed), (1, vec![]));
    // The same bytes again: a replay.
    assert_eq!(
        decode(&mut ours, &signed),
        (0, vec![Rejection::OldTimestamp])
    );
    // Unsigned, and signed with another key.
    let mut unsigned = Vec::new();
    encoder(None).encode(&heartbeat(), &mut unsigned);
    assert_eq!(decode(&mut ours, &unsigned), (0, vec![Rejection::Unsigned]));
    let mut other = Vec::new();
    encoder(Some(signing(2, 9))).encode(&heartbeat(), &mut other);
    assert_eq!(
        decode(&mut ours, &other),
        (0, vec![Rejection::BadSignature])
    );
    // A signed frame whose signature was changed on the way.
    let mut forged = Vec::new();
    sender.encode(&heartbeat(), &mut forged);
    let last = forged.len() - 1;
    forged[last] ^= 1;
    assert_eq!(
        decode(&mut ours, &forged),
        (0, vec![Rejection::BadSignature])
    );
    // RADIO_STATUS comes from the radio, which has no key: taken unsigned, as the spec says.
    let mut radio = Vec::new();
    encoder(None).encode(
        &MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default()),
        &mut radio,
    );
    assert_eq!(decode(&mut ours, &radio), (1, vec![]));
    let r = ours.refused().unwrap();
    assert_eq!(r.to_string(), "unsigned 1, bad signature 2, replayed 1");
    assert_eq!(r.total(), 4);
    // A reconnection keeps what was seen: the replay is still old.
    ours.reset();
    assert_eq!(
        decode(&mut ours, &signed),
        (0, vec![Rejection::OldTimestamp])
    );
}

#[test]
fn timestamps_are_the_wall_clock_in_10_us_since_2015_and_never_go_back() {
    let signer = signing(1, 3);
    let mut e = encoder(Some(signer.clone()));
    let mut stamps = Vec::new();
    for _ in 0..200 {
        let mut out = Vec::new();
        e.encode(&heartbeat(), &mut out);
        assert_eq!(out[out.len() - 13], 3, "the endpoint's link id");
        let t = &out[out.len() - 12..out.len() - 6];
        stamps.push(u64::from_le_bytes([
            t[0], t[1], t[2], t[3], t[4], t[5], 0, 0,
        ]));
    }
    assert!(
        stamps.windows(2).all(|w| w[1] > w[0]),
        "strictly increasing"
    );
    let now = marine_sitl::link::signing::timestamp_now();
    // Within a second of now: a restart starts from the clock, past all it sent before.
    assert!(
        stamps[0] <= now && now - stamps[0] < 100_000,
        "{stamps:?} {now}"
    );
    // The same signing restarted (a new process): its first timestamp is past the last.
    let mut again = encoder(Some(signing(1, 3)));
    let mut out = Vec::new();
    again.encode(&heartbeat(), &mut out);
    let t = &out[out.len() - 12..out.len() - 6];
    let first = u64::from_le_bytes([t[0], t[1], t[2], t[3], t[4], t[5], 0, 0]);
    assert!(first > *stamps.last().unwrap() || first >= now);
}

#[test]
fn without_a_key_the_frames_are_byte_for_byte_unsigned_mavlink_2() {
    let mut ours = Vec::new();
    MavEncoder::new(1, 51).encode(&heartbeat(), &mut ours);
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    raw.serialize_message(
        mavlink::MavHeader {
            system_id: 1,
            component_id: 51,
            sequence: 0,
        },
        &heartbeat(),
    );
    assert_eq!(ours, raw.raw_bytes());
    assert_eq!(ours[2], 0, "no incompatibility flag");
    // And an unsigned decoder takes signed frames, as before (it does not check them).
    let mut signed = Vec::new();
    encoder(Some(signing(1, 1))).encode(&heartbeat(), &mut signed);
    let mut d = MavDecoder::new();
    assert_eq!(decode(&mut d, &signed), (1, vec![]));
    assert!(d.refused().is_none());
}

// ---------------------------------------------------------------- the binary and pymavlink

/// A key file only its owner may read, in a scratch directory of this test.
fn key_file(dir: &Path, name: &str, byte: u8) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join(name);
    std::fs::write(&path, [byte; 32]).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path
}

fn scratch(test: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("marine-sitl-signing-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The binary, its stderr lines gathered on a thread (read back after it stops).
struct Sim {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Sim {
    fn start(args: &[&str]) -> Sim {
        let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args(args)
            .current_dir(repo())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        let mut sim = Sim {
            child,
            lines,
            seen: Vec::new(),
        };
        sim.wait_for("listening:");
        sim
    }

    /// Reads lines until one contains `text`, at most 10 s; returns it.
    fn wait_for(&mut self, text: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(l) = self.lines.recv_timeout(Duration::from_millis(100)) {
                self.seen.push(l.clone());
                if l.contains(text) {
                    return l;
                }
            }
        }
        panic!("no line with {text:?} in {:#?}", self.seen);
    }

    /// SIGINT (its outputs closed), then every line it printed.
    fn stop(mut self) -> Vec<String> {
        // SAFETY: a signal to our own child, by its pid.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        let deadline = Instant::now() + Duration::from_secs(10);
        while self.child.try_wait().unwrap().is_none() {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.wait();
        std::thread::sleep(Duration::from_millis(100));
        self.seen.extend(self.lines.try_iter());
        self.seen
    }
}

fn peer(connection: &str, seconds: f64, mode: &str, key: Option<&Path>) -> Value {
    let mut cmd = Command::new("python3");
    cmd.arg("tests/scripts/signed_peer.py")
        .args([connection, &seconds.to_string(), mode])
        .current_dir(repo());
    if let Some(k) = key {
        cmd.arg(k);
    }
    let out = cmd.output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("{e}: {text}\n{}", String::from_utf8_lossy(&out.stderr)))
}

fn line_with<'a>(lines: &'a [String], text: &str) -> &'a str {
    lines
        .iter()
        .find(|l| l.contains(text))
        .unwrap_or_else(|| panic!("no line with {text:?} in {lines:#?}"))
}

#[test]
fn a_ground_station_with_the_key_reads_the_signed_view_and_others_are_ignored_and_counted() {
    if !pymavlink_available("the signed ground-station view") {
        return;
    }
    let dir = scratch("gcs");
    let key = key_file(&dir, "sim.key", 0x5a);
    let other = key_file(&dir, "other.key", 0x33);
    let gcs = "127.0.0.1:24651";
    let mut sim = Sim::start(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--port",
        "24652",
        "--gcs",
        &format!("udpin:{gcs}"),
        "--signing-key",
        key.to_str().unwrap(),
    ]);
    let with_key = peer(&format!("udpout:{gcs}"), 2.5, "gcs", Some(&key));
    // It got the view's frames, all signed with the key, and answers to its requests.
    assert!(with_key["heartbeats"].as_u64().unwrap() >= 2, "{with_key}");
    assert!(
        with_key["param_values"].as_u64().unwrap() >= 3,
        "{with_key}"
    );
    assert_eq!(with_key["badsig"], 0, "{with_key}");
    assert!(with_key["goodsig"].as_u64().unwrap() > 20, "{with_key}");
    // Without the key: it may read the view (signing authenticates, it does not hide), but
    // nothing it asks is answered. With another key: it refuses every frame, and is refused.
    let without = peer(&format!("udpout:{gcs}"), 2.0, "gcs", None);
    assert_eq!(without["param_values"], 0, "{without}");
    sim.wait_for("ground-station view: dropped MAVLink 2 message id 0 from system 255 component 190: no signature");
    let wrong = peer(&format!("udpout:{gcs}"), 2.0, "gcs", Some(&other));
    assert_eq!(wrong["param_values"], 0, "{wrong}");
    assert_eq!(wrong["goodsig"], 0, "{wrong}");
    assert!(wrong["badsig"].as_u64().unwrap() > 5, "{wrong}");
    sim.wait_for("bad signature");
    // A captured signed frame sent again: dropped as a replay (5 of them), while the fresh
    // frames of the same peer are answered.
    let replay = peer(&format!("udpout:{gcs}"), 1.5, "replay", Some(&key));
    assert!(replay["param_values"].as_u64().unwrap() >= 1, "{replay}");
    let lines = sim.stop();
    let total = line_with(&lines, "ground-station view: refused");
    let count = |label: &str| -> u64 {
        total
            .split(label)
            .nth(1)
            .and_then(|rest| rest.split([',', ')']).next())
            .and_then(|n| n.trim().parse().ok())
            .unwrap_or(0)
    };
    assert!(count("unsigned ") >= 4, "{total}");
    assert!(count("bad signature ") >= 4, "{total}");
    assert_eq!(count("replayed "), 5, "{total}");
    // The key is nowhere in what it printed.
    let hex: String = [0x5au8; 32].iter().map(|b| format!("{b:02x}")).collect();
    assert!(lines
        .iter()
        .all(|l| !l.to_ascii_lowercase().contains(&hex[..16])));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_script_with_the_key_drives_the_signed_hil_link_and_one_without_moves_nothing() {
    if !pymavlink_available("the signed HIL link") {
        return;
    }
    let dir = scratch("hil");
    let key = key_file(&dir, "sim.key", 0x17);
    let hil = "127.0.0.1:24661";
    let sim = Sim::start(&[
        "run",
        "params/vehicles/otter.toml",
        "--link",
        &format!("mavlink:udpin:{hil}"),
        "--speedup",
        "1",
        "--signing-key",
        key.to_str().unwrap(),
    ]);
    let moved = |r: &Value| -> i64 {
        let (a, b) = (&r["first"], &r["last"]);
        (a[0].as_i64().unwrap() - b[0].as_i64().unwrap()).abs()
            + (a[1].as_i64().unwrap() - b[1].as_i64().unwrap()).abs()
    };
    // Without the key: its HIL_ACTUATOR_CONTROLS are dropped, the boat stays where it is.
    let without = peer(&format!("udpout:{hil}"), 2.0, "hil", None);
    assert!(without["states"].as_u64().unwrap() > 20, "{without}");
    assert!(moved(&without) < 5, "{without}");
    // With it: the boat moves (lat/lon in degE7: 1e-7° ≈ 1 cm).
    let with_key = peer(&format!("udpout:{hil}"), 3.0, "hil", Some(&key));
    assert_eq!(with_key["badsig"], 0, "{with_key}");
    assert!(with_key["goodsig"].as_u64().unwrap() > 50, "{with_key}");
    assert!(moved(&with_key) > 20, "{with_key}");
    let lines = sim.stop();
    line_with(&lines, "listening: udp 127.0.0.1:24661 (MAVLink HIL)");
    line_with(
        &lines,
        "HIL link: dropped MAVLink 2 message id 0 from system 255 component 190: no signature",
    );
    let total = line_with(&lines, "HIL link: refused");
    assert!(total.contains("(unsigned "), "{total}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_key_file_others_can_read_is_refused_and_no_error_shows_the_key() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("perm");
    let key = key_file(&dir, "open.key", 0x41);
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let run = |key: &Path, flag: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args([
                "run",
                "params/vehicles/bluerov2.toml",
                "--port",
                "24671",
                flag,
            ])
            .arg(key)
            .current_dir(repo())
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let err = run(&key, "--signing-key");
    assert!(err.contains("permissions 0644 are too open"), "{err}");
    assert!(err.contains("chmod 600"), "{err}");
    // Not a key: the error says what it expected, not what it read ("AAAA…" is 0x41).
    let bad = dir.join("bad.key");
    std::fs::write(&bad, "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA\n").unwrap();
    std::fs::set_permissions(&bad, std::fs::Permissions::from_mode(0o600)).unwrap();
    let err = run(&bad, "--signing-key");
    assert!(
        err.contains("not a MAVLink signing key (43 bytes)"),
        "{err}"
    );
    assert!(!err.contains("AAAA"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
