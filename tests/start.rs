//! Every vehicle starts at rest: its static equilibrium unless told otherwise, `--start` on
//! the map, and a clear refusal of a start in the air or below the seafloor.

mod common;
use common::*;
use marine_sitl::physics::equilibrium::{buoyancy, Buoyancy};
use marine_sitl::start::{Start, StartError};
use marine_sitl::Simulation;
use nalgebra::Vector3;

/// How far a simulation moved and turned from its start over `secs` with zero commands, and
/// the specific force (NED, m/s²) an accelerometer reads at the first step.
fn drift(mut sim: Simulation, secs: f64) -> (f64, f64, Vector3<f64>) {
    let k = sim.kinematics();
    let f_ned = k.attitude * k.specific_force_body;
    let start = sim.state.body;
    sim.advance((secs * 1e6) as u64);
    let b = sim.state.body;
    let moved = (b.position_ned - start.position_ned).norm();
    let turned = b.unit_attitude().angle_to(&start.unit_attitude());
    (moved, turned, f_ned)
}

#[test]
fn every_catalogue_vehicle_that_floats_starts_at_rest_and_stays_there() {
    for name in catalogue() {
        let name = name.as_str();
        let v = load(name);
        if let Some(body) = v.marine() {
            if let Buoyancy::Sinks { .. } = buoyancy(body, &v.environment) {
                continue;
            }
        }
        let g = v.environment.gravity;
        let (moved, turned, f_ned) = drift(Simulation::new(v, 1000), 10.0);
        println!(
            "{name}: 10 s at rest moved {moved:.2e} m, turned {:.2e}°, accelerometer (NED) [{:.4}, {:.4}, {:.4}]",
            turned.to_degrees(),
            f_ned.x,
            f_ned.y,
            f_ned.z
        );
        assert!(moved < 1e-3, "{name} moved {moved} m");
        assert!(turned < 0.01f64.to_radians(), "{name} turned {turned} rad");
        assert!(
            (f_ned - Vector3::new(0.0, 0.0, -g)).norm() < 0.01,
            "{name}: the first accelerometer reading is {f_ned:?}, not (0, 0, −g)"
        );
    }
}

#[test]
fn the_bluerov2_starts_awash_and_its_accelerometer_reads_one_g() {
    // It used to start with its origin at the surface: the accelerometer read −7.7 m/s² and
    // the ROV dropped 0.5 m and bobbed for 20 s, while ArduSub calibrated its barometer.
    let sim = Simulation::new(load("bluerov2.toml"), 1000);
    let v = &sim.vehicle;
    let body = v.marine().unwrap();
    let frac = body.weight(&v.environment) / body.buoyancy(&v.environment);
    let z_cb = sim.state.body.position_ned.z + body.r_b.z;
    // W/B = 0.983: all but 1.7 % of the 0.254 m frame under water, its top just out.
    assert!((z_cb - 0.254 * (frac - 0.5)).abs() < 1e-9, "CB at {z_cb} m");
    assert!(z_cb - 0.127 < 0.0, "its top is out of the water");
    let f = sim.kinematics().specific_force_body;
    assert!(
        (f - Vector3::new(0.0, 0.0, -9.81)).norm() < 1e-6,
        "accelerometer {f:?}"
    );
}

#[test]
fn the_otter_rests_level_and_a_payload_trims_it_without_a_creep() {
    // The catalogue Otter carries its payload in its displaced volume: level at z = 0.
    let sim = Simulation::new(load("otter.toml"), 1000);
    let e = sim.state.body.euler();
    assert!(sim.state.body.position_ned.z.abs() < 1e-9 && e.pitch.abs() < 1e-9);
    // Another 25 kg on deck, forward: it sinks and trims bow-down, and stays put.
    let text = std::fs::read_to_string(repo().join("params/vehicles/otter.toml")).unwrap()
        + "\n[[hydrostatics.unbalanced_weights]]\nmass_kg = 25.0\nposition_m = [0.05, 0.0, -0.35]\n";
    let sim = Simulation::new(vehicle_from_str(&text), 1000);
    let (z, pitch) = (sim.state.body.position_ned.z, sim.state.body.euler().pitch);
    println!(
        "otter + 25 kg: draft +{:.4} m, trim {:.3}°",
        z,
        pitch.to_degrees()
    );
    assert!(z > 0.03 && pitch < -1f64.to_radians(), "z {z}, θ {pitch}");
    let (moved, turned, _) = drift(sim, 30.0);
    println!("otter + 25 kg: 30 s at rest moved {moved:.2e} m");
    assert!(
        moved < 1e-3 && turned < 1e-4,
        "the payload made it creep {moved} m"
    );
}

#[test]
fn a_neutral_auv_started_at_20_m_stays_there() {
    let mut v = load("remus100.toml");
    assert_eq!(
        buoyancy(v.marine().unwrap(), &v.environment),
        Buoyancy::Neutral
    );
    v.place(&"0,0,20".parse().unwrap()).unwrap();
    let mut sim = Simulation::new(v, 1000);
    assert_eq!(sim.state.body.position_ned.z, 20.0);
    sim.advance(10_000_000);
    let dz = sim.state.body.position_ned.z - 20.0;
    println!("remus100 at 20 m: {dz:+.2e} m in 10 s");
    assert!(dz.abs() < 0.01, "drifted {dz} m");
}

#[test]
fn start_places_each_kind_of_vehicle_and_finds_the_rest() {
    // A buoyant ROV at 5 m starts level there (and will rise); asked for the surface, it
    // starts floating awash.
    let mut rov = load("bluerov2_heavy.toml");
    let awash = rov.initial.position_ned.z;
    rov.place(&"10,-5,5,90".parse().unwrap()).unwrap();
    let s = rov.initial;
    assert_eq!(s.position_ned, Vector3::new(10.0, -5.0, 5.0));
    assert!((s.euler().yaw - 90f64.to_radians()).abs() < 1e-12);
    assert!(s.euler().roll.abs() < 1e-9 && s.euler().pitch.abs() < 1e-9);
    rov.place(&"0,0,0".parse().unwrap()).unwrap();
    assert!((rov.initial.position_ned.z - awash).abs() < 1e-12);

    // A boat keeps its draft; a rover stands on the ground with its heading.
    let mut boat = load("asv_twin.toml");
    boat.place(&"3,4,0,45".parse().unwrap()).unwrap();
    assert_eq!(boat.initial.position_ned, Vector3::new(3.0, 4.0, 0.0));
    let mut rover = load("rover_skid.toml");
    let height = -rover.initial.position_ned.z;
    rover.place(&"1,2,0,-30".parse().unwrap()).unwrap();
    assert_eq!(rover.initial.position_ned, Vector3::new(1.0, 2.0, -height));
    assert!((rover.initial.euler().yaw + 30f64.to_radians()).abs() < 1e-12);

    // The start survives a reset (an autopilot restart).
    let mut sim = Simulation::new(rov, 1000);
    sim.advance(2_000_000);
    sim.reset();
    assert!((sim.state.body.position_ned.z - awash).abs() < 1e-12);
}

#[test]
fn a_start_in_the_air_or_below_the_seafloor_is_refused() {
    let place = |name: &str, start: &str| {
        let mut v = load(name);
        v.place(&start.parse::<Start>().unwrap())
            .map(|_| ())
            .map_err(|e| (e.clone(), e.to_string()))
    };
    let (e, text) = place("remus100.toml", "0,0,-2").unwrap_err();
    assert!(matches!(e, StartError::InTheAir { .. }), "{text}");
    assert!(
        text.contains("puts the vehicle in the air (D = -2 m)"),
        "{text}"
    );
    // bluerov2's seafloor is at 10 m and its skids 0.127 m below CO.
    let (e, text) = place("bluerov2.toml", "0,0,9.95").unwrap_err();
    assert!(matches!(e, StartError::BelowSeafloor { .. }), "{text}");
    assert!(text.contains("start shallower than 9.873 m"), "{text}");
    assert!(place("bluerov2.toml", "0,0,9.8").is_ok());
    let (_, text) = place("otter.toml", "0,0,1").unwrap_err();
    assert!(
        text.contains("a surface craft floats at its draft and trim: give D = 0, not 1"),
        "{text}"
    );
    let (_, text) = place("rover_mecanum.toml", "0,0,-1").unwrap_err();
    assert!(
        text.contains("a ground robot starts on the ground: give D = 0, not -1"),
        "{text}"
    );

    for bad in ["1,2", "1,2,3,4,5", "a,2,3", "1,2,inf"] {
        let e = bad.parse::<Start>().unwrap_err();
        assert!(e.starts_with(&format!("--start {bad}: ")), "{e}");
    }
}

#[test]
fn an_initial_pose_in_the_air_is_refused_with_the_file_and_key() {
    let text = submerged_body(0.01, "[initial]\nposition_ned_m = [0.0, 0.0, -1.0]");
    let path = repo().join("params/vehicles/test.toml");
    let file = marine_sitl::config::parse_vehicle_str(&text, &path).unwrap();
    let e = marine_sitl::config::build_vehicle(&file, &path)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("test.toml: initial.position_ned_m: [initial] position_ned_m puts the vehicle in the air"),
        "{e}"
    );
}
