//! The ROVs against a real ArduSub built from source (ArduPilot SITL, JSON backend), flown by
//! `tools/ardusub_pilot.py` as a pilot with a joystick would.
//!
//! Needs `ARDUPILOT_DIR` (an ArduPilot tree with `build/sitl/bin/ardusub`, see README) and
//! pymavlink; without them each test says why and passes without running. Loopback only; each
//! test uses its own ArduPilot instance number, so its own ports.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills its processes when the test ends, however it ends.
struct Processes(Vec<Child>);

impl Drop for Processes {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn ardupilot() -> Option<PathBuf> {
    let Some(dir) = std::env::var_os("ARDUPILOT_DIR") else {
        eprintln!("skipped: set ARDUPILOT_DIR to an ArduPilot tree with build/sitl/bin/ardusub");
        return None;
    };
    let dir = PathBuf::from(dir);
    if !dir.join("build/sitl/bin/ardusub").exists() {
        eprintln!("skipped: {} has no build/sitl/bin/ardusub", dir.display());
        return None;
    }
    pymavlink_available("the real ArduSub tests").then_some(dir)
}

/// Runs marine-sitl with `vehicle` and ArduSub with `params` (default files of the ArduPilot
/// tree, then lines of our own), flies `phases` in `mode`, and returns the pilot's output.
fn fly(
    ap: &Path,
    instance: u16,
    vehicle: &str,
    params: &[&str],
    extra: &str,
    mode: &str,
    phases: &[&str],
) -> String {
    let scratch = std::env::temp_dir().join(format!(
        "marine-sitl-ardusub-{}-{instance}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    let extra_parm = scratch.join("test.parm");
    std::fs::write(&extra_parm, extra).unwrap();
    let mut defaults: Vec<String> = params
        .iter()
        .map(|p| {
            ap.join("Tools/autotest/default_params")
                .join(p)
                .display()
                .to_string()
        })
        .collect();
    defaults.push(extra_parm.display().to_string());

    let sim = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            vehicle,
            "--quiet",
            "--instance",
            &instance.to_string(),
        ])
        .current_dir(repo())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut procs = Processes(vec![sim]);
    std::thread::sleep(Duration::from_millis(300));
    let autopilot = Command::new(ap.join("build/sitl/bin/ardusub"))
        .args([
            "-w",
            "--model",
            "JSON:127.0.0.1",
            "--speedup",
            "4",
            "-I",
            &instance.to_string(),
            "--home",
            "-35.363262,149.165237,0,0",
            "--defaults",
            &defaults.join(","),
            "--serial0",
            "tcp:0",
        ])
        .current_dir(&scratch)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    procs.0.push(autopilot);
    let port = 5760 + 10 * instance;
    let start = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "ArduSub did not open TCP {port}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let mut pilot = Command::new("python3");
    pilot.arg(repo().join("tools/ardusub_pilot.py")).args([
        "--connect",
        &format!("tcp:127.0.0.1:{port}"),
        "--mode",
        mode,
        "--timeout",
        "150",
    ]);
    for p in phases {
        pilot.args(["--phase", p]);
    }
    let out = pilot.output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    println!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "the pilot script failed");
    drop(procs);
    let _ = std::fs::remove_dir_all(&scratch);
    text
}

/// `result max_roll_deg=… max_pitch_deg=… steady_pitch_deg=…` → the three numbers.
fn result(text: &str) -> [f64; 3] {
    let line = text
        .lines()
        .find(|l| l.starts_with("result "))
        .expect("a result line");
    let mut out = [0.0; 3];
    for (o, field) in out.iter_mut().zip(line.split_whitespace().skip(1)) {
        *o = field.split('=').nth(1).unwrap().parse().unwrap();
    }
    out
}

#[test]
fn ardusub_stabilize_holds_the_heavy_level_driving_forward() {
    let Some(ap) = ardupilot() else { return };
    // sub-6dof.parm is what sim_vehicle.py's vectored_6dof frame loads; SERVO8 is Motor 8
    // (sub.parm makes it a camera tilt); full stick is full thrust (JS_GAIN_DEFAULT 1).
    let text = fly(
        &ap,
        31,
        "params/vehicles/bluerov2_heavy.toml",
        &["sub.parm", "sub-6dof.parm"],
        "SERVO8_FUNCTION 40\nJS_GAIN_DEFAULT 1.0\n",
        "STABILIZE",
        &[
            "descend:8:0,0,300,0",
            "half:15:500,0,470,0",
            "full:15:1000,0,470,0",
        ],
    );
    let [roll, pitch, steady] = result(&text);
    assert!(
        roll < 3.0 && pitch < 3.0,
        "roll {roll}°, pitch {pitch}° at full forward"
    );
    assert!(steady.abs() < 3.0, "steady pitch {steady}°");
}

#[test]
fn ardusub_manual_drives_the_bluerov2_forward_level() {
    let Some(ap) = ardupilot() else { return };
    // The case: 30 % forward in MANUAL pitched the BlueROV2 nose-up to 66°.
    let text = fly(
        &ap,
        32,
        "params/vehicles/bluerov2.toml",
        &["sub.parm"],
        "JS_GAIN_DEFAULT 1.0\n",
        "MANUAL",
        &["descend:6:0,0,200,0", "forward:15:300,0,450,0"],
    );
    let [roll, pitch, _] = result(&text);
    assert!(
        roll < 15.0 && pitch < 15.0,
        "roll {roll}°, pitch {pitch}° at 30 % forward"
    );
}
