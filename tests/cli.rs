//! The command line as a user runs it.

mod common;
use common::*;
use std::process::Command;

fn marine_sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

/// A trajectory CSV's rows after its header: the numbers, and the last column (`faults`, text).
fn csv_rows(text: &str) -> (Vec<Vec<f64>>, Vec<String>) {
    text.lines()
        .skip(1)
        .map(|l| {
            let (numbers, faults) = l.rsplit_once(',').unwrap();
            let numbers = numbers.split(',').map(|x| x.parse().unwrap()).collect();
            (numbers, faults.to_string())
        })
        .unzip()
}

#[test]
fn simulate_writes_the_documented_csv() {
    let out = std::env::temp_dir().join(format!("marine-sitl-cli-{}.csv", std::process::id()));
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/otter.toml",
        "--duration",
        "1",
        "--every",
        "0.25",
        "--set",
        "port=0.5@0.2:0.6",
        "--set",
        "starboard=2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    // The last column, `faults`, is text: empty without any.
    let (rows, faults) = csv_rows(&text);
    assert!(faults.iter().all(|f| f.is_empty()), "{faults:?}");
    assert_eq!(
        text.lines().next().unwrap(),
        "t,x,y,z,phi,theta,psi,u,v,w,p,q,r,port,starboard,zeta,current_n,current_e,wind_speed_rel,wind_angle_rel,faults"
    );
    assert_eq!(rows.len(), 5, "t = 0, 0.25, 0.5, 0.75, 1");
    let times: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(times, [0.0, 0.25, 0.5, 0.75, 1.0]);
    // port is on only inside its window; starboard's 2 is clamped to 1.
    let port: Vec<f64> = rows.iter().map(|r| r[13]).collect();
    assert_eq!(port, [0.0, 0.5, 0.5, 0.0, 0.0]);
    assert!(rows.iter().all(|r| r[14] == 1.0));
}

#[test]
fn simulate_prints_a_summary_with_force_and_torque() {
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "5",
        "--force",
        "20,0,0",
        "--torque",
        "0,0,-1",
    ]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    for word in ["position", "attitude", "velocity", "distance", "steps/s"] {
        assert!(s.contains(word), "{word} in {s}");
    }
}

#[test]
fn bad_arguments_say_what_is_wrong() {
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/otter.toml",
        "--duration",
        "1",
        "--set",
        "rudder=0.5",
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("no actuator named `rudder`") && e.contains("port, starboard"),
        "{e}"
    );
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/otter.toml",
        "--duration",
        "1",
        "--set",
        "port=0.5@3:1",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("T0 must not be after T1"));
    let o = marine_sitl(&[
        "run",
        "params/vehicles/remus100.toml",
        "--exit-after",
        "0.1",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no [ardupilot] channel map"));
    let o = marine_sitl(&[
        "run",
        "params/vehicles/remus100.toml",
        "--link",
        "mavlink:tcp:1:2",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown transport `tcp`"));
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/bluerov2.toml",
        "--duration",
        "1",
        "--start",
        "0,0,-1",
    ]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(
            "--start 0,0,-1: the start puts the vehicle in the air (D = -1 m): a submerged vehicle starts at or below the surface (D ≥ 0)"
        ),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = marine_sitl(&[
        "run",
        "params/vehicles/otter.toml",
        "--start",
        "0,0,3",
        "--exit-after",
        "0.1",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("give D = 0, not 3"));
    let o = marine_sitl(&["check", "params/vehicles/nope.toml"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("params/vehicles/nope.toml: cannot read"));
}

#[test]
fn check_reports_every_catalogue_file() {
    let o = marine_sitl(&["check", "params/vehicles/rover_ackermann.toml"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("ground robot — valid") && s.contains("tightest turn"),
        "{s}"
    );
    let o = marine_sitl(&["check", "params/vehicles/bluerov2_heavy.toml"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("net buoyancy")
            && s.contains("roll")
            && s.contains("allocation matrix")
            && s.contains("PX4 HIL_ACTUATOR_CONTROLS (airframe 1022)"),
        "{s}"
    );
    // The static equilibrium: where each kind of craft rests.
    let o = marine_sitl(&["check", "params/vehicles/bluerov2.toml"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains(
            "floats awash (net buoyancy +1.9816 N): CO 0.1826 m deep, 98.3 % of the hull submerged"
        ) && s.contains("trim +0.000° (level), heel +0.000° (upright)"),
        "{s}"
    );
    // Its navigation sensors, and which links send them.
    assert!(
        s.contains("8 Hz at (-0.12, 0.00, 0.13) m FRD, bottom lock 0.05–50 m altitude")
            && s.contains("side channel GPS_INPUT below 1.0 m")
            && s.contains("4 Hz, 1.0 m 1σ, 0.50 s late, within 300 m"),
        "{s}"
    );
    let o = marine_sitl(&["check", "params/vehicles/remus100.toml"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("neutral: rests at any depth"), "{s}");
    let o = marine_sitl(&["check", "params/vehicles/otter.toml"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("floats at its draft: CO 0.0000 m below"), "{s}");
    let o = marine_sitl(&["--help"]);
    let s = String::from_utf8_lossy(&o.stdout);
    for cmd in ["simulate", "run", "check", "bench"] {
        assert!(s.contains(cmd), "{s}");
    }
}

#[test]
fn simulate_starts_where_start_says() {
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "10",
        "--start",
        "5,-3,20,90",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    // Neutral and level at 20 m, it stays where it was put.
    assert!(s.contains("x 5.000  y -3.000  z 20.000 m (NED)"), "{s}");
    assert!(s.contains("yaw 90.00°"), "{s}");
}

#[test]
fn current_carries_a_drifting_vehicle_toward_where_it_flows() {
    // A neutral remus100 at 20 m, thrusters off, in 0.2 m/s flowing toward the east (090°):
    // the water's drag takes it up to the current's speed and along with it, due east.
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "60",
        "--start",
        "0,0,20",
        "--current",
        "0.2,90",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    let field = |line: &str, key: &str| -> f64 {
        let l = s.lines().find(|l| l.starts_with(line)).unwrap();
        let w: Vec<&str> = l.split_whitespace().collect();
        let i = w.iter().position(|x| *x == key).unwrap();
        w[i + 1].parse().unwrap()
    };
    let (x, y, z) = (
        field("position", "x"),
        field("position", "y"),
        field("position", "z"),
    );
    let v = field("velocity", "v");
    assert!(
        x.abs() < 0.01 && (10.0..12.0).contains(&y) && (z - 20.0).abs() < 0.01,
        "{s}"
    );
    assert!((v - 0.2).abs() < 0.005, "{s}");

    for (bad, says) in [
        ("0.2", "expected SPEED,DIR_DEG"),
        ("-1,90", "must not be negative"),
        ("1,east", "direction `east` is not a number"),
    ] {
        let o = marine_sitl(&[
            "simulate",
            "params/vehicles/remus100.toml",
            "--duration",
            "1",
            &format!("--current={bad}"),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{bad}: {err}");
    }
}

/// `simulate` at the vehicle's recommended step (50 ms for the Otter) against the same run at
/// 1 ms: rows every 20 ms at exact times either way (those inside a 50 ms step from RK4's
/// continuous extension), commands acting at their windows' times although they fall inside
/// steps, and the trajectories within a fraction of a millimetre of each other.
#[test]
fn simulate_at_its_recommended_step_gives_the_fine_runs_rows() {
    let run = |dt: Option<&str>| {
        let out = std::env::temp_dir().join(format!(
            "marine-sitl-cli-dense-{}-{}.csv",
            std::process::id(),
            dt.unwrap_or("rec")
        ));
        let mut args = vec![
            "simulate",
            "params/vehicles/otter.toml",
            "--duration",
            "30",
            "--set",
            "port=0.8@3.01:12.37",
            "--set",
            "starboard=0.4@5.005:30",
            "--out",
            out.to_str().unwrap(),
        ];
        if let Some(dt) = dt {
            args.extend(["--dt", dt]);
        }
        let o = marine_sitl(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(&out).unwrap();
        let _ = std::fs::remove_file(&out);
        let (rows, _) = csv_rows(&text);
        (String::from_utf8_lossy(&o.stderr).into_owned(), rows)
    };
    let (note, coarse) = run(None);
    assert!(note.contains("step 50 ms recommended"), "{note}");
    let (_, fine) = run(Some("0.001"));
    assert_eq!(coarse.len(), 1501, "t = 0, 0.02, …, 30");
    assert_eq!(fine.len(), coarse.len());
    for (k, (c, f)) in coarse.iter().zip(&fine).enumerate() {
        assert_eq!(c[0], k as f64 / 50.0, "row {k}'s time");
        // The commands as received, on at the first row at or after their window's start.
        let port = if (3.01..12.37).contains(&c[0]) {
            0.8
        } else {
            0.0
        };
        assert_eq!(c[13], port, "port at {} s", c[0]);
        let starboard = if (5.005..30.0).contains(&c[0]) {
            0.4
        } else {
            0.0
        };
        assert_eq!(c[14], starboard, "starboard at {} s", c[0]);
        // x, y, ψ, u, v, r (columns 1, 2, 6, 7, 8, 12).
        for (col, tol) in [
            (1, 1e-3),
            (2, 1e-3),
            (6, 1e-4),
            (7, 1e-3),
            (8, 1e-3),
            (12, 1e-3),
        ] {
            assert!(
                (c[col] - f[col]).abs() < tol,
                "column {col} at {} s: {} at 50 ms, {} at 1 ms",
                c[0],
                c[col],
                f[col]
            );
        }
    }
    // The run went somewhere: the comparison is not of a boat at rest.
    let last = coarse.last().unwrap();
    assert!(last[1].hypot(last[2]) > 10.0, "{last:?}");
}
