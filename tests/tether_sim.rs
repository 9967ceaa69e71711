//! The tether on a vehicle in the simulation: the BlueROV2 on 50 m of Fathom tether from a
//! dock. A file whose tether cannot work is refused with the reason; the line starts at rest
//! and so does the vehicle's pull; driven away from the dock the ROV stops where the tether is
//! taut; the coupling of the line's sub-steps to the vehicle's step converges (a 1 ms and a
//! 10 ms vehicle step against 0.1 ms); a current pushes the tethered ROV downstream; a reset
//! puts the line back; the winch pays out and hauls in.

mod common;
use common::counting::{allocations, Counting};
use common::*;
use marine_sitl::config::{build_vehicle, parse_vehicle_str};
use marine_sitl::sea::waves::{SeawaySpec, Spectrum};
use marine_sitl::sea::{CurrentProfile, CurrentSpec, SeaSpec};
use marine_sitl::tether_run::WinchWindow;
use marine_sitl::Simulation;

/// The step loop must make no allocation: counted.
#[global_allocator]
static GLOBAL: Counting = Counting;

/// The Fathom tether (docs.bluerobotics.com/fathom-r2: 7.6 mm, 0.043 kg/m; EA estimated from
/// its 350 lbf breaking load at 3 % strain) from a dock at the surface 20 m south of home.
const FATHOM: &str = r#"
[tether]
length_m = 50.0
segments = 20
diameter_m = 0.0076
mass_kg_per_m = 0.043
axial_stiffness_n = 5.2e4
cd_normal = 1.2
cd_tangential = 0.008
attachment_m = [-0.2, 0.0, -0.1]
top_ned_m = [-20.0, 0.0, 0.0]
"#;

fn bluerov2_text() -> String {
    let mut text = std::fs::read_to_string(repo().join("params/vehicles/bluerov2.toml")).unwrap();
    // 30 m of water, so that 50 m of tether can hang clear of the bottom.
    text = text.replace("seafloor_depth_m = 10.0", "seafloor_depth_m = 30.0");
    text
}

fn tethered(extra: &str) -> marine_sitl::Vehicle {
    let mut v = vehicle_from_str(&format!("{}{FATHOM}{extra}", bluerov2_text()));
    v.place(&marine_sitl::start::Start {
        north: 0.0,
        east: 0.0,
        down: 5.0,
        yaw_deg: Some(0.0),
    })
    .unwrap();
    v
}

/// Full forward on the horizontal thrusters (ArduSub's vectored mixing: motors 1, 2 back,
/// 3, 4 ahead) at `fraction`.
fn forward(sim: &mut Simulation, fraction: f64) {
    for (i, c) in [-1.0, -1.0, 1.0, 1.0, 0.0, 0.0].iter().enumerate() {
        sim.set_command(i, c * fraction);
    }
}

fn distance_from_dock(sim: &Simulation) -> f64 {
    let t = sim.tether().unwrap();
    (t.nodes()[t.nodes().len() - 1] - t.tether().top).norm()
}

#[test]
fn driven_away_from_the_dock_the_rov_stops_where_the_tether_is_taut() {
    let mut sim = Simulation::new(tethered(""), 1000);
    let start = sim.state.body.position_ned;
    forward(&mut sim, 0.6);
    let mut farthest: f64 = 0.0;
    let mut most_tension: f64 = 0.0;
    for k in 0..120 {
        sim.advance(1_000_000);
        assert!(sim.blow_up().is_none(), "{:?}", sim.blow_up());
        let t = sim.tether().unwrap();
        farthest = farthest.max(distance_from_dock(&sim));
        most_tension = most_tension.max(t.end_force().norm());
        if k % 10 == 9 {
            println!(
                "t {:>4} s: {:6.2} m from the dock, north {:6.2} m, depth {:5.2} m, pull {:7.2} N, {} sub-steps",
                k + 1,
                distance_from_dock(&sim),
                sim.state.body.position_ned.x,
                sim.state.body.position_ned.z,
                t.end_force().norm(),
                t.substeps()
            );
        }
    }
    let t = sim.tether().unwrap();
    let stretch = most_tension / 5.2e4 * 50.0;
    println!("farthest {farthest:.3} m, most pull {most_tension:.1} N (stretch {stretch:.3} m)");
    assert!(sim.state.body.position_ned.x > start.x + 20.0);
    assert!(farthest < 50.0 + 1.5 * stretch, "{farthest} m");
    assert!(farthest > 49.0, "it never got taut: {farthest} m");
    assert!(t.tensions().iter().all(|x| *x >= 0.0));
}

/// The ROV's track and the tether's pull every 0.1 s over 20 s driven away at 60 %, at a
/// vehicle step of `dt_us`.
fn track(dt_us: u64) -> Vec<(nalgebra::Vector3<f64>, f64)> {
    let mut sim = Simulation::new(tethered(""), dt_us);
    forward(&mut sim, 0.6);
    (0..200)
        .map(|_| {
            sim.advance(100_000);
            (
                sim.state.body.position_ned,
                sim.tether().unwrap().end_force().norm(),
            )
        })
        .collect()
}

#[test]
fn the_coupling_converges_as_the_vehicle_step_shrinks() {
    // Driven until taut and a snatch of ~200 N: the track and the pull at a 1 ms and a 10 ms
    // vehicle step against 0.2 ms.
    let reference = track(200);
    for dt in [1000, 10_000] {
        let t = track(dt);
        let (mut dp, mut df, mut fmax): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for (a, b) in t.iter().zip(&reference) {
            dp = dp.max((a.0 - b.0).norm());
            df = df.max((a.1 - b.1).abs());
            fmax = fmax.max(b.1);
        }
        println!(
            "vehicle step {} ms: track {dp:.2e} m off, pull {df:.3} N off of {fmax:.1} N",
            dt as f64 / 1e3
        );
        assert!(dp < 1e-3, "{dt} µs: {dp} m");
        assert!(df < 0.01 * fmax, "{dt} µs: {df} N");
    }
}

/// What loading `extra` on top of the tethered BlueROV2 says (the error, or "ok").
fn refusal(tether: &str) -> String {
    let text = format!("{}{tether}", bluerov2_text());
    let path = repo().join("params/vehicles/test.toml");
    match parse_vehicle_str(&text, &path).and_then(|f| build_vehicle(&f, &path)) {
        Ok(_) => "ok".into(),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_tether_that_cannot_work_is_refused_with_the_reason() {
    let cases = [
        (
            FATHOM.replace("length_m = 50.0", "length_m = 0.0"),
            "test.toml: tether.length_m: a tether needs a length",
        ),
        (
            FATHOM.replace("top_ned_m = [-20.0, 0.0, 0.0]", "top_ned_m = [-20.0, 0.0, 31.0]"),
            "test.toml: tether.top_ned_m: the top end is 31.00 m down, below the seafloor at 30.00 m",
        ),
        (
            FATHOM.replace("top_ned_m = [-20.0, 0.0, 0.0]", "top_ned_m = [-80.0, 0.0, 0.0]"),
            "test.toml: tether.length_m: the vehicle's attachment point starts",
        ),
        (
            FATHOM.replace("segments = 20", "segments = 5"),
            "tether.segments: must be 10–50, got 5",
        ),
        (
            FATHOM.replace("diameter_m = 0.0076", "diameter_m = -0.0076"),
            "tether.diameter_m: must be positive",
        ),
        (
            format!("{FATHOM}internal_damping_n_s = 1.0\ninternal_damping_ratio = 1.0\n"),
            "give internal_damping_n_s or internal_damping_ratio, not both",
        ),
        (
            format!("{FATHOM}max_length_m = 40.0\n"),
            "tether.max_length_m: 40 m is less than the 50 m out at the start",
        ),
        (format!("{FATHOM}colour = \"yellow\"\n"), "unknown field `colour`"),
    ];
    for (tether, says) in cases {
        let err = refusal(&tether);
        assert!(err.contains(says), "{tether}\n→ {err}");
    }
    assert_eq!(refusal(FATHOM), "ok");
    // Placed farther away than it reaches, as --start would.
    let mut v = tethered("");
    let err = v
        .place(&marine_sitl::start::Start {
            north: 40.0,
            east: 0.0,
            down: 5.0,
            yaw_deg: None,
        })
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("its tether cannot reach it there: tether.length_m"),
        "{err}"
    );
}

/// A uniform current of `speed` toward the east, and regular waves if `waves`.
fn sea(speed: f64, waves: bool) -> SeaSpec {
    SeaSpec {
        current: Some(CurrentSpec {
            speed_m_s: speed,
            toward_deg: 90.0,
            profile: CurrentProfile::Uniform,
            variation: None,
        }),
        waves: waves.then_some(SeawaySpec {
            spectrum: Spectrum::Regular {
                height: 0.5,
                period: 5.0,
            },
            from_deg: 0.0,
            spreading: 0.0,
            components: 1,
            seed: 1,
        }),
        ..SeaSpec::default()
    }
}

#[test]
fn a_current_pushes_the_tethered_rov_downstream_until_the_tether_holds_it() {
    let mut sim = Simulation::new(tethered(""), 1000);
    sim.set_sea(sea(0.3, false));
    let start = sim.state.body.position_ned;
    sim.advance(300_000_000);
    assert!(sim.blow_up().is_none());
    let t = sim.tether().unwrap();
    let speed = sim.state.body.velocity_ned().norm();
    let moved = sim.state.body.position_ned - start;
    println!(
        "after 300 s in 0.3 m/s: moved {:.2} m east, {:.2} m from the dock, {speed:.4} m/s, pull {:.2} N",
        moved.y,
        distance_from_dock(&sim),
        t.end_force().norm()
    );
    assert!(moved.y > 5.0, "{moved}");
    // Swinging slowly about where the tether holds it, a pendulum 50 m long.
    assert!(speed < 0.05, "{speed} m/s");
    // Held by the tether: it pulls upstream (west), as hard as the water pushes the ROV.
    assert!(t.end_force().y < -1.0, "{}", t.end_force());
}

#[test]
fn a_reset_puts_the_line_back_at_rest() {
    let mut sim = Simulation::new(tethered(""), 1000);
    let (nodes, pull) = {
        let t = sim.tether().unwrap();
        (t.nodes().to_vec(), t.end_force())
    };
    forward(&mut sim, 0.5);
    sim.advance(5_000_000);
    let moved = sim
        .tether()
        .unwrap()
        .nodes()
        .iter()
        .zip(&nodes)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(moved > 1.0, "{moved} m");
    sim.reset();
    let t = sim.tether().unwrap();
    assert_eq!(t.nodes(), &nodes[..]);
    assert_eq!(t.end_force(), pull);
}

#[test]
fn the_winch_pays_out_and_hauls_in_within_the_drum() {
    let mut sim = Simulation::new(tethered("min_length_m = 45.0\nmax_length_m = 60.0\n"), 1000);
    sim.set_winch(&[
        WinchWindow {
            from_us: 0,
            to_us: 4_000_000,
            rate_m_s: 1.0,
        },
        WinchWindow {
            from_us: 10_000_000,
            to_us: 40_000_000,
            rate_m_s: -0.5,
        },
    ]);
    sim.advance(4_000_000);
    let length = sim.tether().unwrap().length();
    assert!((length - 54.0).abs() < 1e-9, "{length}");
    sim.advance(36_000_000);
    // 15 m hauled in, 9 m of them above what the drum keeps out.
    let length = sim.tether().unwrap().length();
    assert!((length - 45.0).abs() < 1e-9, "{length}");
    assert!(sim.blow_up().is_none());
}

#[test]
fn the_step_loop_allocates_nothing_with_a_tether_in_a_sea() {
    let mut sim = Simulation::new(tethered(""), 1000);
    sim.set_sea(sea(0.3, true));
    forward(&mut sim, 0.3);
    // Past the first wave samples and the first row of everything kept.
    sim.advance(100_000);
    let before = allocations();
    for _ in 0..20_000 {
        sim.step();
        let _ = sim.kinematics();
    }
    let made = allocations() - before;
    assert!(sim.blow_up().is_none());
    assert_eq!(made, 0, "{made} allocations in 20 000 steps");
}

fn marine_sitl(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

#[test]
fn check_prints_the_tether_s_periods_and_the_step_it_needs() {
    let o = marine_sitl(&["check", "bluerov2", "--scenario", "tether_rov"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for says in [
        "tether (docs/tether.md)",
        "50.00 m of 7.6 mm line, 0.043 kg/m in air",
        "its shape at rest: found after",
        "natural periods: highest axial mode",
        "first axial mode (taut)",
        "line's RK4 sub-step: stable to",
        "a 1.000 ms step (run's)",
        "recommended step for simulate: 10 ms",
    ] {
        assert!(out.contains(says), "no `{says}` in\n{out}");
    }
    // Without the scenario the vehicle has no tether.
    let o = marine_sitl(&["check", "bluerov2"]);
    assert!(!String::from_utf8_lossy(&o.stdout).contains("tether"));
}

#[test]
fn a_scenario_s_tether_that_cannot_reach_is_refused_naming_the_line_and_key() {
    let path = std::env::temp_dir().join(format!("tether-far-{}.toml", std::process::id()));
    let text = std::fs::read_to_string(repo().join("scenarios/tether_rov.toml"))
        .unwrap()
        .replace(
            "top_ned_m = [0.0, -10.0, -0.5]",
            "top_ned_m = [0.0, -80.0, -0.5]",
        );
    std::fs::write(&path, text).unwrap();
    let o = marine_sitl(&[
        "simulate",
        "bluerov2",
        "--scenario",
        path.to_str().unwrap(),
        "--duration",
        "1",
    ]);
    let _ = std::fs::remove_file(&path);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains(":24: tether.length_m: the vehicle's attachment point starts 80.0"),
        "{err}"
    );
}

#[test]
fn a_winch_without_a_tether_is_refused() {
    let path = repo().join("scenarios/test.toml");
    let s =
        marine_sitl::scenario::parse("[[winch]]\nfrom_s = 1.0\nrate_m_s = 0.5\n", &path).unwrap();
    let err = s
        .apply_tether(&mut load("bluerov2.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("test.toml:2: winch.from_s: a winch needs a tether"),
        "{err}"
    );
}

#[test]
fn the_csv_carries_the_tether_s_pull_its_direction_and_the_length_out() {
    let path = std::env::temp_dir().join(format!("tether-{}.csv", std::process::id()));
    let args = tethered_rov_driven_away("60", "--out", &path);
    let o = marine_sitl(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = RefTrajectory::read(&path);
    let _ = std::fs::remove_file(&path);
    let n = csv.columns.len();
    assert_eq!(
        &csv.columns[n - 6..],
        [
            "faults",
            "tether_tension_n",
            "tether_dir_n",
            "tether_dir_e",
            "tether_dir_d",
            "tether_length_m"
        ]
    );
    let col = |name: &str| csv.columns.iter().position(|c| c == name).unwrap();
    let last = csv.rows.last().unwrap();
    let dir = nalgebra::Vector3::new(
        last[col("tether_dir_n")],
        last[col("tether_dir_e")],
        last[col("tether_dir_d")],
    );
    // Taut: pulled back toward the dock (west), as hard as 60 % of four thrusters push.
    assert!((dir.norm() - 1.0).abs() < 1e-5);
    assert!(dir.y < -0.99, "{dir}");
    assert!(last[col("tether_tension_n")] > 30.0);
    assert_eq!(last[col("tether_length_m")], 50.0);
    assert!(last[col("y")] > 39.0, "{}", last[col("y")]);
}
