//! The fleet's rows of the interop matrix: worlds of several real autopilots started by
//! `launch --world`, each vehicle flown by its own pilot at once, judged on each vehicle's
//! truth log, the world's contacts and its record of the clock (world.json).
//!
//! (1) an Otter under Rover holding LOITER while a BlueROV2 under ArduSub, positioned by the
//! Otter's acoustic array and its own DVL, holds POSHOLD 5 m down in 0.2 m/s of current; (2) two
//! Otters under Rover on crossing AUTO routes that meet; (3) an ArduSub and a PX4 boat on one
//! clock. Instances 53–58 (PX4 18), their own ports.

use super::*;
use std::io::BufRead;

/// `launch --world` of a world file written for the case, and its run directory.
struct WorldRun {
    launch: Launched,
    scratch: PathBuf,
    run_dir: PathBuf,
    ready: Vec<String>,
}

impl WorldRun {
    /// Starts the world and waits until `vehicles` of its autopilots are ready.
    fn start(name: &str, world: &str, vehicles: usize, speedup: &str) -> WorldRun {
        let scratch = std::env::temp_dir().join(format!(
            "marine-sitl-interop-fleet-{name}-{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&scratch);
        std::fs::create_dir_all(&scratch).unwrap();
        let file = scratch.join(format!("{name}.toml"));
        std::fs::write(&file, world).unwrap();
        let run_dir = scratch.join("run");
        let mut launch = Launched(
            Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
                .arg("launch")
                .arg("--world")
                .arg(&file)
                .args(["--speedup", speedup, "--ready-timeout", "180"])
                .arg("--run-dir")
                .arg(&run_dir)
                .stdout(Stdio::piped())
                .stderr(std::fs::File::create(scratch.join("launch.log")).unwrap())
                .spawn()
                .unwrap(),
        );
        let stdout = launch.0.stdout.take().unwrap();
        let mut lines = std::io::BufReader::new(stdout).lines();
        let mut ready = Vec::new();
        while ready.len() < vehicles {
            match lines.next() {
                Some(Ok(l)) if l.starts_with("ready after") => ready.push(l),
                Some(Ok(_)) => {}
                _ => break,
            }
        }
        std::thread::spawn(move || lines.for_each(drop));
        if ready.len() < vehicles {
            let log = std::fs::read_to_string(scratch.join("launch.log")).unwrap_or_default();
            panic!(
                "{name}: only {} of {vehicles} vehicles were ready:\n{log}",
                ready.len()
            );
        }
        WorldRun {
            launch,
            scratch,
            run_dir,
            ready,
        }
    }

    /// Stops it as a user would (SIGINT); whether it stopped cleanly with no autopilot left.
    fn stop(&mut self) -> (bool, String) {
        let status = self.launch.stop();
        let mut left = Vec::new();
        for entry in std::fs::read_dir(&self.run_dir).unwrap().flatten() {
            let record = entry.path().join("run.json");
            let Ok(text) = std::fs::read_to_string(&record) else {
                continue;
            };
            let r: serde_json::Value = serde_json::from_str(&text).unwrap();
            for p in r["processes"].as_array().into_iter().flatten() {
                let pid = p["pid"].as_i64().unwrap_or(0) as i32;
                // SAFETY: signal 0 only asks whether the process exists.
                if pid != 0 && unsafe { libc::kill(pid, 0) == 0 } {
                    left.push(format!("{} (pid {pid})", p["name"]));
                }
            }
        }
        let ok = status.is_some_and(|s| s.success()) && left.is_empty();
        let text = match (status, left.is_empty()) {
            (_, false) => format!("left running: {}", left.join(", ")),
            (Some(s), true) => format!("stopped by SIGINT: {s}, nothing left"),
            (None, true) => "launch did not exit in 15 s".into(),
        };
        (ok, text)
    }

    fn truth(&self, vehicle: &str) -> Truth {
        Truth::read(&self.run_dir.join(vehicle).join("truth.csv"))
    }

    fn world_record(&self) -> serde_json::Value {
        let text = std::fs::read_to_string(self.run_dir.join("world.json")).unwrap_or_default();
        serde_json::from_str(&text).unwrap_or_default()
    }

    /// The clock's row: the largest lead of one vehicle over the slowest, within a frame.
    fn clock_row(&self) -> Row {
        let clock = &self.world_record()["clock"];
        let lead = clock["max_lead_ms"].as_f64().unwrap_or(f64::NAN);
        let over = clock["max_lead_over_own_frame_ms"]
            .as_f64()
            .unwrap_or(f64::NAN);
        Row::new(
            "one clock: lead ≤ one frame",
            over <= 0.0,
            format!(
                "largest lead {lead:.3} ms ({over:+.3} ms over the leader's own frame) over {} steps together",
                clock["steps_together"]
            ),
        )
    }

    /// Keeps the scratch for a look when a row failed (or with MARINE_SITL_KEEP set), else
    /// removes it.
    fn finish(self, rows: &[Row]) {
        if rows.iter().all(|r| r.pass) && std::env::var_os("MARINE_SITL_KEEP").is_none() {
            let _ = std::fs::remove_dir_all(&self.scratch);
        } else {
            let log = std::fs::read_to_string(self.scratch.join("launch.log")).unwrap_or_default();
            let tail: Vec<&str> = log.lines().rev().take(30).collect();
            eprintln!("--- launch.log (last lines):");
            for l in tail.iter().rev() {
                eprintln!("{l}");
            }
            eprintln!("(kept {})", self.scratch.display());
        }
    }
}

fn report(world: &str, frame: &str, rows: &[Row]) {
    for r in rows {
        println!(
            "INTEROP|{world}|{frame}|{}|{}|{}",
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
    assert!(failed.is_empty(), "{world}: {failed:?}");
}

fn fly(opts: pilot::Options) -> std::thread::JoinHandle<(Flight, String)> {
    std::thread::spawn(move || {
        let mut text = String::new();
        let flight = pilot::fly(&opts, &mut |line| {
            text.push_str(line);
            text.push('\n');
        });
        (flight, text)
    })
}

fn phases(list: &[&str]) -> Vec<Phase> {
    list.iter().map(|p| Phase::parse(p).unwrap()).collect()
}

/// The home every vehicle of a world of Otters is told (the Otter's file's).
fn otter_home() -> GeoPoint {
    marine_sitl::config::load_vehicle(&repo().join("params/vehicles/otter.toml"))
        .unwrap()
        .home
}

fn options(flavour: Flavour, connect: String, mode: &str) -> pilot::Options {
    pilot::Options {
        flavour,
        connect,
        mode: mode.into(),
        phases: Vec::new(),
        mission: None,
        mission_first: false,
        mission_at_s: None,
        mission_timeout_s: 300.0,
        offboard: false,
        timeout: Duration::from_secs(300),
    }
}

/// Every position of the window within `limit` of the window's mean: the worst distance.
fn held(truth: &Truth, from: f64, to: f64) -> (f64, f64, f64, f64) {
    let w = truth.window(from, to);
    let n = w.len().max(1) as f64;
    let mean = w.iter().map(|&i| truth.position(i)).sum::<Vector3<f64>>() / n;
    let worst = w
        .iter()
        .map(|&i| (truth.position(i) - mean).xy().norm())
        .fold(0.0, f64::max);
    let span = w.last().map_or(0.0, |&j| truth.t[j] - truth.t[w[0]]);
    let depth = w.iter().map(|&i| truth.z[i]).fold(f64::INFINITY, f64::min);
    (worst, span, depth, mean.y)
}

#[test]
fn fleet_otter_loiters_over_a_bluerov2_its_array_positions() {
    if ardupilot_dir().is_none() {
        eprintln!(
            "skipped the survey fleet: set ARDUPILOT_DIR to an ArduPilot tree built for SITL"
        );
        return;
    }
    let world = r#"
name = "survey"
scenario = "survey_current"
seafloor_depth_m = 20.0

[[vehicle]]
name = "ship"
file = "otter"
start = "0,0,0,0"
link = "ardupilot:53"

[[vehicle]]
name = "rov"
file = "bluerov2"
start = "0,8,0,90"
link = "ardupilot:54"
dvl = true
acoustic_topside = { vehicle = "ship", lever_arm_m = [0.0, 0.0, 1.0] }
"#;
    let mut run = WorldRun::start("survey", world, 2, "5");
    let mut ship = options(Flavour::Rover, "tcp:127.0.0.1:6290".into(), "MANUAL");
    ship.phases = phases(&["mode=LOITER:155:0,0,0,0"]);
    let mut rov = options(Flavour::ArduSub, "tcp:127.0.0.1:6300".into(), "MANUAL");
    // Down to 4–5 m (the fixes start at 1 m), depth held while the EKF takes the acoustic
    // fixes as its GPS, then the position hold that is judged from 10 s after the switch:
    // drifting at the current's 0.2 m/s in ALT_HOLD, ArduSub brakes, overshoots by 0.3–0.5 m
    // and comes back over the first seconds of POSHOLD.
    rov.phases = phases(&[
        "descend:8:0,0,-0.6,0",
        "mode=ALT_HOLD:15:0,0,0,0",
        "mode=POSHOLD:85:0,0,0,0",
    ]);
    let (ship, rov) = (fly(ship), fly(rov));
    let (rov_flight, rov_text) = rov.join().unwrap();
    let (ship_flight, ship_text) = ship.join().unwrap();
    let (stopped, stop_text) = run.stop();
    let (ship_truth, rov_truth) = (run.truth("ship"), run.truth("rov"));
    let mut rows = vec![Row::new(
        "launch --world: ready, then stopped",
        stopped,
        format!("{}; {stop_text}", run.ready.join("; ")),
    )];
    rows.push(match ship_flight.phase("mode=LOITER") {
        Some((a, b)) => {
            let (worst, span, _, _) = held(&ship_truth, a + 20.0, b);
            Row::new(
                "ship: LOITER holds station",
                worst <= 3.0 && span >= 100.0,
                format!("within {worst:.2} m of its mean for {span:.0} s in 0.2 m/s toward 090°"),
            )
        }
        None => Row::new(
            "ship: LOITER holds station",
            false,
            format!("not flown: {ship_text}"),
        ),
    });
    let mav_gps = rov_flight
        .texts
        .iter()
        .any(|(_, t)| t.contains("GPS 1: detected MAV"));
    rows.push(Row::new(
        "rov: GPS from the ship's array",
        mav_gps,
        if mav_gps {
            "GPS 1 is the MAVLink one (GPS_INPUT)".into()
        } else {
            "ArduSub never took GPS_INPUT".into()
        },
    ));
    rows.push(match rov_flight.phase("mode=POSHOLD") {
        Some((a, b)) => {
            let (worst, span, depth, _) = held(&rov_truth, a + 10.0, (a + 70.0).min(b));
            Row::new(
                "rov: POSHOLD 60 s within 1 m",
                worst <= 1.0 && span >= 59.0 && depth > 1.0,
                format!("within {worst:.2} m of its mean for {span:.0} s from 10 s after the switch, at least {depth:.2} m down, on DVL + the ship's fixes"),
            )
        }
        None => Row::new("rov: POSHOLD 60 s within 1 m", false, format!("not flown: {rov_text}")),
    });
    rows.push(run.clock_row());
    report(
        "survey: otter + bluerov2",
        "Rover LOITER + ArduSub DVL/UGPS",
        &rows,
    );
    run.finish(&rows);
}

#[test]
fn fleet_two_rover_boats_on_crossing_routes_meet() {
    if ardupilot_dir().is_none() {
        eprintln!(
            "skipped the crossing boats: set ARDUPILOT_DIR to an ArduPilot tree built for SITL"
        );
        return;
    }
    let world = r#"
name = "crossing"

[[vehicle]]
name = "east"
file = "otter"
start = "0,0,0,90"
link = "ardupilot:55"

[[vehicle]]
name = "north"
file = "otter"
start = "-30,30,0,0"
link = "ardupilot:56"
"#;
    let mut run = WorldRun::start("crossing", world, 2, "5");
    let frame = LocalFrame::new(otter_home());
    let route = |points: &[(f64, f64)]| -> Vec<Waypoint> {
        points
            .iter()
            .map(|(n, e)| {
                let p = frame.ned_to_geo(&Vector3::new(*n, *e, 0.0));
                Waypoint {
                    lat_deg: p.lat_deg,
                    lon_deg: p.lon_deg,
                }
            })
            .collect()
    };
    // The same distance (30 m) to the crossing at (0, 30), started at the same autopilot
    // time: at one speed they are there together.
    let boat = |port: u16, points: &[(f64, f64)]| {
        let mut o = options(Flavour::Rover, format!("tcp:127.0.0.1:{port}"), "MANUAL");
        o.mission = Some(route(points));
        o.mission_first = true;
        o.mission_at_s = Some(45.0);
        fly(o)
    };
    let east = boat(6310, &[(0.0, 30.0), (0.0, 80.0)]);
    let north = boat(6320, &[(0.0, 30.0), (50.0, 30.0)]);
    let (east_flight, _) = east.join().unwrap();
    let (north_flight, _) = north.join().unwrap();
    let (stopped, stop_text) = run.stop();
    let contacts = std::fs::read_to_string(run.run_dir.join("contacts.csv")).unwrap_or_default();
    let met: Vec<&str> = contacts.lines().filter(|l| l.contains(",start,")).collect();
    let parted = contacts.lines().filter(|l| l.contains(",end,")).count();
    let mut rows = vec![Row::new(
        "launch --world: ready, then stopped",
        stopped,
        format!("{}; {stop_text}", run.ready.join("; ")),
    )];
    for (name, f) in [("east", &east_flight), ("north", &north_flight)] {
        rows.push(Row::new(
            &format!("{name}: AUTO route flown"),
            f.mission.is_some() && f.ok,
            format!(
                "reached {:?}",
                f.reached
                    .iter()
                    .map(|(s, t)| format!("{s}@{t:.1}s"))
                    .collect::<Vec<_>>()
            ),
        ));
    }
    rows.push(Row::new(
        "they meet: a contact",
        !met.is_empty() && parted >= 1,
        format!(
            "{} met, {parted} parted; first: {}",
            met.len(),
            met.first().unwrap_or(&"none")
        ),
    ));
    rows.push(run.clock_row());
    report("crossing: two otters", "Rover ×2 AUTO", &rows);
    run.finish(&rows);
}

#[test]
fn fleet_ardusub_and_a_px4_boat_share_one_clock() {
    if ardupilot_dir().is_none() || px4_dir().is_none() {
        eprintln!("skipped ArduSub with PX4: set ARDUPILOT_DIR and PX4_BUILD_DIR");
        return;
    }
    let world = r#"
name = "mixed"

[[vehicle]]
name = "rov"
file = "bluerov2"
start = "0,0,0,0"
link = "ardupilot:57"

[[vehicle]]
name = "boat"
file = "otter"
start = "0,20,0,0"
link = "px4:18"
params = ["COM_RC_LOSS_T=2"]
"#;
    let mut run = WorldRun::start("mixed", world, 2, "2");
    // Both driven at once: the ROV down and forward, the boat ahead.
    let mut rov = options(Flavour::ArduSub, "tcp:127.0.0.1:6330".into(), "MANUAL");
    rov.phases = phases(&["descend:8:0,0,-0.6,0", "forward:10:0.5,0,0,0"]);
    let mut boat = options(
        Flavour::Px4 { uuv: false },
        "udpout:127.0.0.1:18588".into(),
        "MANUAL",
    );
    boat.phases = phases(&["forward:15:0.5,0,0,0"]);
    let (rov, boat) = (fly(rov), fly(boat));
    let (rov_flight, _) = rov.join().unwrap();
    let (boat_flight, _) = boat.join().unwrap();
    let (stopped, stop_text) = run.stop();
    let (rov_truth, boat_truth) = (run.truth("rov"), run.truth("boat"));
    let moved = |t: &Truth| {
        let n = t.t.len();
        if n < 2 {
            return 0.0;
        }
        (t.position(n - 1) - t.position(0)).xy().norm()
    };
    let mut rows = vec![Row::new(
        "launch --world: ready, then stopped",
        stopped,
        format!("{}; {stop_text}", run.ready.join("; ")),
    )];
    rows.push(Row::new(
        "both flown at once",
        rov_flight.ok && boat_flight.ok && moved(&rov_truth) > 1.0 && moved(&boat_truth) > 1.0,
        format!(
            "rov moved {:.1} m, boat {:.1} m",
            moved(&rov_truth),
            moved(&boat_truth)
        ),
    ));
    rows.push(run.clock_row());
    report("mixed: bluerov2 + otter", "ArduSub + PX4 1070", &rows);
    run.finish(&rows);
}
