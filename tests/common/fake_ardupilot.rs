//! A scripted ArduPilot for the tests that start one through `launch` (tests/launch.rs,
//! tests/campaign.rs): the test binary itself, started through a wrapper script that stands
//! where `build/sitl/bin/ardusub` would be. It speaks the JSON backend to the simulator (UDP
//! 9002 + 10·N) and MAVLink on its SERIAL2 (TCP 5763 + 10·N): HEARTBEAT, SYS_STATUS with the
//! pre-arm bit, a PreArm STATUSTEXT. `MARINE_SITL_FAKE_MODE` says how it behaves: `ignore-term`,
//! `die-once` (exits 0.3 s after its first start), `never-ready`.
#![allow(dead_code)]

use marine_sitl::link::mavlink_codec::MavEncoder;
use mavlink::dialects::ardupilotmega::*;
use std::io::{Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The scripted autopilot's behaviour, from `MARINE_SITL_FAKE_MODE`.
pub const MODE: &str = "MARINE_SITL_FAKE_MODE";

/// The scripted ArduPilot's main: a test binary's ignored `fake_autopilot` test calls it,
/// and the wrapper script of [`fake_tree`] runs that test.
pub fn run() {
    let args = std::env::var("MARINE_SITL_FAKE_ARGS").unwrap_or_default();
    let words: Vec<&str> = args.split_whitespace().collect();
    let instance: u16 = words
        .windows(2)
        .find(|w| w[0] == "-I")
        .and_then(|w| w[1].parse().ok())
        .unwrap_or(0);
    let mode = std::env::var(MODE).unwrap_or_default();
    std::fs::write("fake.pid", std::process::id().to_string()).unwrap();
    std::fs::write("fake.args", &args).unwrap();
    println!("fake autopilot: instance {instance}, mode `{mode}`");
    if mode == "ignore-term" {
        // A handler in place of the default one: SIGTERM no longer ends it.
        let _ = signal_hook::flag::register(
            signal_hook::consts::SIGTERM,
            std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
        );
    }
    if mode == "die-once" && !Path::new("died-once").exists() {
        // Before it is ready: the one ready line comes from the second.
        std::fs::write("died-once", "").unwrap();
        std::thread::spawn(|| {
            std::thread::sleep(Duration::from_millis(300));
            println!("fake autopilot: giving up on purpose");
            std::process::exit(3);
        });
    }
    let ready = mode != "never-ready";
    let serial2 = TcpListener::bind(("127.0.0.1", 5763 + 10 * instance)).unwrap();
    std::thread::spawn(move || {
        for stream in serial2.incoming().flatten() {
            std::thread::spawn(move || serve_serial2(stream, ready));
        }
    });
    let json = format!("127.0.0.1:{}", 9002 + 10 * instance)
        .parse()
        .unwrap();
    let mut ap =
        marine_sitl::bench::loopback::ScriptedArduPilot::new(json, 1200, &[1500; 16]).unwrap();
    loop {
        if ap.round_trip().is_err() {
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_micros(800));
    }
}

/// ArduPilot's SERIAL2 as far as launch reads it: a heartbeat and SYS_STATUS five times a
/// second, the pre-arm bit enabled, and healthy 1 s after the client connected (never, if not
/// `ready`), and a PreArm text first.
fn serve_serial2(mut stream: std::net::TcpStream, ready: bool) {
    let started = Instant::now();
    let mut encoder = MavEncoder::new(1, 1);
    let mut out = Vec::new();
    let bit = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let mut told = false;
    loop {
        out.clear();
        encoder.encode(
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_SUBMARINE,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_STANDBY,
                mavlink_version: 3,
            }),
            &mut out,
        );
        let healthy = ready && started.elapsed() > Duration::from_secs(1);
        encoder.encode(
            &MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: bit,
                onboard_control_sensors_enabled: bit,
                onboard_control_sensors_health: if healthy {
                    bit
                } else {
                    MavSysStatusSensor::empty()
                },
                ..Default::default()
            }),
            &mut out,
        );
        if !told {
            told = true;
            encoder.encode(
                &MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                    severity: MavSeverity::MAV_SEVERITY_CRITICAL,
                    text: "PreArm: fake autopilot warming up".into(),
                    id: 0,
                    chunk_seq: 0,
                }),
                &mut out,
            );
        }
        if stream.write_all(&out).is_err() {
            return;
        }
        // What the launcher sends (its heartbeat, the stream request) is read and dropped.
        let mut buf = [0u8; 512];
        if let Ok(0) = stream.read(&mut buf) {
            return;
        }
    }
}

/// A fake ArduPilot tree: the wrapper script as `build/sitl/bin/ardusub`, and the default
/// parameter files launch copies into the run directory.
pub fn fake_tree(dir: &Path) -> PathBuf {
    let tree = dir.join("ardupilot");
    let bin = tree.join("build/sitl/bin");
    std::fs::create_dir_all(&bin).unwrap();
    let defaults = tree.join("Tools/autotest/default_params");
    std::fs::create_dir_all(&defaults).unwrap();
    std::fs::write(defaults.join("sub.parm"), "FRAME_CONFIG 1\n").unwrap();
    let exe = std::env::current_exe().unwrap();
    let script = format!(
        "#!/bin/sh\nMARINE_SITL_FAKE_ARGS=\"$*\" exec '{}' --exact fake_autopilot --ignored --nocapture --test-threads 1 -q\n",
        exe.display()
    );
    let wrapper = bin.join("ardusub");
    std::fs::write(&wrapper, script).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&wrapper, std::fs::Permissions::from_mode(0o755)).unwrap();
    tree
}
