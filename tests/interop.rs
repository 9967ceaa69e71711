//! The interop matrix: every vehicle file against every real autopilot frame it names,
//! ArduPilot (ArduSub, Rover) and PX4 built from source, started by `marine-sitl launch` (so the
//! launcher is what the matrix proves), flown by marine-sitl's pilot (`src/pilot/`, the Rust
//! pilot the campaigns use; `tools/pilot.py` is the same in pymavlink) as a pilot and a ground
//! station would, and judged on marine-sitl's truth log in the run directory.
//!
//! Each case: the autopilot boots on our data with what the vehicle file's `[ardupilot]` or
//! `[px4]` section names (ArduPilot's default files then `params/ardupilot/<vehicle>.parm`;
//! the airframe and `params/px4/<vehicle>.env`), is ready when launch says so, arms with its normal
//! checks, and in its manual mode moves the vehicle the way each stick asks; the ROVs hold
//! depth in ALT_HOLD and stay level driving forward in STABILIZE; the boats and rovers fly a
//! 35 m square mission in AUTO to the end.
//!
//! Needs `ARDUPILOT_DIR` (an ArduPilot tree with `build/sitl/bin/ardusub` and `ardurover`) and
//! `PX4_BUILD_DIR` (`…/build/px4_sitl_default`); without them a case says why and
//! passes without running. `tools/interop.sh` runs the whole matrix and prints its table.
//! Loopback only; each case has its own instance number, so its own ports. The fleets (worlds
//! of several autopilots, `launch --world`) are in `interop/fleet.rs`.

mod common;
use common::*;
use marine_sitl::pilot::{self, Flavour, Flight, Phase, Waypoint};
#[path = "common/docs.rs"]
mod docs_runner;
#[path = "interop/fleet.rs"]
mod fleet;
use marine_sitl::math::{GeoPoint, LocalFrame};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Autopilot {
    ArduSub,
    Rover,
    Px4 { airframe: u32 },
}

/// A stick a pilot moves, and what the vehicle must then do.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stick {
    Forward,
    TurnRight,
    Right,
    Up,
    Down,
}

struct Case {
    vehicle: &'static str,
    frame: &'static str,
    autopilot: Autopilot,
    /// ArduPilot's own default parameter files before ours: what the vehicle file's
    /// `[ardupilot] defaults` must say (launch reads them from there).
    defaults: &'static [&'static str],
    /// The mode the autopilot arms in and the sticks are flown in: its manual mode, or where
    /// its manual mode has no heading hold that the frame's mixing needs, its stabilised one.
    manual_mode: &'static str,
    /// The frame's own mixing also turns the vehicle on the lateral stick: judge the lateral
    /// motion in the vehicle's own frame and let it turn.
    lateral_turns: bool,
    /// ROVs: the largest roll and pitch allowed at full forward in the stabilised mode (°).
    level_deg: f64,
    sticks: &'static [Stick],
    /// ROVs: ALT_HOLD for 15 s, STABILIZE at full forward.
    rov_modes: bool,
    mission: bool,
    /// `--start` for marine-sitl (PX4's UUV cannot dive in MANUAL: it starts at depth).
    start: Option<&'static str>,
    /// PX4's UUV: the phases flown in OFFBOARD (attitude and body thrust), and a 15 s hold.
    offboard: bool,
    /// ArduSub under water with no GPS: the DVL and acoustic fixes over the side channel
    /// (`--ardupilot-mavlink` to SERIAL1, `sub-dvl-ugps.parm`), a 0.2 m/s current toward the
    /// east, and POSHOLD for 80 s instead of the sticks.
    dvl_hold: bool,
    /// A scenario file for marine-sitl (`--scenario`): the same checks in a sea.
    scenario: Option<&'static str>,
}

/// `launch`, interrupted (SIGINT, as Ctrl-C) when the case ends however it ends; it stops the
/// autopilot and the simulator itself.
struct Launched(Child);

impl Launched {
    /// SIGINT, and its exit status once it has stopped everything.
    fn stop(&mut self) -> Option<std::process::ExitStatus> {
        // SAFETY: kill has no memory effects.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGINT);
        }
        let deadline = Instant::now() + Duration::from_secs(15);
        while Instant::now() < deadline {
            if let Ok(Some(s)) = self.0.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
        None
    }
}

impl Drop for Launched {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            self.stop();
        }
    }
}

/// One line of the matrix's table.
struct Row {
    check: String,
    pass: bool,
    figures: String,
}

impl Row {
    fn new(check: &str, pass: bool, figures: String) -> Row {
        Row {
            check: check.to_string(),
            pass,
            figures,
        }
    }
}

/// The truth log (`run --log`): time and the state columns by name.
struct Truth {
    t: Vec<f64>,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    phi: Vec<f64>,
    theta: Vec<f64>,
    psi: Vec<f64>,
}

impl Truth {
    fn read(path: &Path) -> Truth {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        // The last row may be cut short where the run was stopped. Text columns (`faults`)
        // read as NaN: only the numeric ones are picked.
        let rows: Vec<Vec<f64>> = lines
            .map(|l| {
                l.split(',')
                    .map(|v| v.parse().unwrap_or(f64::NAN))
                    .collect::<Vec<f64>>()
            })
            .filter(|r| r.len() == header.len() && !r[0].is_nan())
            .collect();
        let pick = |name: &str| {
            let c = col(name);
            rows.iter().map(|r| r[c]).collect::<Vec<f64>>()
        };
        Truth {
            t: pick("t"),
            x: pick("x"),
            y: pick("y"),
            z: pick("z"),
            phi: pick("phi"),
            theta: pick("theta"),
            psi: pick("psi"),
        }
    }

    /// Row indices with t in [from, to] (s).
    fn window(&self, from: f64, to: f64) -> Vec<usize> {
        (0..self.t.len())
            .filter(|&i| self.t[i] >= from && self.t[i] <= to)
            .collect()
    }

    fn position(&self, i: usize) -> Vector3<f64> {
        Vector3::new(self.x[i], self.y[i], self.z[i])
    }

    /// The largest |roll| and |pitch| over these rows (°).
    fn max_tilt_deg(&self, rows: &[usize]) -> (f64, f64) {
        let max = |v: &[f64]| {
            rows.iter()
                .map(|&i| v[i].abs())
                .fold(0.0, f64::max)
                .to_degrees()
        };
        (max(&self.phi), max(&self.theta))
    }
}

/// ArduPilot's --speedup; marine-sitl's --speedup for PX4 (real time × it, not lockstep).
const SPEEDUP: &str = "5";
const PX4_SPEEDUP: &str = "2";
/// The mission: a 35 m square from home, north, east, south and west.
const SQUARE: [(f64, f64); 4] = [(35.0, 0.0), (35.0, 35.0), (0.0, 35.0), (0.0, 0.0)];

fn ardupilot_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os("ARDUPILOT_DIR")?);
    dir.join("build/sitl/bin").exists().then_some(dir)
}

fn px4_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os("PX4_BUILD_DIR")?);
    dir.join("bin/px4").exists().then_some(dir)
}

/// The pilot's plan for a case: stick phases with rests between, the ROVs' modes, the
/// mission first (it starts from home, facing north).
fn plan(case: &Case) -> Vec<String> {
    let mut args = Vec::new();
    if case.dvl_hold {
        // Down to 4 m (the acoustic fixes start at 1 m), depth held while the EKF takes the
        // acoustic fixes as its GPS, then the position hold that is judged.
        for phase in [
            "descend:8:0,0,-0.6,0",
            "mode=ALT_HOLD:15:0,0,0,0",
            "mode=POSHOLD:80:0,0,0,0",
        ] {
            args.extend(["--phase".to_string(), phase.to_string()]);
        }
        return args;
    }
    let rov = case.autopilot == Autopilot::ArduSub
        || case.autopilot == (Autopilot::Px4 { airframe: 1022 });
    if case.autopilot == Autopilot::ArduSub {
        args.push("--phase".into());
        args.push("descend:8:0,0,-0.6,0".into());
    }
    // The vehicle comes to rest first (after the mission, or the descent).
    args.push("--phase".into());
    args.push("settle:5:0,0,0,0".into());
    for stick in case.sticks {
        let (name, secs, sticks) = match stick {
            Stick::Forward => ("forward", 8, "0.5,0,0,0".to_string()),
            Stick::TurnRight if rov => ("turn_right", 6, "0,0,0,0.5".to_string()),
            Stick::TurnRight => ("turn_right", 6, "0.4,0,0,1".to_string()),
            Stick::Right => ("right", 8, "0,0.6,0,0".to_string()),
            Stick::Up => ("up", 4, "0,0,0.6,0".to_string()),
            Stick::Down => ("down", 4, "0,0,-0.6,0".to_string()),
        };
        args.push("--phase".into());
        args.push(format!("{name}:{secs}:{sticks}"));
        args.push("--phase".into());
        args.push(format!("rest_{name}:4:0,0,0,0"));
    }
    if case.offboard {
        args.push("--phase".into());
        args.push("hold:15:0,0,0,0".into());
    }
    if case.rov_modes {
        let hold = if case.autopilot == Autopilot::ArduSub {
            "ALT_HOLD"
        } else {
            "ALTCTL"
        };
        let stab = if case.autopilot == Autopilot::ArduSub {
            "STABILIZE"
        } else {
            "STABILIZED"
        };
        args.push("--phase".into());
        args.push(format!("mode={hold}:15:0,0,0,0"));
        args.push("--phase".into());
        args.push(format!("mode={stab}:15:1,0,0,0"));
        args.push("--phase".into());
        args.push("mode=MANUAL:12:0.3,0,0,0".into());
    }
    args
}

/// Runs one case and returns its rows (an empty list if it was skipped).
fn run_case(case: &Case, instance: u16) -> Vec<Row> {
    let vehicle_path = repo().join("params/vehicles").join(case.vehicle);
    let vehicle = load(case.vehicle);
    let home = vehicle.home;
    let available = match case.autopilot {
        Autopilot::ArduSub | Autopilot::Rover => ardupilot_dir().is_some(),
        Autopilot::Px4 { .. } => px4_dir().is_some(),
    };
    if !available {
        eprintln!(
            "skipped {} / {}: set ARDUPILOT_DIR to an ArduPilot tree built for SITL, PX4_BUILD_DIR to …/build/px4_sitl_default",
            case.vehicle, case.frame
        );
        return Vec::new();
    }
    let scratch = std::env::temp_dir().join(format!(
        "marine-sitl-interop-{}-{instance}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    let run_dir = scratch.join("run");
    let truth_path = run_dir.join("truth.csv");
    let launch_log = std::fs::File::create(scratch.join("launch.log")).unwrap();

    let mut launch_args: Vec<String> = vec![
        "launch".into(),
        vehicle_path.display().to_string(),
        "--instance".into(),
        instance.to_string(),
        "--run-dir".into(),
        run_dir.display().to_string(),
        // A case that never gets there fails rather than waiting for ever.
        "--ready-timeout".into(),
        "180".into(),
    ];
    if let Some(start) = case.start {
        launch_args.push(format!("--start={start}"));
    }
    if let Some(file) = case.scenario {
        launch_args.extend([
            "--scenario".into(),
            repo().join("scenarios").join(file).display().to_string(),
        ]);
    }
    if case.dvl_hold {
        launch_args.extend(["--dvl".into(), "--current".into(), "0.2,90".into()]);
    }
    let (connect, flavour) = match case.autopilot {
        Autopilot::ArduSub | Autopilot::Rover => {
            let setup = vehicle.autopilots.ardupilot.as_ref();
            assert_eq!(
                setup.map(|a| a.defaults.clone()),
                Some(case.defaults.iter().map(|d| d.to_string()).collect()),
                "{}: the vehicle file's [ardupilot] defaults",
                case.vehicle
            );
            launch_args.extend([
                "--autopilot".into(),
                "ardupilot".into(),
                "--speedup".into(),
                SPEEDUP.into(),
            ]);
            let flavour = if case.autopilot == Autopilot::ArduSub {
                Flavour::ArduSub
            } else {
                Flavour::Rover
            };
            (format!("tcp:127.0.0.1:{}", 5760 + 10 * instance), flavour)
        }
        Autopilot::Px4 { airframe } => {
            assert_eq!(
                vehicle.autopilots.px4.as_ref().map(|p| p.airframe),
                Some(airframe),
                "the vehicle file's [px4] airframe"
            );
            launch_args.extend([
                "--autopilot".into(),
                "px4".into(),
                // Real time × PX4_SPEEDUP rather than lockstep: in lockstep PX4 runs as fast
                // as we answer, and a ground station paced by the wall clock would look lost
                // to it.
                "--speedup".into(),
                PX4_SPEEDUP.into(),
                // The pilot is a process on a shared machine: give its sticks 2 s of PX4 time,
                // not 0.5, before PX4 calls the radio lost (a harness setting, not the
                // vehicle's: params/px4/ leaves it alone).
                "--param".into(),
                "COM_RC_LOSS_T=2".into(),
            ]);
            (
                format!("udpout:127.0.0.1:{}", 18570 + instance),
                Flavour::Px4 {
                    uuv: airframe == 1022,
                },
            )
        }
    };
    let mut launch = Launched(
        Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args(&launch_args)
            .stdout(Stdio::piped())
            .stderr(launch_log)
            .spawn()
            .unwrap(),
    );
    // The pilot starts when launch says the vehicle is ready (its pre-arm checks pass).
    let ready = {
        use std::io::BufRead;
        let stdout = launch.0.stdout.take().unwrap();
        let mut lines = std::io::BufReader::new(stdout).lines();
        let first = lines.next().and_then(Result::ok).unwrap_or_default();
        // The rest (the endpoints) is read and dropped on a thread of its own.
        std::thread::spawn(move || lines.for_each(drop));
        first
    };
    if !ready.starts_with("ready after") {
        drop(launch);
        let log = std::fs::read_to_string(scratch.join("launch.log")).unwrap_or_default();
        panic!(
            "{} / {}: launch was never ready:\n{log}",
            case.vehicle, case.frame
        );
    }

    let mission: Option<Vec<Waypoint>> = case.mission.then(|| {
        let frame = LocalFrame::new(home);
        SQUARE
            .iter()
            .map(|(n, e)| {
                let p: GeoPoint = frame.ned_to_geo(&Vector3::new(*n, *e, 0.0));
                Waypoint {
                    lat_deg: p.lat_deg,
                    lon_deg: p.lon_deg,
                }
            })
            .collect()
    });
    let phases: Vec<Phase> = plan(case)
        .iter()
        .filter(|a| *a != "--phase")
        .map(|a| Phase::parse(a).unwrap())
        .collect();
    let opts = pilot::Options {
        flavour,
        connect,
        mode: case.manual_mode.to_string(),
        phases,
        mission,
        mission_first: true,
        // Arming takes 24–32 s and varies by seconds from run to run: started when armed, the
        // mission met the seas at another phase each time (its worst track 4.6–8.4 m in six
        // runs). At a fixed time on the autopilot's clock, which is the simulation's, it meets
        // the same seas (6.9–7.3 m in three runs).
        mission_at_s: case.scenario.is_some().then_some(45.0),
        mission_timeout_s: 400.0,
        offboard: case.offboard,
        timeout: Duration::from_secs(400),
    };
    let mut text = String::new();
    let flight = pilot::fly(&opts, &mut |line| {
        text.push_str(line);
        text.push('\n');
    });
    // Stopped as a user would (Ctrl-C): everything launch started goes with it.
    let stopped = launch.stop();
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("run.json")).unwrap()).unwrap();
    let autopilot_pid = record["processes"][0]["pid"].as_i64().unwrap_or(0) as i32;
    // SAFETY: signal 0 only asks whether the process exists.
    let left = autopilot_pid != 0 && unsafe { libc::kill(autopilot_pid, 0) == 0 };
    let truth = Truth::read(&truth_path);

    let mut rows = vec![Row::new(
        "launch: ready, then stopped",
        ready.starts_with("ready after") && stopped.is_some_and(|s| s.success()) && !left,
        format!(
            "{}; stopped by SIGINT: {}",
            ready.trim_end_matches(':'),
            match (stopped, left) {
                (_, true) => "the autopilot was left running".to_string(),
                (Some(s), false) => format!("{s}, nothing left"),
                (None, false) => "launch did not exit in 15 s".to_string(),
            }
        ),
    )];
    rows.push(Row::new(
        "boots, arms",
        flight.armed_s.is_some(),
        flight
            .armed_s
            .map(|t| format!("armed at {t:.1} s"))
            .unwrap_or_else(|| "never armed".into()),
    ));
    for stick in case.sticks {
        let mode = if case.offboard {
            "OFFBOARD"
        } else {
            case.manual_mode
        };
        rows.push(judge_stick(
            *stick,
            &flight,
            &truth,
            case.lateral_turns,
            mode,
        ));
    }
    if case.rov_modes {
        rows.extend(judge_rov_modes(&flight, &truth, case.level_deg));
    }
    if case.offboard {
        rows.push(judge_hold(&flight, &truth));
    }
    if case.dvl_hold {
        rows.extend(judge_dvl_hold(&flight, &truth));
    }
    if case.mission {
        rows.extend(judge_mission(&flight, &truth, case.scenario.is_some()));
    }
    if !flight.ok || rows.iter().any(|r| !r.pass) {
        eprintln!(
            "--- pilot ({} / {}):\n{text}{}",
            case.vehicle,
            case.frame,
            flight
                .texts
                .iter()
                .map(|(t, m)| format!("# {t:.1} s: {m}\n"))
                .collect::<String>()
        );
        let autopilot_log = match case.autopilot {
            Autopilot::Px4 { .. } => "run/px4/output.log",
            _ => "run/ardupilot/output.log",
        };
        for log in ["launch.log", "run/simulator.log", autopilot_log] {
            let s = std::fs::read_to_string(scratch.join(log)).unwrap_or_default();
            let tail: Vec<&str> = s.lines().rev().take(15).collect();
            eprintln!("--- {log} (last lines):");
            for l in tail.iter().rev() {
                eprintln!("{l}");
            }
        }
        eprintln!("(kept {})", scratch.display());
    } else {
        let _ = std::fs::remove_dir_all(&scratch);
    }
    rows
}

/// The motion of a stick phase, from 1 s after it starts (the vehicle answering) to its end,
/// in the heading it had at the start.
fn judge_stick(
    stick: Stick,
    flight: &Flight,
    truth: &Truth,
    lateral_turns: bool,
    mode: &str,
) -> Row {
    let name = match stick {
        Stick::Forward => "forward",
        Stick::TurnRight => "turn_right",
        Stick::Right => "right",
        Stick::Up => "up",
        Stick::Down => "down",
    };
    let label = format!("{mode}: {}", name.replace('_', " "));
    let Some((a, b)) = flight.phase(name) else {
        return Row::new(&label, false, "phase not flown".into());
    };
    let w = truth.window(a, b);
    if w.len() < 2 {
        return Row::new(&label, false, "no truth in the phase".into());
    }
    let (i, j) = (w[0], w[w.len() - 1]);
    let d = truth.position(j) - truth.position(i);
    // Ahead and to the right in the vehicle's own heading as it goes (a vehicle that also
    // yaws still moved the way its nose pointed).
    let (mut ahead, mut aside) = (0.0, 0.0);
    for k in w.windows(2) {
        let (a, b) = (k[0], k[1]);
        let step = truth.position(b) - truth.position(a);
        let psi = 0.5 * (truth.psi[a] + truth.psi[b]);
        ahead += step.x * psi.cos() + step.y * psi.sin();
        aside += -step.x * psi.sin() + step.y * psi.cos();
    }
    let psi = truth.psi[i];
    let turned = (truth.psi[j] - psi).to_degrees();
    let figures = format!(
        "{ahead:+.2} m ahead, {aside:+.2} m right, {:+.2} m down, {turned:+.1}° of yaw in {:.1} s",
        d.z,
        truth.t[j] - truth.t[i]
    );
    let pass = match stick {
        Stick::Forward => ahead > 1.0 && aside.abs() < 0.5 * ahead && turned.abs() < 20.0,
        Stick::TurnRight => turned > 20.0,
        Stick::Right => {
            aside > 1.0 && ahead.abs() < 0.5 * aside && (lateral_turns || turned.abs() < 20.0)
        }
        Stick::Up => d.z < -0.3,
        Stick::Down => d.z > 0.3,
    };
    Row::new(&label, pass, figures)
}

/// ALT_HOLD: the depth's range over 15 s (after a second to settle) within 0.25 m;
/// STABILIZE at full forward: roll and pitch within 3°; MANUAL at 30 % forward (which once
/// pitched the BlueROV2 to 66°): within 10°.
fn judge_rov_modes(flight: &Flight, truth: &Truth, level_deg: f64) -> Vec<Row> {
    let mut rows = Vec::new();
    let hold = flight
        .phases
        .iter()
        .find(|(n, _, _)| n == "mode=ALT_HOLD" || n == "mode=ALTCTL");
    match hold {
        Some((_, a, b)) => {
            let w = truth.window(a + 1.0, *b);
            let (lo, hi) = w
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
                    (lo.min(truth.z[i]), hi.max(truth.z[i]))
                });
            rows.push(Row::new(
                "depth hold",
                hi - lo <= 0.25,
                format!(
                    "depth {lo:.2}–{hi:.2} m ({:.3} m) over {:.0} s",
                    hi - lo,
                    b - a - 1.0
                ),
            ));
        }
        None => rows.push(Row::new("depth hold", false, "not flown".into())),
    }
    let stab = flight
        .phases
        .iter()
        .find(|(n, _, _)| n == "mode=STABILIZE" || n == "mode=STABILIZED");
    match stab {
        Some((_, a, b)) => {
            let w = truth.window(*a, *b);
            let (roll, pitch) = truth.max_tilt_deg(&w);
            let d = truth.position(w[w.len() - 1]) - truth.position(w[0]);
            rows.push(Row::new(
                "level at full forward",
                roll <= level_deg && pitch <= level_deg && d.xy().norm() > 2.0,
                format!(
                    "roll ≤ {roll:.2}°, pitch ≤ {pitch:.2}°, {:.1} m in {:.0} s",
                    d.xy().norm(),
                    b - a
                ),
            ));
        }
        None => rows.push(Row::new("level at full forward", false, "not flown".into())),
    }
    match flight.phase("mode=MANUAL") {
        Some((a, b)) => {
            let w = truth.window(a, b);
            let (roll, pitch) = truth.max_tilt_deg(&w);
            rows.push(Row::new(
                "MANUAL 30 % forward: level",
                roll <= 10.0 && pitch <= 10.0,
                format!("roll ≤ {roll:.2}°, pitch ≤ {pitch:.2}°"),
            ));
        }
        None => rows.push(Row::new(
            "MANUAL 30 % forward: level",
            false,
            "not flown".into(),
        )),
    }
    rows
}

/// OFFBOARD with level attitude, the heading it had and no thrust: heading within 2°, roll and
/// pitch within 3° for 15 s. (PX4 v1.16 has no depth loop for a UUV: the depth is reported.)
fn judge_hold(flight: &Flight, truth: &Truth) -> Row {
    let Some((a, b)) = flight.phase("hold") else {
        return Row::new("OFFBOARD: holds heading, level", false, "not flown".into());
    };
    let w = truth.window(a, b);
    let (i, j) = (w[0], w[w.len() - 1]);
    let turned = (truth.psi[j] - truth.psi[i]).to_degrees();
    let (roll, pitch) = truth.max_tilt_deg(&w);
    Row::new(
        "OFFBOARD: holds heading, level",
        turned.abs() <= 2.0 && roll <= 3.0 && pitch <= 3.0,
        format!(
            "heading {turned:+.2}°, roll ≤ {roll:.2}°, pitch ≤ {pitch:.2}° in {:.0} s; depth {:.2} → {:.2} m (no depth loop in PX4 v1.16)",
            b - a,
            truth.z[i],
            truth.z[j]
        ),
    )
}

/// POSHOLD under water on the DVL and acoustic fixes: from 5 s after the switch, for 60 s,
/// every position within 1 m of the window's mean in a 0.2 m/s current; the autopilot's GPS
/// was the side channel's (`GPS 1: detected MAV`: GPS_INPUT, SITL's own GPS unused), and the
/// ROV stayed deeper than the acoustic system's 1 m all the while, where the side channel
/// sends only acoustic fixes (no surface GPS).
fn judge_dvl_hold(flight: &Flight, truth: &Truth) -> Vec<Row> {
    let mav_gps = flight
        .texts
        .iter()
        .any(|(_, t)| t.contains("GPS 1: detected MAV"));
    let gps = Row::new(
        "GPS from GPS_INPUT only",
        mav_gps,
        if mav_gps {
            "GPS 1 is the MAVLink one".into()
        } else {
            "ArduSub never took GPS_INPUT".into()
        },
    );
    let Some((a, b)) = flight.phase("mode=POSHOLD") else {
        return vec![
            gps,
            Row::new("POSHOLD on DVL + acoustics", false, "not flown".into()),
        ];
    };
    let w = truth.window(a + 5.0, (a + 65.0).min(b));
    let n = w.len().max(1) as f64;
    let mean = w.iter().map(|&i| truth.position(i)).sum::<Vector3<f64>>() / n;
    let worst = w
        .iter()
        .map(|&i| (truth.position(i) - mean).xy().norm())
        .fold(0.0, f64::max);
    let (lo, hi) = w
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
            (lo.min(truth.z[i]), hi.max(truth.z[i]))
        });
    let span = w.last().map_or(0.0, |&j| truth.t[j] - truth.t[w[0]]);
    vec![
        gps,
        Row::new(
            "POSHOLD on DVL + acoustics",
            !w.is_empty() && span >= 59.0 && worst <= 1.0 && lo > 1.0,
            format!(
                "within {worst:.2} m of the mean for {span:.0} s in 0.2 m/s toward 090°, depth {lo:.2}–{hi:.2} m (acoustic fixes only below 1 m)"
            ),
        ),
    ]
}

/// The square from home: every waypoint reported reached by the autopilot (the last four
/// MISSION_ITEM_REACHED; ArduPilot also reports its home item 0) and passed within 5 m; the
/// track within 5 m of the route (the legs as a polyline, so a corner the autopilot cuts by
/// turning early is on it); and the heading within 10° rms of each leg's bearing over the
/// leg's straight part (5 m past the corner to 5 m before the next one, where autopilots turn).
fn judge_mission(flight: &Flight, truth: &Truth, in_sea: bool) -> Vec<Row> {
    let Some((a, b)) = flight.mission else {
        let seqs: Vec<u32> = flight.reached.iter().map(|r| r.0).collect();
        return vec![Row::new(
            "AUTO mission",
            false,
            format!("not finished (reached {seqs:?})"),
        )];
    };
    let n = SQUARE.len();
    if flight.reached.len() < n {
        return vec![Row::new(
            "AUTO mission",
            false,
            format!("{} waypoints reported", flight.reached.len()),
        )];
    }
    let w = truth.window(a, b + 5.0);
    let start = Vector3::new(truth.x[w[0]], truth.y[w[0]], 0.0);
    let mut corners = vec![start];
    corners.extend(SQUARE.iter().map(|(n, e)| Vector3::new(*n, *e, 0.0)));
    // (distance to the leg, distance along it) of a point, for each leg.
    let legs: Vec<(Vector3<f64>, Vector3<f64>, f64)> = corners
        .windows(2)
        .map(|c| {
            let len = (c[1] - c[0]).norm();
            (c[0], (c[1] - c[0]) / len, len)
        })
        .collect();
    let mut worst_track: f64 = 0.0;
    let mut closest = vec![f64::INFINITY; n];
    let mut heading = vec![(0.0, 0usize); n];
    for &i in &w {
        let p = Vector3::new(truth.x[i], truth.y[i], 0.0);
        for (k, c) in closest.iter_mut().enumerate() {
            *c = c.min((p - corners[k + 1]).norm());
        }
        let (k, off, along) = legs
            .iter()
            .enumerate()
            .map(|(k, (s, dir, len))| {
                let along = (p - s).dot(dir).clamp(0.0, *len);
                (k, (p - (s + dir * along)).norm(), along)
            })
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap();
        worst_track = worst_track.max(off);
        let (_, dir, len) = legs[k];
        if along > 5.0 && along < len - 5.0 {
            let err = marine_sitl::math::unwrap_angle(0.0, truth.psi[i] - dir.y.atan2(dir.x));
            heading[k].0 += err * err;
            heading[k].1 += 1;
        }
    }
    let rms: Vec<f64> = heading
        .iter()
        .map(|(s, c)| {
            if *c > 0 {
                (s / *c as f64).sqrt().to_degrees()
            } else {
                f64::NAN
            }
        })
        .collect();
    let worst_pass = closest.iter().cloned().fold(0.0, f64::max);
    let worst_rms = rms.iter().cloned().fold(0.0, f64::max);
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|c| format!("{c:.1}"))
            .collect::<Vec<_>>()
            .join("/")
    };
    if in_sea {
        // Waves and a crosswind: the autopilot crabs to hold its track and yaws with the
        // seas, so the heading is reported with the track, not judged against the leg.
        return vec![
            Row::new(
                "AUTO: waypoints reached",
                worst_pass <= 5.0,
                format!(
                    "4/4 reported, passed within {} m, {:.0} s",
                    fmt(&closest),
                    b - a
                ),
            ),
            Row::new(
                "AUTO: track within 8 m in a sea",
                worst_track <= 8.0,
                format!(
                    "worst {worst_track:.2} m off the route; heading rms per leg {}°",
                    fmt(&rms)
                ),
            ),
        ];
    }
    vec![
        Row::new(
            "AUTO: waypoints reached",
            worst_pass <= 5.0,
            format!(
                "4/4 reported, passed within {} m, {:.0} s",
                fmt(&closest),
                b - a
            ),
        ),
        Row::new(
            "AUTO: track within 5 m",
            worst_track <= 5.0,
            format!("worst {worst_track:.2} m off the route"),
        ),
        Row::new(
            "AUTO: heading within 10° rms",
            worst_rms <= 10.0,
            format!("rms per leg {}°", fmt(&rms)),
        ),
    ]
}

/// Runs a case, prints its table rows (`INTEROP|vehicle|frame|check|PASS/FAIL|figures`) and
/// fails if any check did.
fn matrix(case: Case, instance: u16) {
    let rows = run_case(&case, instance);
    for r in &rows {
        println!(
            "INTEROP|{}|{}|{}|{}|{}",
            case.vehicle,
            case.frame,
            r.check,
            if r.pass { "PASS" } else { "FAIL" },
            r.figures
        );
    }
    let failed: Vec<&str> = rows
        .iter()
        .filter(|r| !r.pass)
        .map(|r| r.check.as_str())
        .collect();
    assert!(
        failed.is_empty(),
        "{} / {}: {failed:?}",
        case.vehicle,
        case.frame
    );
}

use Stick::*;
const BOAT: &[Stick] = &[Forward, TurnRight];
const ROVER: &[Stick] = &[Forward, TurnRight];
const OMNI: &[Stick] = &[Forward, TurnRight, Right];
// Down before up: a buoyant ROV rises in the stabilised mode and may be at the surface.
const ROV: &[Stick] = &[Forward, TurnRight, Right, Down, Up];
const ROV_PX4: &[Stick] = &[Forward, TurnRight];

/// An ROV on ArduSub: the sticks in STABILIZE (MANUAL has no heading hold, and the
/// lateral stick yaws a vehicle whose thrusters are not quite symmetric fore and aft), then
/// ALT_HOLD, full forward in STABILIZE, 30 % forward in MANUAL.
fn ardusub_case(
    vehicle: &'static str,
    frame: &'static str,
    defaults: &'static [&'static str],
    level_deg: f64,
) -> Case {
    Case {
        vehicle,
        frame,
        autopilot: Autopilot::ArduSub,
        defaults,
        manual_mode: "STABILIZE",
        lateral_turns: false,
        level_deg,
        sticks: ROV,
        rov_modes: true,
        mission: false,
        start: None,
        offboard: false,
        dvl_hold: false,
        scenario: None,
    }
}

#[test]
fn ardusub_vectored_bluerov2() {
    // Wu's light surge damping lets it reach 1.4 m/s at half thrust; it pitches 3.9° speeding
    // up (the Heavy's 3° is the physics issue's target for the Heavy).
    matrix(
        ardusub_case("bluerov2.toml", "ArduSub vectored", &["sub.parm"], 5.0),
        41,
    );
}

#[test]
fn ardusub_poshold_on_dvl_and_acoustics_bluerov2() {
    matrix(
        Case {
            manual_mode: "MANUAL",
            sticks: &[],
            rov_modes: false,
            dvl_hold: true,
            ..ardusub_case("bluerov2.toml", "ArduSub DVL + UGPS", &["sub.parm"], 5.0)
        },
        51,
    );
}

#[test]
fn ardusub_vectored_6dof_bluerov2_heavy() {
    matrix(
        ardusub_case(
            "bluerov2_heavy.toml",
            "ArduSub vectored_6dof",
            &["sub.parm", "sub-6dof.parm"],
            3.0,
        ),
        42,
    );
}

fn rover_case(
    vehicle: &'static str,
    frame: &'static str,
    defaults: &'static [&'static str],
    sticks: &'static [Stick],
) -> Case {
    Case {
        vehicle,
        frame,
        autopilot: Autopilot::Rover,
        defaults,
        manual_mode: "MANUAL",
        lateral_turns: false,
        level_deg: 0.0,
        sticks,
        rov_modes: false,
        mission: true,
        start: None,
        offboard: false,
        dvl_hold: false,
        scenario: None,
    }
}

#[test]
fn rover_boat_skid_otter() {
    matrix(
        rover_case(
            "otter.toml",
            "Rover boat, skid steering",
            &["rover.parm", "rover-skid.parm"],
            BOAT,
        ),
        43,
    );
}

#[test]
fn rover_boat_skid_otter_in_sea_state_3() {
    // The square in scenarios/sea_state_3_boats.toml: waves of Hs 0.9 m and a 6 m/s wind, both
    // from the north-east, a 0.15 m/s current.
    matrix(
        Case {
            scenario: Some("sea_state_3_boats.toml"),
            // No stick checks: the wind sets the boat sideways as it goes.
            ..rover_case(
                "otter.toml",
                "Rover boat, skid steering, sea state 3",
                &["rover.parm", "rover-skid.parm"],
                &[],
            )
        },
        52,
    );
}

#[test]
fn rover_boat_skid_asv_twin() {
    matrix(
        rover_case(
            "asv_twin.toml",
            "Rover boat, skid steering",
            &["rover.parm", "rover-skid.parm"],
            BOAT,
        ),
        44,
    );
}

#[test]
fn rover_boat_steering_asv_rudder() {
    matrix(
        rover_case(
            "asv_rudder.toml",
            "Rover boat, steering + throttle",
            &["rover.parm"],
            BOAT,
        ),
        45,
    );
}

#[test]
fn rover_skid_rover_skid() {
    matrix(
        rover_case(
            "rover_skid.toml",
            "Rover skid steering",
            &["rover.parm", "rover-skid.parm"],
            ROVER,
        ),
        46,
    );
}

#[test]
fn rover_ackermann() {
    matrix(
        rover_case(
            "rover_ackermann.toml",
            "Rover steering + throttle",
            &["rover.parm"],
            ROVER,
        ),
        47,
    );
}

#[test]
fn rover_omni3() {
    // ArduPilot's omni3 factors (lateral −1, 1, 1 against throttle 1, 0, 1 and steering −1,
    // −1, 1) are not a pure sideways motion for any three equal Swedish wheels: they are 4/3
    // of one plus 1/3 of the steering pattern, so in MANUAL (no yaw control; only MANUAL
    // takes the lateral stick) the robot moves right in its own frame and also spins
    // (105°/s measured at 60 % stick). The lateral check lets it turn.
    let mut case = rover_case(
        "rover_omni3.toml",
        "Rover omni3 (FRAME_TYPE 1)",
        &["rover.parm"],
        OMNI,
    );
    case.lateral_turns = true;
    matrix(case, 48);
}

#[test]
fn rover_omnix_mecanum() {
    matrix(
        rover_case(
            "rover_mecanum.toml",
            "Rover omniX (FRAME_TYPE 2)",
            &["rover.parm"],
            OMNI,
        ),
        49,
    );
}

#[test]
fn rover_steering_pseudo_omni() {
    matrix(
        rover_case(
            "rover_pseudo_omni.toml",
            "Rover steering + throttle",
            &["rover.parm"],
            ROVER,
        ),
        50,
    );
}

fn px4_case(
    vehicle: &'static str,
    frame: &'static str,
    airframe: u32,
    sticks: &'static [Stick],
) -> Case {
    Case {
        autopilot: Autopilot::Px4 { airframe },
        ..rover_case(vehicle, frame, &[], sticks)
    }
}

#[test]
fn px4_boat_1070_otter() {
    matrix(px4_case("otter.toml", "PX4 1070 boat", 1070, BOAT), 11);
}

#[test]
fn px4_boat_1070_asv_twin() {
    matrix(px4_case("asv_twin.toml", "PX4 1070 boat", 1070, BOAT), 12);
}

#[test]
fn px4_rover_1060_ackermann() {
    matrix(
        px4_case("rover_ackermann.toml", "PX4 1060 rover", 1060, ROVER),
        13,
    );
}

#[test]
fn px4_rover_1061_skid() {
    matrix(
        px4_case(
            "rover_skid.toml",
            "PX4 1061 differential rover",
            1061,
            ROVER,
        ),
        14,
    );
}

#[test]
fn px4_rover_1060_asv_rudder() {
    matrix(
        px4_case(
            "asv_rudder.toml",
            "PX4 1060 (steering + throttle)",
            1060,
            BOAT,
        ),
        15,
    );
}

#[test]
fn px4_rover_1060_pseudo_omni() {
    matrix(
        px4_case("rover_pseudo_omni.toml", "PX4 1060 rover", 1060, ROVER),
        16,
    );
}

#[test]
fn px4_uuv_1022_bluerov2_heavy() {
    // PX4 v1.16's UUV stack runs uuv_att_control alone, and commander treats a submarine as
    // a rotary-wing vehicle, so every manual mode has its rate loop on: uuv_att_control's
    // stick pass-through (manual without rates) and its attitude controller (rates without
    // manual) are both skipped, and MANUAL, STABILIZED, ALTCTL and POSCTL drive nothing.
    // OFFBOARD with attitude and body-thrust setpoints does: forward, turn, and a heading and
    // attitude hold, from 5 m (nothing in PX4 v1.16 controls a UUV's depth).
    let mut case = px4_case(
        "bluerov2_heavy.toml",
        "PX4 1022 BlueROV2 Heavy",
        1022,
        ROV_PX4,
    );
    case.mission = false;
    case.start = Some("0,0,5");
    case.offboard = true;
    matrix(case, 17);
}

/// ArduSub with signing set up by `launch --signing-key` (SETUP_SIGNING), navigating on the
/// side channel (`--dvl`, the ROV started at 9 m where the acoustic fixes are): (a) every
/// endpoint signed with the key, ArduSub takes the side channel's signed GPS_INPUT (a 3D fix
/// from `GPS 1: detected MAV`) and VISION_POSITION_DELTA (its EKF fuses odometry); (b) the
/// same but the side channel unsigned (a scenario's `[signing.side_channel] unsigned =
/// true`): ArduSub drops all of it, no fix, no odometry, its EKF without a horizontal
/// position. Read on its SERIAL0, which ArduPilot keeps open to unsigned ground stations.
#[test]
fn ardusub_takes_the_signed_side_channel_and_ignores_it_unsigned() {
    if ardupilot_dir().is_none() {
        eprintln!("skipped the signed side channel: set ARDUPILOT_DIR to an ArduPilot tree built for SITL");
        return;
    }
    if !pymavlink_available("the signed side channel") {
        return;
    }
    let signed = signed_side_channel_run(33, false);
    let unsigned = signed_side_channel_run(34, true);
    let flags = |r: &serde_json::Value| r["ekf_flags"].as_u64().unwrap_or(0);
    let texts = |r: &serde_json::Value| r["texts"].to_string();
    // EKF_STATUS_REPORT: 16 = EKF_POS_HORIZ_ABS (an absolute horizontal position).
    println!(
        "INTEROP|signing|ArduSub|signed side channel|{}|best GPS fix {} ({} 3D fixes), EKF flags {:#x}, odometry fused: {}; the simulator refused {}",
        if signed.0["best_fix"].as_u64() >= Some(3) { "PASS" } else { "FAIL" },
        signed.0["best_fix"], signed.0["fixes_3d"], flags(&signed.0),
        signed.1.contains("fusing odometry"), signed.2
    );
    println!(
        "INTEROP|signing|ArduSub|unsigned side channel|{}|best GPS fix {} ({} 3D fixes), EKF flags {:#x}, odometry fused: {}",
        if unsigned.0["best_fix"].as_u64() < Some(3) { "PASS" } else { "FAIL" },
        unsigned.0["best_fix"], unsigned.0["fixes_3d"], flags(&unsigned.0),
        unsigned.1.contains("fusing odometry")
    );
    assert!(
        signed.0["best_fix"].as_u64() >= Some(3),
        "signed: {}",
        signed.0
    );
    assert!(flags(&signed.0) & 16 != 0, "signed: {}", signed.0);
    assert!(signed.1.contains("fusing odometry"), "signed: {}", signed.1);
    assert!(
        texts(&signed.0).contains("GPS 1: detected MAV")
            || signed.1.contains("GPS 1: detected MAV")
    );
    assert!(
        unsigned.0["best_fix"].as_u64() < Some(3),
        "unsigned: {}",
        unsigned.0
    );
    assert_eq!(flags(&unsigned.0) & 16, 0, "unsigned: {}", unsigned.0);
    assert!(
        !unsigned.1.contains("fusing odometry"),
        "unsigned: {}",
        unsigned.1
    );
    // (`GPS 1: detected MAV` may still be there: ArduSub takes what comes in the second
    // before launch gives it the key. Then nothing: no fix, no odometry, and its pre-arm
    // checks say so: `PreArm: VisOdom: not healthy`, `Rangefinder 1: No Data`.)
    assert!(
        unsigned.1.contains("VisOdom: not healthy"),
        "unsigned: {}",
        unsigned.1
    );
}

/// One launch of the BlueROV2 on the side channel with a key; the side channel unsigned if
/// asked. Returns what a ground station read for 20 s from 30 s after the start, ArduSub's
/// STATUSTEXTs (launch's statustext.log), and the simulator's last word on its refusals.
fn signed_side_channel_run(
    instance: u16,
    side_channel_unsigned: bool,
) -> (serde_json::Value, String, String) {
    use std::os::unix::fs::PermissionsExt;
    let scratch = std::env::temp_dir().join(format!(
        "marine-sitl-interop-signing-{}-{instance}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    let key = scratch.join("sim.key");
    std::fs::write(&key, [0x6b; 32]).unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let scenario = scratch.join("signing.toml");
    std::fs::write(
        &scenario,
        if side_channel_unsigned {
            "[signing.side_channel]\nunsigned = true\n"
        } else {
            "description = \"every endpoint signed with --signing-key\"\n"
        },
    )
    .unwrap();
    let run_dir = scratch.join("run");
    let mut launch = Launched(
        Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args(["launch", "bluerov2", "--dvl", "--start=0,0,9", "--instance"])
            .arg(instance.to_string())
            .arg("--run-dir")
            .arg(&run_dir)
            .arg("--signing-key")
            .arg(&key)
            .arg("--scenario")
            .arg(&scenario)
            .args(["--exit-after", "120"])
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(scratch.join("launch.log")).unwrap())
            .spawn()
            .unwrap(),
    );
    // Not waited for its readiness: without a position ArduSub never passes its pre-arm
    // checks. Its EKF has had 30 s (it is ready after about 24 s when it navigates).
    let mut stdout = launch.0.stdout.take().unwrap();
    std::thread::spawn(move || std::io::copy(&mut stdout, &mut std::io::sink()));
    std::thread::sleep(Duration::from_secs(30));
    let out = Command::new("python3")
        .arg(repo().join("tests/scripts/nav_probe.py"))
        .args([
            format!("tcp:127.0.0.1:{}", 5760 + 10 * instance),
            "20".into(),
        ])
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    let stopped = launch.stop();
    assert!(
        stopped.is_some_and(|s| s.success()),
        "launch did not stop cleanly"
    );
    let texts =
        std::fs::read_to_string(run_dir.join("ardupilot/statustext.log")).unwrap_or_default();
    let events = std::fs::read_to_string(run_dir.join("simulator.log")).unwrap_or_default();
    let refused = events
        .lines()
        .rfind(|l| l.starts_with("side channel: refused"))
        .unwrap_or("side channel: (unsigned: nothing checked)")
        .to_string();
    let record = std::fs::read_to_string(run_dir.join("run.json")).unwrap();
    assert!(record.contains("SETUP_SIGNING"), "{record}");
    assert!(!record.contains("6b6b6b6b"), "the key is in run.json");
    let _ = std::fs::remove_dir_all(&scratch);
    (report, texts, refused)
}

/// The pages whose autopilot commands run: all, or those whose path contains
/// `MARINE_SITL_DOCS_PAGE` (to run again only the page being worked on).
fn docs_pages() -> impl Iterator<Item = &'static &'static str> {
    let only = std::env::var("MARINE_SITL_DOCS_PAGE").ok();
    docs_runner::PAGES
        .iter()
        .filter(move |p| only.as_deref().is_none_or(|o| p.contains(o)))
}

/// The commands of README.md and docs/ that need ArduPilot (`sh ardupilot` blocks: launch,
/// setup, ArduPilot by hand, the pilot), run as the page shows them: the docs cannot drift from
/// what the real autopilot does.
#[test]
fn docs_commands_that_need_ardupilot() {
    if ardupilot_dir().is_none() {
        eprintln!("skipped the docs' ArduPilot commands: set ARDUPILOT_DIR to an ArduPilot tree built for SITL");
        return;
    }
    let ran: usize = docs_pages()
        .map(|p| docs_runner::run_page(p, docs_runner::Needs::ArduPilot))
        .sum();
    println!("INTEROP|docs|ArduPilot|the pages' commands|PASS|{ran} blocks ran as written");
}

/// The same for PX4 (`sh px4` blocks).
#[test]
fn docs_commands_that_need_px4() {
    if px4_dir().is_none() {
        eprintln!("skipped the docs' PX4 commands: set PX4_BUILD_DIR to …/build/px4_sitl_default");
        return;
    }
    let ran: usize = docs_pages()
        .map(|p| docs_runner::run_page(p, docs_runner::Needs::Px4))
        .sum();
    println!("INTEROP|docs|PX4|the pages' commands|PASS|{ran} blocks ran as written");
}
