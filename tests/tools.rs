//! The Python tools against the real binary: `tools/plot.py` draws a `simulate` CSV, the same
//! overlaid on a reference trajectory, and an MCAP recording (one written by the JSON contract,
//! and one `simulate --record` wrote, read back by the Python `mcap` reader); `tools/drive.py` drives a
//! vehicle over loopback UDP and TCP from a PWM pattern and from a CSV of controls and saves
//! what came back; both refuse bad input in one line. Each test skips, saying so, when the
//! packages of tools/requirements.txt are missing.

mod common;
use common::*;
use std::io::Read;
use std::net::{TcpListener, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::thread::JoinHandle;

/// A folder of its own for each test (cargo runs them in parallel), removed afterwards.
struct Scratch(PathBuf);

impl Scratch {
    fn new(test: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("marine-sitl-tools-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn text(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn marine_sitl(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "marine-sitl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `python3 tools/<script>` from the repository's top.
fn tool(script: &str, args: &[&str]) -> Output {
    Command::new("python3")
        .arg(format!("tools/{script}"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn assert_ran(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        stdout(out),
        stderr(out)
    );
}

/// A real PNG of the size plot.py draws (13 × 10 in at 90 dpi), with more in it than an
/// empty figure.
fn assert_plot(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert!(width >= 1000 && height >= 800, "{width} × {height} px");
    assert!(
        bytes.len() > 40_000,
        "{} bytes: five panels of lines make more",
        bytes.len()
    );
}

/// Rows of a CSV file after its header (and `#` comments).
fn data_rows(path: &Path) -> usize {
    RefTrajectory::read(path).rows.len()
}

#[test]
fn plot_draws_a_simulated_run() {
    if !python_modules_available(&["matplotlib"], "the plot.py test") {
        return;
    }
    let dir = Scratch::new("plot-csv");
    let (csv, png) = (dir.file("remus.csv"), dir.file("remus.png"));
    marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "40",
        "--start",
        "0,0,20",
        "--set",
        "propeller=1",
        "--set",
        "rudder=0.5@10:40",
        "--out",
        text(&csv),
    ]);
    let out = tool("plot.py", &[text(&csv), "--out", text(&png)]);
    assert_ran(&out, "plot.py");
    let rows = data_rows(&csv);
    assert!(
        stdout(&out).contains(&format!("remus.csv ({rows} states, 3 commands)")),
        "every row and the three actuators read: {}",
        stdout(&out)
    );
    assert_plot(&png);
}

#[test]
fn plot_overlays_a_reference_trajectory() {
    if !python_modules_available(&["matplotlib"], "the plot.py --compare test") {
        return;
    }
    let dir = Scratch::new("plot-compare");
    let (csv, png) = (dir.file("steps.csv"), dir.file("steps.png"));
    // The reference's schedule (tests/fidelity.rs): 1400 of 1525 rpm, rudder ±8° of 15°,
    // stern plane −3°; from 40 m, as the reference has no surface.
    marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "150",
        "--every",
        "0.1",
        "--start",
        "0,0,40",
        "--set",
        "propeller=0.918",
        "--set",
        "rudder=0.533@20:60",
        "--set",
        "rudder=-0.533@60:100",
        "--set",
        "stern_plane=-0.2@40:80",
        "--out",
        text(&csv),
    ]);
    let reference = reference("pvs_remus100_rudder_stern_steps.csv");
    let out = tool(
        "plot.py",
        &[
            text(&csv),
            "--compare",
            text(&reference),
            "--relative",
            "--out",
            text(&png),
        ],
    );
    assert_ran(&out, "plot.py --compare");
    // The reference's commands (rad, rpm, named u_cmd1…) are not ours: none is drawn.
    let expected = format!(
        "steps.csv ({} states, 3 commands) and pvs_remus100_rudder_stern_steps.csv ({} states, 0 commands)",
        data_rows(&csv),
        data_rows(&reference)
    );
    assert!(stdout(&out).contains(&expected), "{}", stdout(&out));
    assert_plot(&png);
}

/// Writes an MCAP file as `marine-sitl run --record` does by the JSON contract: /state and
/// /actuators, plus a protobuf /tf channel that plot.py must skip.
const WRITE_MCAP: &str = r#"
import json, math, sys
from mcap.writer import Writer
with open(sys.argv[1], "wb") as f:
    w = Writer(f)
    w.start()
    state = w.register_channel("/state", "json", 0)
    actuators = w.register_channel("/actuators", "json", 0)
    tf_schema = w.register_schema("foxglove.FrameTransforms", "protobuf", b"\x0a\x00")
    tf = w.register_channel("/tf", "protobuf", tf_schema)
    for k in range(400):
        t = 0.05 * k
        psi = 0.1 * t
        ns = int(t * 1e9)
        s = {"t": t, "x": 8 * math.sin(psi), "y": 8 * (1 - math.cos(psi)), "z": 3 + 0.05 * t,
             "phi": 0.01, "theta": -0.02, "psi": psi, "u": 0.8, "v": 0.0, "w": 0.05,
             "p": 0.0, "q": 0.0, "r": 0.1, "depth": 3.1 + 0.05 * t}
        w.add_message(state, ns, json.dumps(s).encode(), ns)
        command = {"propeller": 0.7, "rudder": 0.4 if t > 2 else 0.0}
        w.add_message(actuators, ns, json.dumps({"t": t, "command": command, "state": command}).encode(), ns)
        w.add_message(tf, ns, b"\xff\x01 not json", ns)
    w.finish()
"#;

#[test]
fn plot_reads_an_mcap_recording() {
    if !python_modules_available(&["matplotlib", "mcap"], "the plot.py MCAP test") {
        return;
    }
    let dir = Scratch::new("plot-mcap");
    let (mcap, png) = (dir.file("run.mcap"), dir.file("run.png"));
    let out = Command::new("python3")
        .args(["-c", WRITE_MCAP, text(&mcap)])
        .output()
        .unwrap();
    assert_ran(&out, "the MCAP writer");
    let out = tool("plot.py", &[text(&mcap), "--out", text(&png)]);
    assert_ran(&out, "plot.py on MCAP");
    assert!(
        stdout(&out).contains("run.mcap (400 states, 2 commands)"),
        "{}",
        stdout(&out)
    );
    assert_plot(&png);
}

/// Counts a recording's channels and messages with the Python `mcap` reader (not ours): one
/// line `TOPIC ENCODING SCHEMA COUNT` per channel, sorted by topic.
const COUNT_MCAP: &str = r#"
import sys
from collections import Counter
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    counts = Counter(channel.topic for _, channel, _ in reader.iter_messages())
for channel in sorted(summary.channels.values(), key=lambda c: c.topic):
    schema = summary.schemas[channel.schema_id].name if channel.schema_id else "-"
    print(channel.topic, channel.message_encoding, schema, counts[channel.topic])
"#;

#[test]
fn python_reads_a_simulate_recording_and_plot_draws_it() {
    if !python_modules_available(&["matplotlib", "mcap"], "the MCAP recording test") {
        return;
    }
    let dir = Scratch::new("record-mcap");
    let (mcap, png) = (dir.file("remus.mcap"), dir.file("remus.png"));
    marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "10",
        "--dt",
        "0.01",
        "--start",
        "0,0,20,90",
        "--set",
        "propeller=1",
        "--set",
        "rudder=0.3@5:10",
        "--record",
        text(&mcap),
    ]);
    let out = Command::new("python3")
        .args(["-c", COUNT_MCAP, text(&mcap)])
        .output()
        .unwrap();
    assert_ran(&out, "the Python mcap reader");
    // 10 s: the poses and time series every 20 ms from t = 0 (501), the scene every 0.2 s.
    assert_eq!(
        stdout(&out),
        "/actuators json marine_sitl.Actuators 501\n\
         /scene protobuf foxglove.SceneUpdate 51\n\
         /state json marine_sitl.State 501\n\
         /tf protobuf foxglove.FrameTransforms 501\n"
    );
    let out = tool("plot.py", &[text(&mcap), "--out", text(&png)]);
    assert_ran(&out, "plot.py on a recording of simulate");
    assert!(
        stdout(&out).contains("remus.mcap (501 states, 3 commands)"),
        "{}",
        stdout(&out)
    );
    assert_plot(&png);
}

/// `marine-sitl run` serving the MAVLink HIL link, killed when dropped; its stderr is read
/// in a thread so that the status line never fills the pipe.
struct Served {
    child: Child,
    log: Option<JoinHandle<String>>,
}

impl Served {
    fn start(vehicle: &str, link: &str) -> Served {
        let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args([
                "run",
                vehicle,
                "--link",
                link,
                "--speedup",
                "4",
                "--exit-after",
                "60",
            ])
            .current_dir(repo())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut err = child.stderr.take().unwrap();
        // The first line says the link is open.
        let mut first = Vec::new();
        let mut byte = [0u8; 1];
        while err.read(&mut byte).unwrap() == 1 && byte[0] != b'\n' {
            first.push(byte[0]);
        }
        let first = String::from_utf8_lossy(&first).into_owned();
        assert!(first.contains("MAVLink HIL on"), "{first}");
        let log = std::thread::spawn(move || {
            let mut rest = String::new();
            let _ = err.read_to_string(&mut rest);
            first + "\n" + &rest
        });
        Served {
            child,
            log: Some(log),
        }
    }

    /// Stops the simulator; returns what it printed.
    fn finish(mut self) -> String {
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.log.take().unwrap().join().unwrap()
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn free_tcp_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The value of `name=` on the `final …` line.
fn final_value(stdout: &str, name: &str) -> f64 {
    let last = stdout.lines().last().unwrap_or("");
    assert!(last.starts_with("final "), "{stdout}");
    last.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{name}=")))
        .unwrap_or_else(|| panic!("no {name}= in {last}"))
        .parse()
        .unwrap()
}

#[test]
fn drive_pwm_pattern_moves_the_rov_forward_then_stops_it() {
    if !pymavlink_available("the drive.py PWM test") {
        return;
    }
    let dir = Scratch::new("drive-pwm");
    let result = dir.file("result.csv");
    let port = free_udp_port();
    let sim = Served::start(
        "params/vehicles/bluerov2.toml",
        &format!("mavlink:udpin:127.0.0.1:{port}"),
    );
    // ArduSub's forward mix for the vectored frame, for 6 s of the vehicle's time; then
    // nothing (0 µs: no pulse) for 2 s.
    let out = tool(
        "drive.py",
        &[
            "--connect",
            &format!("udpout:127.0.0.1:{port}"),
            "--vehicle",
            "params/vehicles/bluerov2.toml",
            "--pwm",
            "1380,1380,1620,1620,1500,1500@0:6",
            "--duration",
            "8",
            "--out",
            text(&result),
            "--timeout",
            "40",
        ],
    );
    let log = sim.finish();
    assert_ran(&out, &format!("drive.py (simulator said: {log})"));
    let run = RefTrajectory::read(&result);
    let (north_6, east_6) = (run.at("x", 6.0), run.at("y", 6.0));
    assert!(
        north_6 > 2.0,
        "forward PWM moves the ROV north: {north_6:.2} m"
    );
    assert!(east_6.abs() < 0.2, "and not sideways: east {east_6:.2} m");
    assert!(run.at("psi", 6.0).to_degrees().abs() < 3.0, "nor turns it");
    assert_eq!(
        run.at("servo1", 3.0),
        1380.0,
        "the pattern inside its window"
    );
    assert_eq!(run.at("servo1", 7.0), 0.0, "and nothing after it");
    assert!(
        run.at("u", 7.9) < run.at("u", 6.0) - 0.2,
        "without thrust the ROV slows: u {:.2} → {:.2} m/s",
        run.at("u", 6.0),
        run.at("u", 7.9)
    );
    // With the vehicle file, down is the truth's z and depth the pressure sensor's.
    let (z, depth) = (run.at("z", 7.0), run.at("depth", 7.0));
    assert!(
        (z - depth).abs() < 0.1,
        "pressure depth {depth:.3} m against z {z:.3} m"
    );
    let t_last = run.rows.last().unwrap()[run.col("t")];
    assert!(
        (7.9..8.1).contains(&t_last),
        "8 s driven, last row {t_last}"
    );
    let north_final = final_value(&stdout(&out), "north");
    assert!(
        (north_final - run.at("x", t_last)).abs() < 0.05,
        "the final line is the last state: {north_final} m"
    );
}

#[test]
fn drive_csv_controls_pattern_turns_the_rov_over_tcp() {
    if !pymavlink_available("the drive.py CSV test") {
        return;
    }
    let dir = Scratch::new("drive-csv");
    let (pattern, result) = (dir.file("pattern.csv"), dir.file("result.csv"));
    // bluerov2.toml has no [px4] map: control i drives actuator i in file order. Forward for
    // 3 s, then yaw right (clockwise seen from above) for 3 s; the last row ends the run.
    std::fs::write(
        &pattern,
        "# forward, then yaw right\n\
         t,motor1,motor2,motor3,motor4,motor5,motor6\n\
         0,-0.3,-0.3,0.3,0.3,0,0\n\
         3,-0.3,0.3,-0.3,0.3,0,0\n\
         6,0,0,0,0,0,0\n",
    )
    .unwrap();
    let port = free_tcp_port();
    let sim = Served::start(
        "params/vehicles/bluerov2.toml",
        &format!("mavlink:tcpin:127.0.0.1:{port}"),
    );
    let out = tool(
        "drive.py",
        &[
            "--connect",
            &format!("tcp:127.0.0.1:{port}"),
            "--csv",
            text(&pattern),
            "--out",
            text(&result),
            "--timeout",
            "40",
        ],
    );
    let log = sim.finish();
    assert_ran(&out, &format!("drive.py --csv (simulator said: {log})"));
    let run = RefTrajectory::read(&result);
    assert!(
        run.columns.iter().any(|c| c == "control0"),
        "values in -1..1 are sent as HIL_ACTUATOR_CONTROLS: {:?}",
        run.columns
    );
    assert_eq!(run.at("control1", 1.0), -0.3);
    assert_eq!(run.at("control1", 4.0), 0.3, "row held until the next");
    let north_3 = run.at("x", 3.0);
    assert!(north_3 > 1.0, "forward first: north {north_3:.2} m at 3 s");
    let yaw_end = run.at("psi", 6.0).to_degrees();
    assert!(
        yaw_end > 20.0,
        "then a turn to the right: yaw {yaw_end:.1}°"
    );
    let t_last = run.rows.last().unwrap()[run.col("t")];
    assert!(
        (5.9..6.1).contains(&t_last),
        "ends at the last row: {t_last}"
    );
}

#[test]
fn drive_says_when_nothing_answers() {
    if !pymavlink_available("the drive.py no-simulator test") {
        return;
    }
    let port = free_udp_port();
    let started = std::time::Instant::now();
    let out = tool(
        "drive.py",
        &[
            "--connect",
            &format!("udpout:127.0.0.1:{port}"),
            "--pwm",
            "1500@0:30",
        ],
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("sent nothing"), "{err}");
    assert!(err.contains(&port.to_string()), "names the port: {err}");
    assert!(
        started.elapsed().as_secs() < 20,
        "gives up after a few silent seconds, not the whole pattern"
    );
}

/// A bad argument or file: exit status 2 and one line on stderr that names it, no traceback.
fn assert_refused(out: &Output, names: &[&str]) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(!err.contains("Traceback"), "{err}");
    for n in names {
        assert!(err.contains(n), "names {n}: {err}");
    }
}

#[test]
fn tools_refuse_bad_input_in_one_line() {
    // Input is checked before matplotlib, mcap or pymavlink is imported: Python 3.11 (which
    // drive.py's tomllib needs) is enough.
    if !python_modules_available(&["tomllib"], "the tools' bad-input test") {
        return;
    }
    let dir = Scratch::new("bad-input");
    let missing = dir.file("missing.csv");
    assert_refused(&tool("plot.py", &[text(&missing)]), &["missing.csv"]);

    let no_psi = dir.file("no_psi.csv");
    std::fs::write(
        &no_psi,
        "t,x,y,z,phi,theta,u,v,w,p,q,r\n0,0,0,0,0,0,0,0,0,0,0,0\n",
    )
    .unwrap();
    assert_refused(&tool("plot.py", &[text(&no_psi)]), &["no_psi.csv", "psi"]);

    let bad_cell = dir.file("bad_cell.csv");
    std::fs::write(&bad_cell, "t,servo1\n0,1500\n1,15OO\n").unwrap();
    assert_refused(
        &tool("drive.py", &["--csv", text(&bad_cell)]),
        &["bad_cell.csv line 3", "servo1", "15OO"],
    );

    assert_refused(
        &tool("drive.py", &["--pwm", "1500,1600@5:2"]),
        &["--pwm 1500,1600@5:2", "T0 < T1"],
    );
    assert_refused(
        &tool("drive.py", &["--controls", "-0.3,1.5@0:5"]),
        &["--controls -0.3,1.5@0:5", "-1..1"],
    );
}
