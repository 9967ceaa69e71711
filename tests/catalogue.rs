//! The vehicle catalogue: every file loads and validates, and ArduSub's own mixing moves the
//! BlueROV2s the way the pilot asked.

mod common;
use common::*;
use marine_sitl::Simulation;

#[test]
fn every_catalogue_vehicle_loads_and_checks() {
    for name in catalogue() {
        let name = name.as_str();
        let v = load(name);
        let report = marine_sitl::cli::check_report(&v);
        assert!(report.contains("valid"), "{name}");
        if v.marine().is_some() {
            assert!(report.contains("allocation matrix"), "{name}");
            assert!(report.contains("static equilibrium"), "{name}");
        }
        let mut sim = Simulation::new(v, 1000);
        for i in 0..sim.vehicle.actuators.len() {
            sim.set_command(i, 0.5);
        }
        sim.advance(5_000_000);
        assert!(
            sim.state.body.position_ned.iter().all(|x| x.is_finite()),
            "{name}"
        );
    }
}

#[test]
fn actuator_names_are_the_ones_the_issue_names() {
    let names = |f: &str| {
        load(f)
            .actuators
            .iter()
            .map(|a| a.name.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(names("otter.toml"), ["port", "starboard"]);
    assert_eq!(
        names("remus100.toml"),
        ["propeller", "rudder", "stern_plane"]
    );
    assert_eq!(load("bluerov2.toml").actuators.len(), 6);
    assert_eq!(load("bluerov2_heavy.toml").actuators.len(), 8);
}

/// ArduSub's AP_Motors6DOF factor table (roll, pitch, yaw, throttle, forward, lateral) per
/// motor, from tests/reference/bluerov2_params.json.
fn mixer(frame: &str) -> Vec<[f64; 6]> {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(reference("bluerov2_params.json")).unwrap())
            .unwrap();
    json["ardusub_mixer"][frame]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let v: Vec<f64> = r
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            [v[0], v[1], v[2], v[3], v[4], v[5]]
        })
        .collect()
}

/// PWM per motor for a pilot input (roll, pitch, yaw, throttle, forward, lateral), as
/// calc_thrust_to_pwm does: 1500 + 400·thrust.
fn ardusub_pwm(table: &[[f64; 6]], input: [f64; 6]) -> Vec<f64> {
    table
        .iter()
        .map(|f| {
            let t: f64 = f.iter().zip(input).map(|(a, b)| a * b).sum();
            1500.0 + 400.0 * t.clamp(-1.0, 1.0)
        })
        .collect()
}

/// Runs a vehicle for `secs` with these motor PWMs through its ArduPilot channel map, from
/// rest at 3 m depth if it is a submerged one, and returns the simulation at the end.
fn respond(vehicle: &str, pwm: &[f64], secs: f64) -> Simulation {
    let mut v = load(vehicle);
    if v.kind == marine_sitl::config::schema::VehicleKind::Submerged {
        v.place(&"0,0,3".parse().unwrap()).unwrap();
    }
    let mut sim = Simulation::new(v, 1000);
    let chans = sim.vehicle.ardupilot_channels.clone();
    for c in &chans {
        sim.set_command(c.actuator, c.pwm.to_command(pwm[c.channel - 1]));
    }
    sim.advance((secs * 1e6) as u64);
    sim
}

#[test]
fn the_forward_pattern_is_the_one_ardusub_sends() {
    let table = mixer("VECTORED (BlueROV2 standard, 6)");
    let pwm = ardusub_pwm(&table, [0.0, 0.0, 0.0, 0.0, 0.3, 0.0]);
    assert_eq!(pwm, [1380.0, 1380.0, 1620.0, 1620.0, 1500.0, 1500.0]);
}

fn pilot_moves_the_vehicle(vehicle: &str, frame: &str) {
    let table = mixer(frame);
    let neutral = respond(vehicle, &ardusub_pwm(&table, [0.0; 6]), 1.5);
    let (v0, w0) = (
        neutral.state.body.velocity_body,
        neutral.state.body.rates_body,
    );

    let fwd = respond(
        vehicle,
        &ardusub_pwm(&table, [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]),
        1.5,
    );
    let v = fwd.state.body.velocity_body;
    assert!(
        v.x > 0.2 && v.x > 5.0 * v.y.abs(),
        "{vehicle}: forward is forward: {v:?}"
    );
    assert!(
        fwd.state.body.rates_body.z.abs() < 0.05,
        "{vehicle}: and does not yaw"
    );

    let right = respond(
        vehicle,
        &ardusub_pwm(&table, [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]),
        1.5,
    );
    let v = right.state.body.velocity_body;
    assert!(
        v.y > 0.15 && v.y > 5.0 * v.x.abs(),
        "{vehicle}: right is right: {v:?}"
    );

    let yaw = respond(
        vehicle,
        &ardusub_pwm(&table, [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]),
        1.5,
    );
    let r = yaw.state.body.rates_body.z;
    assert!(
        r > 0.2,
        "{vehicle}: yaw right turns clockwise seen from above: r = {r}"
    );
    assert!(yaw.state.body.velocity_body.xy().norm() < 0.05);

    let up = respond(
        vehicle,
        &ardusub_pwm(&table, [0.0, 0.0, 0.0, 0.5, 0.0, 0.0]),
        1.5,
    );
    let w = up.state.body.velocity_ned().z;
    assert!(
        w < neutral.state.body.velocity_ned().z - 0.2,
        "{vehicle}: up is up: w {w} vs neutral {}",
        v0.z
    );
    let _ = w0;
}

#[test]
fn ardusub_vectored_mixing_moves_the_bluerov2_as_asked() {
    pilot_moves_the_vehicle("bluerov2.toml", "VECTORED (BlueROV2 standard, 6)");
}

#[test]
fn ardusub_vectored_6dof_mixing_moves_the_heavy_as_asked() {
    pilot_moves_the_vehicle("bluerov2_heavy.toml", "VECTORED_6DOF (BlueROV2 Heavy, 8)");
    // The Heavy's four verticals also roll and pitch as asked.
    let table = mixer("VECTORED_6DOF (BlueROV2 Heavy, 8)");
    let roll = respond(
        "bluerov2_heavy.toml",
        &ardusub_pwm(&table, [0.3, 0.0, 0.0, 0.0, 0.0, 0.0]),
        0.3,
    );
    assert!(
        roll.state.body.rates_body.x > 0.1,
        "roll right: p = {}",
        roll.state.body.rates_body.x
    );
    let pitch = respond(
        "bluerov2_heavy.toml",
        &ardusub_pwm(&table, [0.0, 0.3, 0.0, 0.0, 0.0, 0.0]),
        0.3,
    );
    assert!(
        pitch.state.body.rates_body.y > 0.1,
        "pitch up: q = {}",
        pitch.state.body.rates_body.y
    );
}

#[test]
fn positively_buoyant_bluerov2_released_at_depth_floats_up_to_its_rest() {
    let table = mixer("VECTORED (BlueROV2 standard, 6)");
    let s = respond("bluerov2.toml", &ardusub_pwm(&table, [0.0; 6]), 60.0);
    let z = s.state.body.position_ned.z;
    let awash = load("bluerov2.toml").initial.position_ned.z;
    assert!(
        (z - awash).abs() < 1e-3,
        "floats awash: CO at {z} m, rest at {awash} m"
    );
    assert!(
        s.state.body.velocity_body.norm() < 1e-2,
        "at rest: {:?}",
        s.state.body.velocity_body
    );
}

#[test]
fn skid_steering_boats_turn_the_way_rover_expects() {
    // Rover skid steering: more right throttle than left turns left (counter-clockwise).
    for boat in ["otter.toml", "asv_twin.toml"] {
        let mut pwm = [1500.0; 16];
        pwm[0] = 1700.0; // throttle left
        pwm[2] = 1900.0; // throttle right
        let s = respond(boat, &pwm, 5.0);
        assert!(s.state.body.velocity_body.x > 0.3, "{boat} moves forward");
        assert!(
            s.state.body.rates_body.z < -0.05,
            "{boat} turns left: r = {}",
            s.state.body.rates_body.z
        );
    }
    // One thruster and a rudder: steering right (SERVO1 > 1500) turns right.
    let mut pwm = [1500.0; 16];
    pwm[0] = 1800.0;
    pwm[2] = 1800.0;
    let s = respond("asv_rudder.toml", &pwm, 8.0);
    assert!(
        s.state.body.rates_body.z > 0.1,
        "asv_rudder turns right: r = {}",
        s.state.body.rates_body.z
    );
}

#[test]
fn torpedo_auvs_driven_straight_go_straight_and_level() {
    // Without stern planes or tail fins to balance them, the Munk moments of a slender hull
    // would turn a straight run into loops; the catalogue's AUVs hold their line.
    for name in ["auv_2d.toml", "remus100.toml"] {
        let mut v = load(name);
        v.place(&"0,0,20".parse().unwrap()).unwrap();
        let mut sim = Simulation::new(v, 1000);
        let prop = sim.vehicle.actuator_index("propeller").unwrap();
        sim.set_command(prop, 1.0);
        // Speeding up, the thrust on the axis and the inertia at the CG below it pitch the
        // hull a little; once at speed it runs level.
        let (mut transient, mut steady): (f64, f64) = (0.0, 0.0);
        for k in 0..60 {
            sim.advance(1_000_000);
            let e = sim.state.body.euler();
            let worst = e.roll.abs().max(e.pitch.abs()).max(e.yaw.abs());
            if k < 30 {
                transient = transient.max(worst);
            } else {
                steady = steady.max(worst);
            }
        }
        let u = sim.state.body.velocity_body.x;
        println!(
            "{name}: full ahead at {u:.3} m/s, attitude within {:.2}° while speeding up, {:.4}° after 30 s",
            transient.to_degrees(),
            steady.to_degrees()
        );
        assert!(u > 1.0, "{name} moves: u = {u}");
        assert!(
            transient < 10f64.to_radians(),
            "{name}: {:.2}°",
            transient.to_degrees()
        );
        // remus100.py's own hull trims about 1° at full speed (its z drifts 0.59 m in 100 s).
        assert!(
            steady < 1.5f64.to_radians(),
            "{name}: attitude off by {:.3}°",
            steady.to_degrees()
        );
    }
}

/// Largest |roll| and |pitch| over a run, and their means over its last 5 s.
struct AttitudeRecord {
    max_roll: f64,
    max_pitch: f64,
    steady_roll: f64,
    steady_pitch: f64,
}

/// Drives an ROV open loop from rest at 5 m with ArduSub's motor outputs for one pilot input.
fn fly(vehicle: &str, frame: &str, input: [f64; 6], secs: f64) -> (AttitudeRecord, Simulation) {
    let pwm = ardusub_pwm(&mixer(frame), input);
    let mut v = load(vehicle);
    v.place(&"0,0,5".parse().unwrap()).unwrap();
    let mut sim = Simulation::new(v, 1000);
    for c in sim.vehicle.ardupilot_channels.clone() {
        sim.set_command(c.actuator, c.pwm.to_command(pwm[c.channel - 1]));
    }
    let mut rec = AttitudeRecord {
        max_roll: 0.0,
        max_pitch: 0.0,
        steady_roll: 0.0,
        steady_pitch: 0.0,
    };
    let steps = (secs * 100.0) as usize;
    let mut n_steady = 0;
    for k in 0..steps {
        sim.advance(10_000);
        let e = sim.state.body.euler();
        rec.max_roll = rec.max_roll.max(e.roll.abs());
        rec.max_pitch = rec.max_pitch.max(e.pitch.abs());
        if k >= steps - 500 {
            rec.steady_roll += e.roll;
            rec.steady_pitch += e.pitch;
            n_steady += 1;
        }
    }
    rec.steady_roll /= n_steady as f64;
    rec.steady_pitch /= n_steady as f64;
    (rec, sim)
}

#[test]
fn rovs_fly_level_under_every_single_axis_full_command() {
    // Real BlueROV2s drive level. Open loop from rest at 5 m, each full pilot input through
    // ArduSub's own mixing: no roll or pitch beyond 15°, and at full forward and full lateral
    // thrust a steady pitch under 10°.
    let inputs: [(&str, [f64; 6]); 10] = [
        ("forward", [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
        ("reverse", [0.0, 0.0, 0.0, 0.0, -1.0, 0.0]),
        ("right", [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
        ("left", [0.0, 0.0, 0.0, 0.0, 0.0, -1.0]),
        ("up", [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        ("down", [0.0, 0.0, 0.0, -1.0, 0.0, 0.0]),
        ("yaw right", [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
        ("yaw left", [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]),
        ("forward + right", [0.0, 0.0, 0.0, 0.0, 1.0, 1.0]),
        ("forward + down", [0.0, 0.0, 0.0, -1.0, 1.0, 0.0]),
    ];
    for (vehicle, frame) in [
        ("bluerov2.toml", "VECTORED (BlueROV2 standard, 6)"),
        ("bluerov2_heavy.toml", "VECTORED_6DOF (BlueROV2 Heavy, 8)"),
    ] {
        for (what, input) in inputs {
            let (rec, sim) = fly(vehicle, frame, input, 20.0);
            let v = sim.state.body.velocity_body;
            println!(
                "{vehicle} {what:<16} max roll {:5.2}° pitch {:5.2}°, steady roll {:+5.2}° pitch {:+5.2}°, u {:+.2} v {:+.2} w {:+.2} m/s, depth {:.2} m",
                rec.max_roll.to_degrees(),
                rec.max_pitch.to_degrees(),
                rec.steady_roll.to_degrees(),
                rec.steady_pitch.to_degrees(),
                v.x,
                v.y,
                v.z,
                sim.state.body.position_ned.z
            );
            assert!(
                rec.max_roll < 15f64.to_radians() && rec.max_pitch < 15f64.to_radians(),
                "{vehicle} {what}: roll {:.1}°, pitch {:.1}°",
                rec.max_roll.to_degrees(),
                rec.max_pitch.to_degrees()
            );
            if matches!(what, "forward" | "reverse" | "right" | "left") {
                assert!(
                    rec.steady_pitch.abs() < 10f64.to_radians(),
                    "{vehicle} {what}: steady pitch {:.1}°",
                    rec.steady_pitch.to_degrees()
                );
            }
        }
        // And it really moved: full forward is over half a metre a second.
        let (_, sim) = fly(vehicle, frame, inputs[0].1, 20.0);
        assert!(sim.state.body.velocity_body.x > 0.5, "{vehicle} forward");
    }
}

#[test]
fn an_rov_pushing_up_at_the_surface_stays_in_the_water() {
    // Its thrusters lose their grip as they leave the water: full up thrust holds the Heavy
    // at the surface instead of lifting it into the air.
    let (_, sim) = fly(
        "bluerov2_heavy.toml",
        "VECTORED_6DOF (BlueROV2 Heavy, 8)",
        [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        30.0,
    );
    let b = sim.state.body;
    let top = b.position_ned.z - 0.127;
    println!(
        "heavy at full up thrust: CO at {:.3} m, frame top at {top:.3} m",
        b.position_ned.z
    );
    assert!(
        b.position_ned.z > 0.0,
        "CO under water: {}",
        b.position_ned.z
    );
    assert!(b.velocity_body.norm() < 0.01, "and at rest there");
}

/// Steady yaw rate (rad/s) after 60 s at 80 % thrust with a small steering asymmetry `d`:
/// differential thrust for the twin-thruster boats, rudder for asv_rudder.
fn yaw_rate_under_asymmetry(name: &str, d: f64) -> f64 {
    let mut sim = Simulation::new(load(name), 1000);
    let idx = |n: &str| sim.vehicle.actuator_index(n);
    match (
        idx("port"),
        idx("starboard"),
        idx("thruster"),
        idx("rudder"),
    ) {
        (Some(p), Some(s), _, _) => {
            sim.set_command(p, 0.8 + d);
            sim.set_command(s, 0.8 - d);
        }
        (_, _, Some(t), Some(r)) => {
            sim.set_command(t, 0.8);
            sim.set_command(r, d);
        }
        _ => panic!("{name}: no steering actuators"),
    }
    sim.advance(60_000_000);
    sim.state.body.rates_body.z
}

#[test]
fn boats_are_directionally_stable() {
    // A boat that goes straight when nothing steers it, and turns in proportion to a small
    // steering input — not one that spirals off on a 0.1 % asymmetry (Munk moments without
    // the hull lift that balances them did that to the Otter and asv_twin).
    for name in ["otter.toml", "asv_twin.toml", "asv_rudder.toml"] {
        let small = yaw_rate_under_asymmetry(name, 0.001);
        let ten_times = yaw_rate_under_asymmetry(name, 0.01);
        println!(
            "{name}: yaw rate {:.3}°/s at 0.1 % asymmetry, {:.3}°/s at 1 %",
            small.to_degrees(),
            ten_times.to_degrees()
        );
        assert!(
            small.to_degrees().abs() < 2.0,
            "{name} spirals: {small} rad/s"
        );
        let ratio = ten_times / small;
        assert!(
            (5.0..15.0).contains(&ratio),
            "{name}: ten times the input gives {ratio:.1} times the yaw rate"
        );
    }
}
