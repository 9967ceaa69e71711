//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod counting;

use marine_sitl::config::{build_vehicle, parse_vehicle_str};
use marine_sitl::{Simulation, Vehicle};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `simulate`'s arguments for the BlueROV2 of scenarios/tether_rov.toml driven away from its
/// dock at 60 % (ArduSub's vectored mixing: motors 1 and 2 push back, 3 and 4 ahead) for
/// `seconds`, writing `flag` (`--out`, `--record`) to `path`.
pub fn tethered_rov_driven_away(seconds: &str, flag: &str, path: &Path) -> Vec<String> {
    let mut args: Vec<String> = ["simulate", "bluerov2", "--scenario", "tether_rov"]
        .map(String::from)
        .to_vec();
    args.extend(["--duration", seconds, flag].map(String::from));
    args.push(path.display().to_string());
    for set in ["motor1=-0.6", "motor2=-0.6", "motor3=0.6", "motor4=0.6"] {
        args.extend(["--set".to_string(), set.to_string()]);
    }
    args
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `tests/reference/<name>`: the reference data the tests compare with (see its README).
pub fn reference(name: &str) -> PathBuf {
    repo().join("tests").join("reference").join(name)
}

/// Every vehicle file of the catalogue (`params/vehicles/*.toml`), by file name, sorted: a
/// new file is in every test that goes through the whole catalogue.
pub fn catalogue() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(repo().join("params/vehicles"))
        .unwrap()
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            name.ends_with(".toml").then_some(name)
        })
        .collect();
    names.sort();
    names
}

/// True if `python3` can import pymavlink; otherwise says which test is skipped.
pub fn pymavlink_available(test: &str) -> bool {
    python_modules_available(&["pymavlink"], test)
}

/// True if `python3` can import every one of `modules` (tools/requirements.txt); otherwise
/// says which are missing and which test is skipped.
pub fn python_modules_available(modules: &[&str], test: &str) -> bool {
    let missing: Vec<&str> = modules
        .iter()
        .copied()
        .filter(|m| {
            !std::process::Command::new("python3")
                .args(["-c", &format!("import {m}")])
                .status()
                .map(|s| s.success())
                .unwrap_or(false)
        })
        .collect();
    if !missing.is_empty() {
        eprintln!(
            "{} not installed: skipping {test} (pip install -r tools/requirements.txt)",
            missing.join(", ")
        );
    }
    missing.is_empty()
}

/// Builds a vehicle from TOML text as if it were a file in `params/vehicles/`.
pub fn vehicle_from_str(text: &str) -> Vehicle {
    let path = repo().join("params/vehicles/test.toml");
    let file = parse_vehicle_str(text, &path).unwrap_or_else(|e| panic!("{e}"));
    build_vehicle(&file, &path).unwrap_or_else(|e| panic!("{e}"))
}

pub fn load(name: &str) -> Vehicle {
    marine_sitl::config::load_vehicle(&repo().join("params/vehicles").join(name))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Loads a catalogue vehicle, placed at rest at this depth (as `--start 0,0,D`) if given.
pub fn load_at(name: &str, depth: Option<f64>) -> Vehicle {
    let mut v = load(name);
    if let Some(d) = depth {
        v.place(&marine_sitl::start::Start {
            north: 0.0,
            east: 0.0,
            down: d,
            yaw_deg: None,
        })
        .unwrap_or_else(|e| panic!("{name} at {d} m: {e}"));
    }
    v
}

pub fn sim_from_str(text: &str, dt_us: u64) -> Simulation {
    Simulation::new(vehicle_from_str(text), dt_us)
}

/// Reads a reference trajectory CSV (`#` comments, a header, then numbers).
pub struct RefTrajectory {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl RefTrajectory {
    pub fn read(path: &Path) -> Self {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut columns = Vec::new();
        let mut rows = Vec::new();
        for line in text.lines() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            if columns.is_empty() {
                columns = line.split(',').map(|s| s.trim().to_string()).collect();
                continue;
            }
            // The trajectory CSV's last column, `faults`, is text: NaN here.
            rows.push(
                line.split(',')
                    .zip(&columns)
                    .map(|(s, name)| match name.as_str() {
                        "faults" => f64::NAN,
                        _ => s.trim().parse::<f64>().unwrap(),
                    })
                    .collect(),
            );
        }
        Self { columns, rows }
    }

    pub fn col(&self, name: &str) -> usize {
        self.columns
            .iter()
            .position(|c| c == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }

    /// Value of column `name` at the row whose t is closest to `t`.
    pub fn at(&self, name: &str, t: f64) -> f64 {
        let (ti, ci) = (self.col("t"), self.col(name));
        let row = self
            .rows
            .iter()
            .min_by(|a, b| (a[ti] - t).abs().total_cmp(&(b[ti] - t).abs()))
            .unwrap();
        row[ci]
    }
}

/// A cube-ish submerged test body: 10 kg, CG at CO, CB 5 cm above, inertia 0.2 kg·m².
pub fn submerged_body(volume_m3: f64, extra: &str) -> String {
    format!(
        r#"
[vehicle]
name = "test-body"
kind = "submerged"

[environment]
water_density_kg_m3 = 1000.0
gravity_m_s2 = 9.81
seafloor_depth_m = 1000.0

[body]
mass_kg = 10.0
inertia_kg_m2 = [0.2, 0.3, 0.4]
cg_m = [0.0, 0.0, 0.0]
cb_m = [0.0, 0.0, -0.05]
displaced_volume_m3 = {volume_m3}
height_m = 0.3

{extra}
"#
    )
}

/// ArduPilot's side: an ephemeral UDP socket.
pub struct FakeArduPilot {
    pub sock: UdpSocket,
    pub to: SocketAddr,
}

impl FakeArduPilot {
    pub fn new(to: SocketAddr) -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        Self { sock, to }
    }

    pub fn send_raw(&self, bytes: &[u8]) {
        self.sock.send_to(bytes, self.to).unwrap();
    }

    pub fn exchange(&self, rate: u16, frame: u32, pwm: &[u16]) -> String {
        self.send_raw(&marine_sitl::link::ardupilot::encode_servo_packet(
            rate, frame, pwm,
        ));
        self.recv().expect("a reply")
    }

    pub fn recv(&self) -> Option<String> {
        let mut buf = [0u8; 2048];
        match self.sock.recv_from(&mut buf) {
            Ok((n, from)) => {
                assert_eq!(from, self.to, "the reply comes from the simulator's port");
                Some(String::from_utf8(buf[..n].to_vec()).unwrap())
            }
            Err(_) => None,
        }
    }
}

/// The numbers ArduPilot's parser reads: `strstr` for the key, then skip `key":` and scan.
pub fn ap_field(reply: &str, key: &str) -> Vec<f64> {
    let needle = format!("\"{key}\"");
    let at = reply
        .find(&needle)
        .unwrap_or_else(|| panic!("no key {key} in {reply}"));
    let rest = &reply[at + needle.len()..];
    assert!(rest.starts_with(':'), "{key}: a colon right after the key");
    let rest = &rest[1..];
    if let Some(body) = rest.strip_prefix('[') {
        let end = body.find(']').unwrap();
        body[..end]
            .split(',')
            .map(|x| x.trim().parse().unwrap())
            .collect()
    } else {
        let end = rest.find([',', '}']).unwrap();
        vec![rest[..end].parse().unwrap()]
    }
}

/// An ArduPilot JSON server for a vehicle, in its own thread on a free loopback port.
pub struct Server {
    pub addr: SocketAddr,
    thread: marine_sitl::link::ardupilot::ArduPilotThread,
}

impl Server {
    pub fn start(vehicle: &str, start_depth: Option<f64>) -> Server {
        let sim = Simulation::new(load_at(vehicle, start_depth), 1000);
        let thread =
            marine_sitl::link::ardupilot::ArduPilotThread::start(sim, "127.0.0.1:0").unwrap();
        Server {
            addr: thread.addr,
            thread,
        }
    }

    pub fn finish(self) -> (Simulation, marine_sitl::link::ardupilot::LinkStats) {
        let (sim, link) = self.thread.finish().unwrap();
        (sim, link.stats)
    }
}

/// The first socket address in a line the simulator printed (`… waiting for ArduPilot on
/// 127.0.0.1:9002 (…`, `… udp on 127.0.0.1:40211, …`): how tests find a port 0 it bound.
pub fn address_in(line: &str) -> std::net::SocketAddr {
    line.split_whitespace()
        .find_map(|w| w.trim_end_matches([',', ')']).parse().ok())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
}

/// A MAVLink HIL link served in its own thread (a tokio current-thread runtime), as `run
/// --link mavlink:…` serves it, for tests that play the autopilot's side.
pub struct HilRun {
    /// Where it listens (None for a link that only sends).
    pub addr: Option<SocketAddr>,
    thread: marine_sitl::link::hil_runner::HilThread,
}

impl HilRun {
    pub fn start(
        sim: Simulation,
        session: marine_sitl::link::hil::HilSession,
        spec: marine_sitl::link::transport::LinkSpec,
        clock: marine_sitl::link::hil_runner::ClockOptions,
    ) -> HilRun {
        let thread =
            marine_sitl::link::hil_runner::HilThread::start(sim, session, spec, clock).unwrap();
        HilRun {
            addr: thread.addr,
            thread,
        }
    }

    /// Stops the link and hands back the simulation and the link's counters.
    pub fn finish(self) -> (Simulation, marine_sitl::link::hil::HilStats) {
        let (sim, session) = self.thread.finish().unwrap();
        (sim, session.stats)
    }
}
