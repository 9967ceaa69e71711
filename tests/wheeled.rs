//! Wheeled ground robots: the seeds' kinematic models, their constraints, ArduPilot's omni
//! mixing, the IMU in a turn, the pseudo-omni's kinematic singularity, and the links.

mod common;
use common::*;
use marine_sitl::link::channels::{apply_pwm, PwmMapKind};
use marine_sitl::physics::wheeled::{WheeledKind, WheeledRobot};
use marine_sitl::vehicle::Dynamics;
use marine_sitl::Simulation;

/// Every wheeled robot of the catalogue.
const ROVERS: [&str; 5] = [
    "rover_skid.toml",
    "rover_ackermann.toml",
    "rover_omni3.toml",
    "rover_mecanum.toml",
    "rover_pseudo_omni.toml",
];

fn robot(sim: &Simulation) -> WheeledRobot {
    match &sim.vehicle.dynamics {
        Dynamics::Wheeled(r) => r.clone(),
        _ => panic!("not a wheeled robot"),
    }
}

/// Runs a rover for `secs` with commands by input name; returns the simulation.
fn drive(file: &str, commands: &[(&str, f64)], secs: f64) -> Simulation {
    let mut sim = Simulation::new(load(file), 1000);
    for (name, value) in commands {
        let i = sim
            .vehicle
            .actuator_index(name)
            .unwrap_or_else(|| panic!("{file}: no input {name}"));
        sim.set_command(i, *value);
    }
    sim.advance((secs * 1e6) as u64);
    sim
}

fn twist(sim: &Simulation) -> (f64, f64, f64) {
    let b = &sim.state.body;
    (b.velocity_body.x, b.velocity_body.y, b.rates_body.z)
}

#[test]
fn unicycle_twist_from_wheel_commands() {
    let sim = drive("rover_skid.toml", &[("left", 0.5), ("right", 0.5)], 3.0);
    let (u, v, r) = twist(&sim);
    let rb = robot(&sim);
    assert!(
        (u - 0.5 * rb.wheel.max * rb.wheel_radius).abs() < 1e-6,
        "u = {u}"
    );
    assert!(v == 0.0 && r.abs() < 1e-12);
    let sim = drive("rover_skid.toml", &[("left", 0.4), ("right", -0.4)], 3.0);
    let (u, _, r) = twist(&sim);
    assert!(u.abs() < 1e-9);
    assert!(
        (r - 0.8 * rb.wheel.max * rb.wheel_radius / rb.track).abs() < 1e-6,
        "turns clockwise on the spot: r = {r}"
    );
}

#[test]
fn unicycle_and_car_hold_the_nonholonomic_constraint() {
    for (file, cmds) in [
        ("rover_skid.toml", vec![("left", 0.6), ("right", 0.45)]),
        (
            "rover_ackermann.toml",
            vec![("throttle", 0.6), ("steering", -0.7)],
        ),
    ] {
        let mut sim = Simulation::new(load(file), 1000);
        for (name, v) in &cmds {
            let i = sim.vehicle.actuator_index(name).unwrap();
            sim.set_command(i, *v);
        }
        let mut worst: f64 = 0.0;
        for step in 0..20_000 {
            if step == 10_000 {
                // Change the commands mid-run: the constraint holds through the transient.
                let i = sim.vehicle.actuator_index(cmds[1].0).unwrap();
                sim.set_command(i, -cmds[1].1);
            }
            sim.step();
            let k = sim.kinematics();
            let psi = k.euler.yaw;
            // v = −ẋ·sin ψ + ẏ·cos ψ (sideways velocity at the wheel axle).
            let lateral = -k.velocity_ned.x * psi.sin() + k.velocity_ned.y * psi.cos();
            worst = worst.max(lateral.abs());
        }
        assert!(worst < 1e-9, "{file}: sideways speed {worst}");
        assert!(
            sim.state.body.position_ned.xy().norm() > 1.0,
            "{file} went somewhere"
        );
    }
}

#[test]
fn car_turning_radius_and_front_wheels_on_the_icr() {
    let sim = drive(
        "rover_ackermann.toml",
        &[("throttle", 0.5), ("steering", 0.6)],
        4.0,
    );
    let rb = robot(&sim);
    let (u, v, r) = twist(&sim);
    assert_eq!(v, 0.0);
    let radius = u / r;
    let delta = sim.state.joints[1];
    assert!(
        (delta - 0.6 * 30f64.to_radians()).abs() < 1e-9,
        "steering settled: {delta}"
    );
    // Each front wheel's angle comes from the ICR; their mean is the steering joint.
    let (dl, dr) = rb.ackermann_wheel_angles(1.0 / radius);
    assert!(
        ((dl + dr) / 2.0 - delta).abs() < 1e-9,
        "mean of {dl}, {dr} vs {delta}"
    );
    // Non-sliding: each front wheel's velocity points along the wheel.
    for (y, angle) in [(-rb.track / 2.0, dl), (rb.track / 2.0, dr)] {
        let vel = nalgebra::Vector2::new(u - r * y, r * rb.wheelbase);
        let side = -vel.x * angle.sin() + vel.y * angle.cos();
        assert!(
            side.abs() < 1e-9,
            "front wheel slides sideways at {side} m/s"
        );
    }
    // The turning radius is L/tan δ with δ the wheels' equivalent (bicycle) angle,
    // cot δ = (cot δ_L + cot δ_R)/2 …
    let equivalent = (2.0 / (1.0 / dl.tan() + 1.0 / dr.tan())).atan();
    assert!((radius - rb.wheelbase / equivalent.tan()).abs() < 1e-9);
    // … within about 1 % of L/tan of the mean angle itself.
    let approx = rb.wheelbase / delta.tan();
    assert!(
        (radius - approx).abs() / approx < 0.015,
        "R = {radius}, L/tan δ = {approx}"
    );
}

#[test]
fn imu_reads_the_centripetal_acceleration_in_a_steady_turn() {
    for file in ["rover_ackermann.toml", "rover_skid.toml"] {
        let cmds: &[(&str, f64)] = if file == "rover_skid.toml" {
            &[("left", 0.8), ("right", 0.4)]
        } else {
            &[("throttle", 0.6), ("steering", 0.5)]
        };
        let sim = drive(file, cmds, 5.0);
        let k = sim.kinematics();
        let (u, _, r) = twist(&sim);
        let radius = u / r;
        let centripetal = u * u / radius;
        let f = k.specific_force_body;
        assert!(
            (f.y - centripetal).abs() < 1e-6 * centripetal.max(1.0),
            "{file}: a_y {} vs v²/R {centripetal}",
            f.y
        );
        assert!(
            f.x.abs() < 1e-6 && (f.z + 9.81).abs() < 1e-9,
            "{file}: {f:?}"
        );
    }
}

#[test]
fn omni3_and_mecanum_twists_from_the_seeds_inverse_kinematics() {
    for file in ["rover_omni3.toml", "rover_mecanum.toml"] {
        let sim0 = Simulation::new(load(file), 1000);
        let rb = robot(&sim0);
        for (u, v, r) in [
            (0.5, 0.0, 0.0),
            (0.0, 0.4, 0.0),
            (0.0, 0.0, 1.0),
            (0.3, -0.2, 0.5),
        ] {
            let w = rb.wheel_speeds_for(u, v, r);
            let n = rb.kind.joint_counts().0;
            let mut sim = Simulation::new(load(file), 1000);
            for (i, wi) in w.iter().enumerate().take(n) {
                sim.set_command(i, wi / rb.wheel.max);
            }
            sim.advance(3_000_000);
            let got = twist(&sim);
            assert!(
                (got.0 - u).abs() < 1e-6 && (got.1 - v).abs() < 1e-6 && (got.2 - r).abs() < 1e-6,
                "{file}: asked ({u}, {v}, {r}), got {got:?}"
            );
        }
    }
}

/// ArduPilot's omni mixing (AP_MotorsUGV::output_omni): motor i = t·throttle + s·steering +
/// l·lateral, scaled so the largest is 1, to PWM 1500 ± 400.
fn omni_pwm(factors: &[[f64; 3]], throttle: f64, steering: f64, lateral: f64) -> Vec<u16> {
    let raw: Vec<f64> = factors
        .iter()
        .map(|f| f[0] * throttle + f[1] * steering + f[2] * lateral)
        .collect();
    let peak = raw.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    raw.iter()
        .map(|x| (1500.0 + 400.0 * x / peak).round() as u16)
        .collect()
}

fn ardupilot_drive(file: &str, pwm: &[u16], secs: f64) -> (f64, f64, f64) {
    let mut sim = Simulation::new(load(file), 1000);
    apply_pwm(&mut sim, PwmMapKind::ArduPilot, 1, pwm);
    sim.advance((secs * 1e6) as u64);
    twist(&sim)
}

#[test]
fn ardupilot_omni_mixes_move_omni_rovers_as_intended() {
    const OMNI3: [[f64; 3]; 3] = [[1.0, -1.0, -1.0], [0.0, -1.0, 1.0], [1.0, 1.0, 1.0]];
    const OMNIX: [[f64; 3]; 4] = [
        [1.0, -1.0, -1.0],
        [1.0, -1.0, 1.0],
        [1.0, 1.0, -1.0],
        [1.0, 1.0, 1.0],
    ];
    for (file, factors) in [
        ("rover_omni3.toml", &OMNI3[..]),
        ("rover_mecanum.toml", &OMNIX[..]),
    ] {
        let (u, v, r) = ardupilot_drive(file, &omni_pwm(factors, 0.5, 0.0, 0.0), 2.0);
        assert!(
            u > 0.2 && v.abs() < 1e-6 && r.abs() < 1e-6,
            "{file}: throttle is forward: ({u}, {v}, {r})"
        );
        let (u, v, r) = ardupilot_drive(file, &omni_pwm(factors, 0.0, 0.5, 0.0), 2.0);
        assert!(
            r > 0.5 && u.abs() < 1e-6 && v.abs() < 1e-6,
            "{file}: steering turns clockwise: ({u}, {v}, {r})"
        );
        let (u, v, r) = ardupilot_drive(file, &omni_pwm(factors, 0.0, 0.0, 0.5), 2.0);
        assert!(
            v > 0.2 && u.abs() < 1e-6,
            "{file}: lateral is to the right: ({u}, {v}, {r})"
        );
        if file == "rover_mecanum.toml" {
            assert!(r.abs() < 1e-6, "Mecanum lateral is pure: r = {r}");
        } else {
            assert!(
                r > 0.0 && r * 0.15 < v,
                "omni3 lateral yaws a little (±1 factors): r = {r}"
            );
        }
    }
}

#[test]
fn pseudo_omni_drives_forward_sideways_and_turns() {
    let s = drive("rover_pseudo_omni.toml", &[("forward", 0.5)], 4.0);
    let (u, v, r) = twist(&s);
    assert!(
        (u - 0.5).abs() < 1e-6 && v.abs() < 1e-6 && r.abs() < 1e-6,
        "({u}, {v}, {r})"
    );
    let s = drive("rover_pseudo_omni.toml", &[("lateral", 0.5)], 4.0);
    let (u, v, r) = twist(&s);
    assert!(
        u.abs() < 1e-6 && (v - 0.5).abs() < 1e-6 && r.abs() < 1e-6,
        "wheels steered 90°: ({u}, {v}, {r})"
    );
    let s = drive("rover_pseudo_omni.toml", &[("yaw", 0.5)], 4.0);
    let (u, v, r) = twist(&s);
    assert!(
        u.abs() < 1e-6 && v.abs() < 1e-6 && (r - 30f64.to_radians()).abs() < 1e-6,
        "({u}, {v}, {r})"
    );
}

#[test]
fn pseudo_omni_passes_the_kinematic_singularity_with_bounded_wheel_commands() {
    // The ICR follows a parabola through the front-right wheel's steering axis (0.24, 0.20):
    // x_icr(t) sweeps from −1 to 1.5 m, y_icr = 0.20 + 1.5·(x_icr − 0.24)².
    let mut sim = Simulation::new(load("rover_pseudo_omni.toml"), 1000);
    let rb = robot(&sim);
    assert_eq!(rb.kind, WheeledKind::PseudoOmni);
    let (fwd, lat, yaw) = (0, 1, 2);
    let yaw_rate = 0.3;
    let duration = 10.0;
    let mut prev = sim.state.joints;
    let mut max_steer_rate: f64 = 0.0;
    let mut max_wheel: f64 = 0.0;
    let mut closest: f64 = f64::INFINITY;
    for step in 0..(duration * 1000.0) as usize {
        let t = step as f64 * 1e-3;
        let x_icr = -1.0 + 2.5 * t / duration;
        let y_icr = 0.20 + 1.5 * (x_icr - 0.24).powi(2);
        closest = closest.min(((x_icr - 0.24).powi(2) + (y_icr - 0.20).powi(2)).sqrt());
        // ICR = (−v/r, u/r): u = r·y_icr, v = −r·x_icr.
        let (u, v) = (yaw_rate * y_icr, -yaw_rate * x_icr);
        sim.set_command(fwd, u / rb.max_speed);
        sim.set_command(lat, v / rb.max_speed);
        sim.set_command(yaw, yaw_rate / rb.max_yaw_rate);
        let targets = rb.targets(sim.commands(), &sim.state.joints);
        assert!(
            targets.iter().all(|x| x.is_finite()),
            "finite wheel commands at t = {t}"
        );
        assert!(targets[..4].iter().all(|w| w.abs() <= rb.wheel.max + 1e-9));
        sim.step();
        let j = sim.state.joints;
        assert!(j.iter().all(|x| x.is_finite()), "finite joints at t = {t}");
        for i in 0..4 {
            max_wheel = max_wheel.max(j[i].abs());
            max_steer_rate = max_steer_rate.max((j[4 + i] - prev[4 + i]).abs() / 1e-3);
        }
        prev = j;
    }
    assert!(
        closest < 1e-3,
        "the ICR did cross the steering axis (closest {closest} m)"
    );
    assert!(max_wheel <= rb.wheel.max + 1e-9, "wheel speed {max_wheel}");
    assert!(
        max_steer_rate <= rb.steering.max_rate * 1.0001,
        "steering rate {max_steer_rate} rad/s"
    );
    let k = sim.kinematics();
    assert!(k.position_ned.iter().all(|x| x.is_finite()));
    assert!(k.position_ned.xy().norm() > 0.5, "and it drove the path");
}

#[test]
fn every_rover_runs_in_simulate_and_has_sensors_on_land() {
    use marine_sitl::sensors::{MagneticModel, SensorSuite};
    for file in ROVERS {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args([
                "simulate",
                &format!("params/vehicles/{file}"),
                "--duration",
                "2",
            ])
            .current_dir(repo())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let sim = Simulation::new(load(file), 1000);
        let mut sensors = SensorSuite::for_vehicle(&sim.vehicle, None).unwrap();
        let k = sim.kinematics();
        assert!(sensors.gps(&k).is_some(), "{file}: GPS fix on land");
        let imu = sensors.imu(&k, 0.004);
        assert!((imu.accel.z + 9.81).abs() < 1e-9);
        let mag = sensors.magnetometer(&k);
        let wmm = MagneticModel::new(marine_sitl::sensors::today_utc())
            .evaluate(&sim.vehicle.home)
            .unwrap();
        assert!(
            (mag - wmm).norm() < 1e-6,
            "{file}: compass = WMM at home when level, heading north"
        );
        let baro = sensors.barometer(&k);
        assert!(
            baro.pressure_pa < 101_325.0,
            "{file}: air pressure above ground: {}",
            baro.pressure_pa
        );
    }
}

#[test]
fn a_rover_drives_over_the_ardupilot_link() {
    let server = Server::start("rover_skid.toml", None);
    let addr = server.addr;
    let ap = FakeArduPilot::new(addr);
    let mut reply = String::new();
    let mut pwm = [0u16; 16];
    pwm[0] = 1800; // throttle left
    pwm[2] = 1750; // throttle right: curves gently right
    for f in 0..=800 {
        reply = ap.exchange(400, f, &pwm);
    }
    server.finish();
    let p = ap_field(&reply, "position");
    assert!(p[0] > 1.0 && p[1] > 0.1, "forward and to the right: {p:?}");
    assert!((p[2] + 0.10).abs() < 1e-9, "on the ground, IMU 0.1 m up");
    let rng = ap_field(&reply, "rng_1")[0];
    assert!(
        (rng - 0.10).abs() < 1e-3,
        "rangefinder sees the ground: {rng}"
    );
}

#[test]
fn a_rover_drives_over_mavlink_hil_with_px4_controls() {
    use marine_sitl::link::hil::HilSession;
    use marine_sitl::sensors::SensorSuite;
    use mavlink::dialects::ardupilotmega::*;
    let mut sim = Simulation::new(load("rover_ackermann.toml"), 1000);
    let sensors = SensorSuite::for_vehicle(&sim.vehicle, None).unwrap();
    let mut session = HilSession::new(sensors, sim.vehicle.kind, 1_700_000_000_000_000);
    // PX4 Ackermann rover (1060): steering on control 0, throttle on control 5.
    let mut controls = [0.0f32; 16];
    controls[0] = 0.3;
    controls[5] = 0.5;
    let msg = MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: 0,
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
        controls,
        mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
    });
    let mut bytes = Vec::new();
    let header = mavlink::MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    mavlink::write_versioned_msg(&mut bytes, mavlink::MavlinkVersion::V2, header, &msg).unwrap();
    assert_eq!(session.receive(&bytes, &mut sim), 1);
    assert!(session.armed && session.lockstep_requested);
    let mut gps_fix = None;
    let mut heartbeat_type = None;
    for _ in 0..750 {
        sim.advance(4000);
        let out = session.emit(&sim).to_vec();
        session.sent();
        let mut reader = mavlink::MavlinkReader::new(&out[..]);
        while let Ok((_, m)) = reader.read_any_message::<MavMessage>() {
            match m {
                MavMessage::HIL_GPS(g) => gps_fix = Some(g.fix_type),
                MavMessage::HEARTBEAT(h) => heartbeat_type = Some(h.mavtype),
                _ => {}
            }
        }
    }
    let (u, _, r) = twist(&sim);
    assert!(u > 0.9 && r > 0.1, "drives and turns right: u {u}, r {r}");
    assert_eq!(gps_fix, Some(3), "GPS fix on land");
    assert_eq!(heartbeat_type, Some(MavType::MAV_TYPE_GROUND_ROVER));
}

#[test]
fn the_ackermann_curvature_gives_the_mean_wheel_angle_at_every_steering_angle() {
    let sim = drive("rover_ackermann.toml", &[], 0.0);
    let rb = robot(&sim);
    for i in -44..=44 {
        let delta = f64::from(i).to_radians();
        let k = rb.ackermann_curvature(delta);
        let (dl, dr) = rb.ackermann_wheel_angles(k);
        assert!(
            ((dl + dr) / 2.0 - delta).abs() < 1e-12,
            "at {i}°: k = {k}, wheels {dl}, {dr}"
        );
        assert!(
            i == 0 || k.signum() == delta.signum(),
            "turns the way it steers: {k}"
        );
    }
}

#[test]
fn the_twist_rate_is_the_derivative_of_the_twist_for_every_wheeled_model() {
    for file in ROVERS {
        let sim = drive(file, &[], 0.0);
        let rb = robot(&sim);
        let mut j = [0.0; 8];
        let mut rates = [0.0; 8];
        for i in 0..8 {
            j[i] = 0.3 + 0.1 * i as f64;
            rates[i] = 0.7 - 0.15 * i as f64;
        }
        let (twist, rate) = rb.twist_and_rate(&j, &rates);
        assert!(
            (twist - rb.twist(&j)).norm() < 1e-12,
            "{file}: the same twist"
        );
        // Central differences along the joints' motion.
        let h = 1e-5;
        let (mut ahead, mut behind) = (j, j);
        for i in 0..8 {
            ahead[i] += rates[i] * h;
            behind[i] -= rates[i] * h;
        }
        let numeric = (rb.twist(&ahead) - rb.twist(&behind)) / (2.0 * h);
        assert!(
            (rate - numeric).norm() < 1e-7 * (1.0 + numeric.norm()),
            "{file}: closed form {rate:?} against differences {numeric:?}"
        );
    }
}
