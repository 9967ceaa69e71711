//! `marine-sitl launch` against a scripted ArduPilot (tests/common/fake_ardupilot.rs: this test
//! binary itself, behind a wrapper script where `build/sitl/bin/ardusub` would be). The tests stop `launch`
//! every way a user can (SIGINT, SIGTERM, `--exit-after`), kill the autopilot and `launch`
//! outright, and check each time that nothing they started is left running.
//!
//! Each test has its own instance number (20–29: campaigns take 60–99), so its own ports. The real autopilots go
//! through `launch` in tests/interop.rs.

mod common;
use common::*;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

#[path = "common/fake_ardupilot.rs"]
mod fake_ardupilot;
use fake_ardupilot::{fake_tree, MODE};

/// The scripted ArduPilot: run by the wrapper script as
/// `launch-… --exact fake_autopilot --ignored`, never by the suite itself.
#[test]
#[ignore = "the scripted autopilot that the launch tests start; not a test of its own"]
fn fake_autopilot() {
    fake_ardupilot::run();
}

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("marine-sitl-launch-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `launch` running, its stdout read line by line on a thread.
struct Launch {
    child: Child,
    lines: mpsc::Receiver<String>,
    run_dir: PathBuf,
}

impl Launch {
    fn start(dir: &Path, instance: u16, mode: &str, extra: &[&str]) -> Launch {
        let tree = fake_tree(dir);
        let run_dir = dir.join("run");
        let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args(["launch", "bluerov2", "--ardupilot"])
            .arg(&tree)
            .args(["--instance", &instance.to_string(), "--run-dir"])
            .arg(&run_dir)
            .args(extra)
            .current_dir(dir)
            .env(MODE, mode)
            .env("XDG_CONFIG_HOME", dir.join("config"))
            .env_remove("ARDUPILOT_DIR")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, rx) = mpsc::channel();
        let stdout = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Launch {
            child,
            lines: rx,
            run_dir,
        }
    }

    /// Waits for the `ready after …` line and the endpoint lines after it.
    fn wait_ready(&self, limit: Duration) -> Vec<String> {
        let deadline = Instant::now() + limit;
        let mut got = Vec::new();
        while Instant::now() < deadline {
            if let Ok(line) = self.lines.recv_timeout(Duration::from_millis(100)) {
                let done = line.starts_with("Ctrl-C");
                got.push(line);
                if done && got.iter().any(|l| l.starts_with("ready after")) {
                    return got;
                }
            }
        }
        panic!("launch was not ready within {limit:?}; stdout so far: {got:?}");
    }

    fn autopilot_pid(&self) -> i32 {
        let path = self.run_dir.join("ardupilot/fake.pid");
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Ok(text) = std::fs::read_to_string(&path) {
                if let Ok(pid) = text.trim().parse() {
                    return pid;
                }
            }
            assert!(Instant::now() < deadline, "the autopilot wrote no pid");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn signal(&self, signal: i32) {
        // SAFETY: kill has no memory effects.
        unsafe {
            libc::kill(self.child.id() as i32, signal);
        }
    }

    /// Waits for launch to exit (at most `limit`); its exit code and stderr.
    fn finish(mut self, limit: Duration) -> (Option<i32>, String, PathBuf) {
        let deadline = Instant::now() + limit;
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("launch did not exit within {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut err = String::new();
        self.child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        (status.code(), err, self.run_dir.clone())
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only asks whether the process (or, negative, the group) exists.
    unsafe { libc::kill(pid, 0) == 0 }
}

/// The autopilot and everything in its process group are gone (within `limit`).
fn assert_gone(pid: i32, limit: Duration) {
    let deadline = Instant::now() + limit;
    while (alive(pid) || alive(-pid)) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive(pid), "the autopilot (pid {pid}) is still running");
    assert!(
        !alive(-pid),
        "something of the autopilot's group {pid} is still running"
    );
}

fn run_json(run_dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn ready_endpoints_then_sigint_stops_everything_and_the_run_directory_says_what_ran() {
    let dir = scratch("sigint");
    let launch = Launch::start(&dir, 20, "", &["--foxglove=127.0.0.1:0"]);
    let ready = launch.wait_ready(Duration::from_secs(60));
    let pid = launch.autopilot_pid();
    assert!(ready[0].starts_with("ready after"), "{ready:?}");
    assert!(
        ready[0].contains("bluerov2 on ArduSub (vectored)"),
        "{ready:?}"
    );
    let text = ready.join("\n");
    assert!(
        text.contains("ground station  tcp:127.0.0.1:5960"),
        "{text}"
    );
    assert!(
        text.contains("Foxglove") && text.contains("ws://127.0.0.1:"),
        "{text}"
    );
    assert!(text.contains("run directory"), "{text}");
    // What the autopilot was started with: the interop matrix's command line, moved by -I 20.
    let args = std::fs::read_to_string(launch.run_dir.join("ardupilot/fake.args")).unwrap();
    for part in [
        "-w --model JSON:127.0.0.1 --speedup 1 -I 20 --home -35.363262,149.165237,0,0",
        "/params/1-sub.parm,",
        "/params/2-bluerov2.parm --serial0 tcp:0 --serial2 tcp:3",
    ] {
        assert!(args.contains(part), "`{part}` not in {args}");
    }
    std::thread::sleep(Duration::from_millis(500));
    launch.signal(libc::SIGINT);
    let (code, err, run_dir) = launch.finish(Duration::from_secs(10));
    assert_eq!(code, Some(0), "{err}");
    assert_gone(pid, Duration::from_secs(2));
    assert!(
        err.contains("waiting for its pre-arm checks (PreArm: fake autopilot warming up)"),
        "{err}"
    );

    let record = run_json(&run_dir);
    assert_eq!(record["exit_reason"], "SIGINT");
    assert_eq!(record["vehicle"]["name"], "bluerov2");
    assert_eq!(record["vehicle"]["sha256"].as_str().map(str::len), Some(64));
    assert_eq!(record["processes"][0]["pid"], pid);
    assert_eq!(record["processes"][0]["exit"], "stopped by SIGTERM");
    assert!(record["ready"].is_string() && record["ended"].is_string());
    let sim = record["simulator"]["command_line"].as_str().unwrap();
    assert!(
        sim.starts_with("marine-sitl run builtin:/params/vehicles/bluerov2.toml --instance 20"),
        "{sim}"
    );
    assert_eq!(
        record["autopilot"]["parameter_files"][1][0],
        "params/2-bluerov2.parm"
    );
    // The parameter files it booted with, the truth and the autopilot's output are all there.
    let ours = std::fs::read_to_string(run_dir.join("params/2-bluerov2.parm")).unwrap();
    assert_eq!(
        ours,
        std::fs::read_to_string(repo().join("params/ardupilot/bluerov2.parm")).unwrap()
    );
    let truth = std::fs::read_to_string(run_dir.join("truth.csv")).unwrap();
    assert!(truth.lines().count() > 10, "the truth log has rows");
    let output = std::fs::read_to_string(run_dir.join("ardupilot/output.log")).unwrap();
    assert!(output.contains("fake autopilot: instance 20"), "{output}");
    let texts = std::fs::read_to_string(run_dir.join("ardupilot/statustext.log")).unwrap();
    assert!(texts.contains("PreArm: fake autopilot warming up"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_stops_it_and_an_autopilot_that_ignores_sigterm_is_killed_after_2_s() {
    let dir = scratch("sigterm");
    let launch = Launch::start(&dir, 21, "ignore-term", &["--quiet"]);
    launch.wait_ready(Duration::from_secs(60));
    let pid = launch.autopilot_pid();
    let asked = Instant::now();
    launch.signal(libc::SIGTERM);
    let (code, err, run_dir) = launch.finish(Duration::from_secs(10));
    let took = asked.elapsed();
    assert_eq!(code, Some(0), "{err}");
    assert_gone(pid, Duration::from_secs(1));
    assert!(
        took >= Duration::from_secs(2),
        "SIGKILL came before 2 s ({took:?})"
    );
    let record = run_json(&run_dir);
    assert_eq!(record["exit_reason"], "SIGTERM");
    assert_eq!(
        record["processes"][0]["exit"],
        "killed (SIGKILL) after not stopping on SIGTERM"
    );
    assert!(err.is_empty(), "--quiet: {err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_autopilot_killed_outright_is_reported_with_its_last_lines_and_launch_fails() {
    let dir = scratch("killed");
    let launch = Launch::start(&dir, 22, "", &[]);
    launch.wait_ready(Duration::from_secs(60));
    let pid = launch.autopilot_pid();
    // SAFETY: kill has no memory effects.
    unsafe {
        libc::kill(pid, libc::SIGKILL);
    }
    let (code, err, run_dir) = launch.finish(Duration::from_secs(10));
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&format!("ardusub (pid {pid}) exited after")),
        "{err}"
    );
    assert!(err.contains("signal: 9"), "{err}");
    assert!(err.contains("Its last lines:\n  | "), "{err}");
    assert!(err.contains("fake autopilot: instance 22"), "{err}");
    assert_gone(pid, Duration::from_secs(1));
    let record = run_json(&run_dir);
    assert!(record["exit_reason"]
        .as_str()
        .unwrap()
        .contains("exited after"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn restart_starts_a_dead_autopilot_again() {
    let dir = scratch("restart");
    let launch = Launch::start(&dir, 23, "die-once", &["--restart"]);
    // The first one dies 0.3 s after it started, before it is ready; the second lives.
    launch.wait_ready(Duration::from_secs(60));
    let pid = launch.autopilot_pid();
    let record = run_json(&launch.run_dir);
    assert_eq!(record["processes"].as_array().map(Vec::len), Some(2));
    assert_eq!(record["processes"][0]["exit"], "exit status: 3");
    assert_eq!(record["processes"][1]["pid"], pid);
    launch.signal(libc::SIGINT);
    let (code, err, _) = launch.finish(Duration::from_secs(10));
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("--restart: starting ardusub again"), "{err}");
    assert!(err.contains("giving up on purpose"), "{err}");
    assert_gone(pid, Duration::from_secs(1));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn launch_killed_outright_takes_the_autopilot_with_it() {
    let dir = scratch("sigkill");
    let launch = Launch::start(&dir, 24, "ignore-term", &["--quiet"]);
    launch.wait_ready(Duration::from_secs(60));
    let pid = launch.autopilot_pid();
    launch.signal(libc::SIGKILL);
    let (code, _, _) = launch.finish(Duration::from_secs(5));
    assert_eq!(code, None, "killed by a signal");
    // The parent-death signal: no launcher, no autopilot (even one that ignores SIGTERM).
    assert_gone(pid, Duration::from_secs(2));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_vehicle_that_never_gets_ready_fails_after_ready_timeout_saying_why() {
    let dir = scratch("never");
    let launch = Launch::start(&dir, 25, "never-ready", &["--ready-timeout", "3"]);
    let pid = launch.autopilot_pid();
    let (code, err, run_dir) = launch.finish(Duration::from_secs(20));
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("ardusub was not ready after 3 s (waiting for its pre-arm checks (PreArm: fake autopilot warming up))"),
        "{err}"
    );
    assert_gone(pid, Duration::from_secs(1));
    assert!(run_json(&run_dir)["ready"].is_null());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn exit_after_stops_it_on_time() {
    let dir = scratch("exit-after");
    let launch = Launch::start(&dir, 26, "", &["--exit-after", "4", "--quiet"]);
    let pid = launch.autopilot_pid();
    let (code, err, run_dir) = launch.finish(Duration::from_secs(20));
    assert_eq!(code, Some(0), "{err}");
    assert_gone(pid, Duration::from_secs(1));
    assert_eq!(run_json(&run_dir)["exit_reason"], "--exit-after 4");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_an_autopilot_build_it_says_where_to_get_one_and_starts_nothing() {
    let dir = scratch("none-found");
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["launch", "otter"])
        .current_dir(&dir)
        .env("XDG_CONFIG_HOME", dir.join("config"))
        .env("HOME", &dir)
        .env_remove("ARDUPILOT_DIR")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("ArduPilot's ardurover was not found"), "{err}");
    assert!(err.contains("--ardupilot DIR"), "{err}");
    assert!(
        err.contains("marine-sitl setup ardupilot --dir DIR"),
        "{err}"
    );
    assert!(err.contains("docs/ardupilot.md"), "{err}");
    assert!(err.lines().count() <= 6, "a few lines: {err}");
    assert!(
        !dir.join("runs").exists(),
        "no run directory for a run that never started"
    );
    // PX4 likewise, and a vehicle the catalogue does not have.
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["launch", "otter", "--autopilot", "px4"])
        .current_dir(&dir)
        .env("XDG_CONFIG_HOME", dir.join("config"))
        .env_remove("PX4_BUILD_DIR")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("PX4 SITL was not found"));
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["launch", "titanic"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("`titanic` is neither a file nor a vehicle of the catalogue"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn setup_remembers_a_build_that_launch_then_finds() {
    let dir = scratch("setup");
    let tree = fake_tree(&dir);
    let config = dir.join("config");
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["setup", "ardupilot", "--dir"])
        .arg(&tree)
        .env("XDG_CONFIG_HOME", &config)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("build/sitl/bin/ardusub"), "{text}");
    let saved = std::fs::read_to_string(config.join("marine-sitl/autopilots.toml")).unwrap();
    assert!(saved.contains("ardupilot = \""), "{saved}");
    // launch finds it with no flag and no variable.
    let mut launch = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "launch",
            "bluerov2",
            "--instance",
            "27",
            "--exit-after",
            "3",
            "--quiet",
            "--run-dir",
        ])
        .arg(dir.join("run"))
        .env("XDG_CONFIG_HOME", &config)
        .env_remove("ARDUPILOT_DIR")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = launch.wait().unwrap();
    let mut err = String::new();
    launch
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(status.success(), "{err}");
    let record = run_json(&dir.join("run"));
    assert!(record["autopilot"]["binary"]
        .as_str()
        .unwrap()
        .ends_with("ardupilot/build/sitl/bin/ardusub"));
    // A place without a build is refused with what to do.
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["setup", "px4", "--dir"])
        .arg(&dir)
        .env("XDG_CONFIG_HOME", &config)
        .env("HOME", &dir)
        .env_remove("PX4_BUILD_DIR")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("docs/px4.md"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn with_no_autopilot_the_simulator_runs_alone_and_a_script_drives_it() {
    let dir = scratch("alone");
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "launch",
            "bluerov2",
            "--autopilot",
            "none",
            "--link",
            "mavlink:udpin:127.0.0.1:0",
            "--exit-after",
            "1",
            "--run-dir",
        ])
        .arg(dir.join("run"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.starts_with("ready after"), "{text}");
    assert!(text.contains("bluerov2 with no autopilot"), "{text}");
    let record = run_json(&dir.join("run"));
    assert_eq!(record["exit_reason"], "--exit-after 1");
    assert!(record["processes"].as_array().unwrap().is_empty());
    assert!(record["simulator"]["listening"]
        .as_str()
        .unwrap()
        .contains("MAVLink HIL"));
    let _ = std::fs::remove_dir_all(&dir);
}
