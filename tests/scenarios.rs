//! Scenario files and the sea flags as a user meets them: the shipped scenarios run, bad files
//! and flags are refused naming the file, line and key, a scenario's start and sea take
//! effect, and the CSV carries the environment.

mod common;
use common::*;
use marine_sitl::scenario;
use std::process::Command;

fn marine_sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

#[test]
fn every_shipped_scenario_loads_and_runs_on_its_vehicles() {
    let cases = [
        ("calm.toml", "otter.toml"),
        ("calm.toml", "bluerov2.toml"),
        ("sea_state_3_boats.toml", "otter.toml"),
        ("sea_state_3_boats.toml", "asv_twin.toml"),
        ("sea_state_3_boats.toml", "asv_rudder.toml"),
        ("current_shear_rov.toml", "bluerov2.toml"),
        ("current_shear_rov.toml", "bluerov2_heavy.toml"),
        ("tether_rov.toml", "bluerov2.toml"),
        ("tether_rov.toml", "bluerov2_heavy.toml"),
    ];
    for (s, v) in cases {
        let o = marine_sitl(&[
            "simulate",
            &format!("params/vehicles/{v}"),
            "--scenario",
            &format!("scenarios/{s}"),
            "--duration",
            "20",
        ]);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success() && !out.contains("NaN"),
            "{s} on {v}: {out}{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    for entry in std::fs::read_dir(repo().join("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn bad_scenarios_name_the_file_the_line_and_the_key() {
    let path = repo().join("scenarios/test.toml");
    let cases = [
        (
            "[waves]\nspectrum = \"jonswap\"\nhs_m = -1.0\ntp_s = 6.0\n",
            "test.toml:3: waves.hs_m: must be positive",
        ),
        (
            "[waves]\nspectrum = \"jonswap\"\nhs_m = 1.0\n",
            "test.toml:1: waves.tp_s: is required",
        ),
        (
            "description = \"x\"\n[wind]\nspeed_m_s = 5.0\nfrom_deg = 10.0\ngust = 1.0\n",
            "unknown field `gust`",
        ),
        (
            "[current]\nprofile = \"layers\"\nlayers = [\n  { depth_m = 5.0, speed_m_s = 0.1, toward_deg = 0.0 },\n  { depth_m = 2.0, speed_m_s = 0.1, toward_deg = 0.0 },\n]\n",
            "test.toml:3: current.layers: layer 1: depths must increase",
        ),
        (
            "[waves]\nspectrum = \"choppy\"\n",
            "unknown variant `choppy`",
        ),
        (
            "[[winch]]\nfrom_s = 1.0\nrate_m_s = 0.5\n[[winch]]\nfrom_s = 5.0\nto_s = 2.0\nrate_m_s = 0.1\n",
            "test.toml:6: winch.to_s: must be after from_s (5 s), got 2",
        ),
        (
            "[tether]\nlength_m = 50.0\ncolour = \"yellow\"\n",
            "unknown field `colour`",
        ),
    ];
    for (text, says) in cases {
        let err = scenario::parse(text, &path).unwrap_err().to_string();
        assert!(err.contains(says), "{text}\n→ {err}");
    }
    // The toml errors carry their line too.
    let err = scenario::parse("[wind]\nspeed_m_s = 5.0\nfrom_deg = \"north\"\n", &path)
        .unwrap_err()
        .to_string();
    assert!(err.contains("test.toml") && err.contains("line 3"), "{err}");
}

#[test]
fn bad_sea_flags_say_what_is_wrong() {
    for (args, says) in [
        (vec!["--waves", "hs=1"], "--waves hs=1: tp= is required"),
        (vec!["--waves", "hs=1,tp=6,size=3"], "unknown key `size`"),
        (vec!["--waves", "kind=regular,h=1"], "t= is required"),
        (vec!["--wind", "5"], "--wind 5: expected SPEED,FROM_DEG"),
        (vec!["--wind=-5,90"], "must not be negative"),
        (
            vec!["--scenario", "scenarios/none.toml"],
            "scenarios/none.toml: cannot read",
        ),
    ] {
        let mut all = vec!["simulate", "params/vehicles/otter.toml", "--duration", "1"];
        all.extend(args.iter().copied());
        let o = marine_sitl(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says), "{args:?}: {err}");
    }
    // A wind on a boat whose file has no [wind] section.
    let text = std::fs::read_to_string(repo().join("params/vehicles/otter.toml")).unwrap();
    let start = text.find("\n[wind]").unwrap();
    let end = start + 1 + text[start + 1..].find("\n[").unwrap();
    let dir = std::env::temp_dir().join(format!("marine-sitl-nowind-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("otter_nowind.toml");
    std::fs::write(&path, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let o = marine_sitl(&[
        "simulate",
        path.to_str().unwrap(),
        "--duration",
        "1",
        "--wind",
        "5,90",
    ]);
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("a wind needs the craft's [wind] section"),
        "{err}"
    );
}

#[test]
fn a_scenarios_start_and_sea_take_effect_and_the_csv_carries_the_environment() {
    let dir = std::env::temp_dir().join(format!("marine-sitl-scen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scen = dir.join("start_waves.toml");
    std::fs::write(
        &scen,
        "[start]\nnorth_m = 10.0\neast_m = -5.0\nyaw_deg = 90.0\n\
         [waves]\nspectrum = \"regular\"\nheight_m = 0.6\nperiod_s = 8.0\n\
         [wind]\nspeed_m_s = 8.0\nfrom_deg = 0.0\n",
    )
    .unwrap();
    let csv = dir.join("out.csv");
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/otter.toml",
        "--scenario",
        scen.to_str().unwrap(),
        "--duration",
        "40",
        "--every",
        "0.1",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = RefTrajectory::read(&csv);
    let _ = std::fs::remove_dir_all(&dir);
    // Placed where [start] says, heading east.
    assert!((t.at("x", 0.0) - 10.0).abs() < 1e-6 && (t.at("y", 0.0) + 5.0).abs() < 1e-6);
    assert!((t.at("psi", 0.0) - 90f64.to_radians()).abs() < 1e-6);
    // The wave elevation at CO swings ±0.3 m once the waves have built up (16 s), and the boat
    // heaves with it.
    let zeta: Vec<f64> = (200..400).map(|i| t.at("zeta", i as f64 * 0.1)).collect();
    let (lo, hi) = zeta
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), z| (a.min(*z), b.max(*z)));
    assert!(
        (hi - 0.3).abs() < 0.02 && (lo + 0.3).abs() < 0.02,
        "ζ {lo}..{hi}"
    );
    for i in 200..400 {
        let s = i as f64 * 0.1;
        assert!(
            (t.at("z", s) + t.at("zeta", s)).abs() < 0.05,
            "riding the wave at {s} s"
        );
    }
    // A northerly on a craft heading east: the relative wind comes from port (γ ≈ 90°) and
    // pushes it south.
    let gamma = t.at("wind_angle_rel", 30.0);
    assert!((gamma - 90.0).abs() < 20.0, "γ {gamma}");
    assert!(
        t.at("x", 40.0) < 10.0 - 1.0,
        "pushed south: x {}",
        t.at("x", 40.0)
    );
}

#[test]
fn a_scenarios_faults_act_on_their_times_and_bad_ones_are_named() {
    let dir = std::env::temp_dir().join(format!("marine-sitl-scenf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("out.csv");
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/bluerov2.toml",
        "--scenario",
        "scenarios/thruster_failure_rov.toml",
        "--start",
        "0,0,5",
        "--duration",
        "70",
        "--every",
        "0.5",
        "--set",
        "motor1=-0.3",
        "--set",
        "motor2=-0.3",
        "--set",
        "motor3=0.3",
        "--set",
        "motor4=0.3",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let faults_at = |t: &str| {
        text.lines()
            .find(|l| l.starts_with(&format!("{t},")))
            .and_then(|l| l.rsplit_once(','))
            .map(|(_, f)| f.to_string())
            .unwrap()
    };
    assert_eq!(faults_at("19.500000"), "");
    assert_eq!(faults_at("20.000000"), "motor3:fail");
    assert_eq!(faults_at("65.000000"), "motor3:fail;motor1:efficiency=0.5");

    // A fault naming an actuator the vehicle does not have: the file, its line, the key.
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "description = \"x\"\n\n[[fault]]\ntarget = \"motor9\"\nkind = \"fail\"\nfrom_s = 1.0\n",
    )
    .unwrap();
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/bluerov2.toml",
        "--scenario",
        bad.to_str().unwrap(),
        "--duration",
        "1",
    ]);
    let _ = std::fs::remove_dir_all(&dir);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("bad.toml:4") && err.contains("motor9"),
        "{err}"
    );
}
