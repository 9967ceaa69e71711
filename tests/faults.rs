//! Faults on a timeline: each starts and ends on the step of its times, does to a thruster,
//! a sensor or the link what it says, and the command line refuses bad ones with the reason.

mod common;
use common::*;
use marine_sitl::actuators::allocation::allocation_matrix;
use marine_sitl::faults::{parse_fault, FaultPlan};
use marine_sitl::link::ardupilot::{encode_servo_packet, ArduPilotLink};
use marine_sitl::link::hil::HilSession;
use marine_sitl::sensors::SensorSuite;
use marine_sitl::Simulation;
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkVersion};
use nalgebra::Vector3;
use std::net::SocketAddr;
use std::process::Command;

/// A timeline from `--fault` texts for this simulation's vehicle.
fn plan(sim: &Simulation, texts: &[&str]) -> FaultPlan {
    let names: Vec<&str> = sim
        .vehicle
        .actuators
        .iter()
        .map(|a| a.name.as_str())
        .collect();
    FaultPlan::new(
        texts
            .iter()
            .map(|t| parse_fault(t, &names).unwrap_or_else(|e| panic!("{e}")))
            .collect(),
    )
}

/// A BlueROV2 at rest at 5 m, every thruster well under water.
fn rov() -> Simulation {
    Simulation::new(load_at("bluerov2.toml", Some(5.0)), 1000)
}

/// ArduSub's pure-forward pattern through the vehicle's channel map.
fn forward(sim: &mut Simulation) {
    let pwm = [1380.0, 1380.0, 1620.0, 1620.0, 1500.0, 1500.0];
    for c in sim.vehicle.ardupilot_channels.clone() {
        sim.set_command(c.actuator, c.pwm.to_command(pwm[c.channel - 1]));
    }
}

#[test]
fn each_fault_starts_and_ends_on_the_step_of_its_times() {
    // A step that divides the times, and one that does not: the steps affected are exactly
    // those that start at or after FROM and before TO.
    for (dt_us, expected) in [
        (
            1000u64,
            (10_000u64..20_500).step_by(1000).collect::<Vec<_>>(),
        ),
        (3000, vec![12_000, 15_000, 18_000]),
    ] {
        let mut sim = Simulation::new(load_at("bluerov2.toml", Some(5.0)), dt_us);
        sim.set_faults(plan(&sim, &["motor1:fail@0.01:0.0205"]));
        sim.set_command(0, 0.5);
        let mut failed_steps = Vec::new();
        while sim.time_us < 30_000 {
            // What the physics is given for the step that starts now.
            if sim.drive().gains[0] == 0.0 {
                failed_steps.push(sim.time_us);
            }
            sim.step();
        }
        assert_eq!(failed_steps, expected, "dt {dt_us} µs");
        let events: Vec<(bool, u64)> = sim
            .faults()
            .events()
            .iter()
            .map(|e| (e.started, e.time_us))
            .collect();
        assert_eq!(
            events,
            [
                (true, expected[0]),
                (false, expected.last().unwrap() + dt_us)
            ]
        );
    }
    // Through `advance`, as the links step: 2.5 ms frames in three sub-steps of 833⅓ µs start
    // at 10 000, 10 833 and 11 666 µs: a fault from 10.9 ms begins on the third.
    let mut sim = rov();
    sim.set_faults(plan(&sim, &["motor2:efficiency=0.5@0.0109:0.0201"]));
    while sim.time_us < 30_000 {
        sim.advance(2500);
    }
    let times: Vec<u64> = sim.faults().events().iter().map(|e| e.time_us).collect();
    assert_eq!(times, [11_666, 20_833]);
}

#[test]
fn a_failed_thruster_yaws_the_bluerov2_as_its_geometry_says() {
    let mut sim = rov();
    sim.set_faults(plan(&sim, &["motor1:fail@3"]));
    forward(&mut sim);
    sim.advance(3_000_000);
    let before = sim.kinematics();
    assert!(before.velocity_body.x > 0.3, "driving forward");
    assert!(
        before.rates_body.z.abs() < 1e-9,
        "all four horizontal thrusters: no yaw ({})",
        before.rates_body.z
    );
    // The yaw moment the remaining thrusters make: the allocation matrix's yaw row times
    // their thrusts (each thruster's state is its thrust in newtons).
    let columns = allocation_matrix(&sim.vehicle.actuators);
    let thrust = sim.state.actuators;
    let moment_of = |i: usize| columns[i].column[5] * thrust[i];
    let remaining: f64 = (1..6).map(moment_of).sum();
    assert!(
        (remaining + moment_of(0)).abs() < 1e-9 * moment_of(0).abs(),
        "the four balance: {remaining} vs {}",
        moment_of(0)
    );
    // motor1 (front starboard) pushes forward and to port in this pattern, a moment to port
    // (negative about z); without it the others' moment is left: a turn to starboard.
    assert!(remaining > 0.5, "{remaining} N·m");
    // The yaw acceleration that moment gives the vehicle at this instant (M⁻¹ of the body
    // with its added mass; the change of the wrench is the failed thruster's alone).
    let m_inv = sim.vehicle.marine().unwrap().m_inv;
    let lost = -(columns[0].column * thrust[0]);
    let r_dot = (m_inv * lost)[5];
    assert!(r_dot > 0.0);
    sim.step();
    let r1 = sim.kinematics().rates_body.z;
    assert!(
        (r1 - r_dot * 1e-3).abs() < 0.05 * r_dot * 1e-3,
        "the turn starts on the fault's step: r = {r1} after 1 ms, M⁻¹τ·dt = {}",
        r_dot * 1e-3
    );
    sim.advance(2_000_000);
    let after = sim.kinematics();
    assert!(
        after.rates_body.z > 0.1,
        "turning to starboard: {}",
        after.rates_body.z
    );
    assert!(
        after.euler.yaw > 0.1,
        "heading east of north: {}",
        after.euler.yaw
    );
}

/// Two BlueROV2s driven by the same commands, one of them faulted; returns both after each
/// step as (faulted, healthy).
fn side_by_side(
    faults: &[&str],
    faulted_command: f64,
    healthy_command: f64,
) -> (Simulation, Simulation) {
    let mut faulted = rov();
    faulted.set_faults(plan(&faulted, faults));
    faulted.set_command(4, faulted_command);
    let mut healthy = rov();
    healthy.set_command(4, healthy_command);
    (faulted, healthy)
}

#[test]
fn efficiency_reversed_and_offset_do_what_they_say_on_a_thrusters_force() {
    // motor5 is vertical: its thrust is the z force.
    let (mut f, mut h) = side_by_side(&["motor5:efficiency=0.4@0"], 0.5, 0.5);
    for _ in 0..500 {
        f.step();
        h.step();
        // The same thrust in both (the state does not know), 40 % of its force on the body.
        assert_eq!(f.state.actuators[4], h.state.actuators[4]);
        let (wf, wh) = (f.actuator_wrench(), h.actuator_wrench());
        assert!((wf - wh * 0.4).norm() < 1e-12 * wh.norm(), "{wf} vs {wh}");
    }
    assert!(
        h.state.actuators[4] > 5.0,
        "a real thrust: {}",
        h.state.actuators[4]
    );
    // Reversed: +0.5 acts as −0.5 (the T200's weaker reverse), bit for bit.
    let (mut f, mut h) = side_by_side(&["motor5:reversed@0"], 0.5, -0.5);
    for _ in 0..500 {
        f.step();
        h.step();
    }
    assert_eq!(f.state, h.state);
    assert!(f.state.actuators[4] < -3.0);
    // Offset: 0.25 + 0.25 acts as 0.5; 0.9 + 0.25 is clamped to full.
    let (mut f, mut h) = side_by_side(&["motor5:offset=0.25@0"], 0.25, 0.5);
    for _ in 0..500 {
        f.step();
        h.step();
    }
    assert_eq!(f.state, h.state);
    let (mut f, mut h) = side_by_side(&["motor5:offset=0.25@0"], 0.9, 1.0);
    for _ in 0..500 {
        f.step();
        h.step();
    }
    assert_eq!(f.state, h.state);
    // Fail: no force at once; the thrust spins down.
    let (mut f, _) = side_by_side(&["motor5:fail@0.5"], 0.5, 0.5);
    f.advance(499_000);
    let spinning = f.state.actuators[4];
    assert!(f.actuator_wrench().norm() > 5.0);
    f.step();
    assert_eq!(f.time_us, 500_000);
    assert_eq!(
        f.actuator_wrench().norm(),
        0.0,
        "none from the fault's time"
    );
    f.advance(1_000_000);
    assert!(f.state.actuators[4].abs() < 0.01 * spinning.abs());
}

#[test]
fn a_stuck_thruster_holds_its_thrust_whatever_it_is_told() {
    let mut sim = rov();
    sim.set_faults(plan(&sim, &["motor5:stuck@1:2"]));
    sim.set_command(4, 0.5);
    sim.advance(1_000_000);
    let held = sim.state.actuators[4];
    assert!(held > 5.0);
    sim.set_command(4, -1.0);
    for _ in 0..999 {
        sim.step();
        assert_eq!(sim.state.actuators[4], held, "at {} µs", sim.time_us);
        let z = sim.actuator_wrench()[2];
        assert_eq!(z, held, "its force along its axis, +z");
    }
    sim.step();
    assert_eq!(sim.time_us, 2_000_000);
    sim.step();
    assert!(
        sim.state.actuators[4] < held,
        "free at 2 s, it follows the command again"
    );
}

/// A surface boat's HIL session without noise, HIL_GPS asked for every `gps_us`.
fn boat_session_gps(faults: &[&str], gps_us: u64) -> (Simulation, HilSession) {
    let mut sim = Simulation::new(load("asv_twin.toml"), 1000);
    sim.set_faults(plan(&sim, faults));
    let sensors = SensorSuite::for_vehicle(&sim.vehicle, None).unwrap();
    let mut session = HilSession::new(sensors, sim.vehicle.kind, 1_700_000_000_000_000);
    let ask = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        param1: 113.0,
        param2: gps_us as f32,
        ..Default::default()
    });
    let mut bytes = Vec::new();
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, header, &ask).unwrap();
    session.receive(&bytes, &mut sim);
    (sim, session)
}

/// The same, HIL_GPS at every 4 ms sensor step.
fn boat_session(faults: &[&str]) -> (Simulation, HilSession) {
    boat_session_gps(faults, 4000)
}

/// The messages of one `emit`.
fn emitted(session: &mut HilSession, sim: &Simulation) -> Vec<MavMessage> {
    let bytes = session.emit(sim).to_vec();
    session.sent();
    let mut reader = mavlink::MavlinkReader::new(std::io::Cursor::new(bytes));
    let mut out = Vec::new();
    while let Ok((_, m)) = reader.read_any_message::<MavMessage>() {
        out.push(m);
    }
    out
}

#[test]
fn gps_loss_gives_no_fix_for_exactly_its_interval() {
    // The runner's 4 ms steps, and 3 ms ones that do not divide the times.
    for step_us in [4000u64, 3000] {
        let (mut sim, mut session) = boat_session_gps(&["gps:loss@1:2"], step_us);
        let mut seen = 0;
        while sim.time_us < 2_500_000 {
            sim.advance(step_us);
            for m in emitted(&mut session, &sim) {
                if let MavMessage::HIL_GPS(g) = m {
                    seen += 1;
                    let t = sim.time_us;
                    let lost = (1_000_000..2_000_000).contains(&t);
                    if lost {
                        assert_eq!((g.fix_type, g.lat, g.satellites_visible), (1, 0, 0), "{t}");
                    } else {
                        assert_eq!(g.fix_type, 3, "a 3-D fix at {t} µs");
                        assert!(g.lat != 0);
                    }
                }
            }
        }
        assert_eq!(
            seen as u64,
            2_500_000u64.div_ceil(step_us),
            "a HIL_GPS every step"
        );
    }
}

#[test]
fn gps_jump_and_noise_move_the_fix() {
    let (mut sim, mut session) = boat_session(&["gps:jump=100@1:2", "gps:noise=5@3:4"]);
    let mut lat = Vec::new();
    while sim.time_us < 4_000_000 {
        sim.advance(4000);
        for m in emitted(&mut session, &sim) {
            if let MavMessage::HIL_GPS(g) = m {
                lat.push((sim.time_us, g.lat as f64 * 1e-7));
            }
        }
    }
    let at = |t: u64| lat.iter().find(|(s, _)| *s >= t).unwrap().1;
    // Metres per degree of latitude here, from the session's own frame.
    let frame = session.sensors.frame();
    let p = sim.kinematics().position_ned;
    let per_degree = 1000.0
        / (frame
            .ned_to_geo(&(p + Vector3::new(1000.0, 0.0, 0.0)))
            .lat_deg
            - frame.ned_to_geo(&p).lat_deg);
    let jump_m = (at(1_500_000) - at(500_000)) * per_degree;
    assert!((jump_m - 100.0).abs() < 0.05, "{jump_m} m");
    assert!(
        (at(2_500_000) - at(500_000)).abs() * per_degree < 0.02,
        "back after 2 s"
    );
    let noisy: Vec<f64> = lat
        .iter()
        .filter(|(t, _)| (3_000_000..4_000_000).contains(t))
        .map(|(_, l)| (l - at(500_000)) * per_degree)
        .collect();
    let rms = (noisy.iter().map(|x| x * x).sum::<f64>() / noisy.len() as f64).sqrt();
    assert!((3.5..6.5).contains(&rms), "σ 5 m over 250 fixes: {rms}");
}

#[test]
fn compass_bias_shifts_the_magnetic_heading_by_the_bias() {
    let (mut sim, mut session) = boat_session(&["compass:bias=12.5@1"]);
    // The declination the magnetometer shows: its field turned back into NED.
    let mut declination = |sim: &mut Simulation, until_us: u64| loop {
        sim.advance(4000);
        for m in emitted(&mut session, sim) {
            if let MavMessage::HIL_SENSOR(s) = m {
                if sim.time_us >= until_us && s.fields_updated.bits() & 0x1C0 == 0x1C0 {
                    let body = Vector3::new(s.xmag as f64, s.ymag as f64, s.zmag as f64);
                    let ned = sim.kinematics().attitude * body;
                    return ned.y.atan2(ned.x).to_degrees();
                }
            }
        }
    };
    let before = declination(&mut sim, 500_000);
    let during = declination(&mut sim, 1_500_000);
    // The field points 12.5° further anticlockwise, so a heading measured against it reads
    // 12.5° more.
    assert!(
        (before - during - 12.5).abs() < 1e-4,
        "{before}° then {during}°"
    );
}

#[test]
fn baro_drift_freeze_imu_bias_and_rangefinder_off() {
    let (mut sim, mut session) = boat_session(&[
        "baro:drift=50@1:2",
        "baro:freeze@3:4",
        "imu:bias_x=0.3@1:2",
        "rangefinder:off@1:2",
    ]);
    let mut rows: Vec<(u64, f32, f32, u16)> = Vec::new();
    let mut range = Vec::new();
    while sim.time_us < 4_500_000 {
        // From 2.75 s the boat rises and falls: the frozen reading must not.
        let t = sim.time_us as f64 * 1e-6;
        sim.external_wrench[2] = if t > 2.75 {
            20.0 * (6.0 * (t - 2.75)).sin()
        } else {
            0.0
        };
        sim.advance(4000);
        for m in emitted(&mut session, &sim) {
            match m {
                MavMessage::HIL_SENSOR(s) if s.fields_updated.bits() & 0x200 != 0 => {
                    rows.push((sim.time_us, s.abs_pressure, s.xacc, 0))
                }
                MavMessage::DISTANCE_SENSOR(d) => range.push((sim.time_us, d.current_distance)),
                _ => {}
            }
        }
    }
    let at = |t: u64| *rows.iter().find(|r| r.0 >= t).unwrap();
    // 50 Pa/s for 0.5 s: 0.25 hPa above what the water gives (the boat barely moves).
    let ramp = at(1_500_000).1 - at(500_000).1;
    assert!((ramp - 0.25).abs() < 0.02, "{ramp} hPa");
    assert!(
        (at(2_500_000).1 - at(500_000).1).abs() < 0.02,
        "drift gone at 2 s"
    );
    let frozen: Vec<f32> = rows
        .iter()
        .filter(|r| (3_000_000..4_000_000).contains(&r.0))
        .map(|r| r.1)
        .collect();
    assert!(frozen.windows(2).all(|w| w[0] == w[1]), "held");
    let moving: Vec<f32> = rows
        .iter()
        .filter(|r| (4_000_000..4_500_000).contains(&r.0))
        .map(|r| r.1)
        .collect();
    assert!(moving.windows(2).any(|w| w[0] != w[1]), "free again");
    let bias = at(1_500_000).2 - at(500_000).2;
    assert!((bias - 0.3).abs() < 0.01, "{bias} m/s²");
    for (t, r) in range {
        assert_eq!(r == 5001, (1_000_000..2_000_000).contains(&t), "{t}: {r}");
    }
}

#[test]
fn a_dropped_hil_sensor_set_sends_nothing_and_counts() {
    let (mut sim, mut session) = boat_session(&["link:drop=0.25@1:3"]);
    let mut empty = Vec::new();
    while sim.time_us < 4_000_000 {
        sim.advance(4000);
        let n = emitted(&mut session, &sim).len();
        if n == 0 {
            empty.push(sim.time_us);
        }
    }
    assert!(empty.iter().all(|t| (1_000_000..3_000_000).contains(t)));
    // 500 sets in the window, a quarter dropped: σ ≈ 9.7, within 4σ.
    assert!((85..=165).contains(&empty.len()), "{}", empty.len());
    assert_eq!(session.stats.sensor_sets_dropped as usize, empty.len());
}

/// ArduPilot as SIM_JSON behaves: each frame until it is answered (a frame without a reply is
/// sent again), at 400 Hz with the forward pattern. Returns the replies by frame, the number
/// of packets sent and the simulation.
fn ardupilot(faults: &[&str], seed: u64, frames: u32) -> (Vec<String>, u64, Simulation) {
    let mut sim = rov();
    let p = plan(&sim, faults).with_seed(seed);
    sim.set_faults(p);
    let mut link = ArduPilotLink::new();
    let from: SocketAddr = "127.0.0.1:5501".parse().unwrap();
    let pwm = [1380u16, 1380, 1620, 1620, 1500, 1500];
    let mut replies = Vec::new();
    let mut packets = 0;
    for frame in 0..frames {
        loop {
            packets += 1;
            let packet = encode_servo_packet(400, frame, &pwm);
            let (reply, _) = link.handle(&packet, from, &mut sim).unwrap();
            if let Some(r) = reply {
                replies.push(String::from_utf8_lossy(r).into_owned());
                break;
            }
            assert!(packets < 10 * u64::from(frames), "never answered");
        }
    }
    assert_eq!(link.stats.dropped, packets - u64::from(frames));
    (replies, packets, sim)
}

#[test]
fn link_drop_on_the_json_link_drops_that_fraction_and_the_run_goes_on() {
    let frames = 8000;
    let (replies, packets, sim) = ardupilot(&["link:drop=0.1@0"], 3, frames);
    let dropped = packets - u64::from(frames);
    let fraction = dropped as f64 / packets as f64;
    // σ = √(0.1 · 0.9 / 8900) ≈ 0.0032: within 4σ.
    assert!(
        (fraction - 0.1).abs() < 0.013,
        "{dropped} of {packets}: {fraction}"
    );
    // Every frame was stepped once: 8000 frames of 2.5 ms.
    assert_eq!(sim.time_us, u64::from(frames - 1) * 2500);
    assert_eq!(ap_field(replies.last().unwrap(), "timestamp")[0], 19.9975);
    // The same seed drops the same replies; another drops others. The physics is the same.
    let (again, packets_again, _) = ardupilot(&["link:drop=0.1@0"], 3, frames);
    assert_eq!((&again, packets_again), (&replies, packets));
    let (other, packets_other, _) = ardupilot(&["link:drop=0.1@0"], 4, frames);
    assert_ne!(packets_other, packets);
    assert_eq!(other, replies);
    // Only inside its window.
    let (_, packets, _) = ardupilot(&["link:drop=0.3@5:10"], 3, frames);
    let dropped = (packets - u64::from(frames)) as f64;
    // 2000 frames in the window: 2000 · 0.3/0.7 ≈ 857 resends expected.
    assert!((dropped - 857.0).abs() < 100.0, "{dropped}");
}

#[test]
fn link_latency_on_the_json_link_gives_the_vehicle_as_it_was() {
    let (healthy, _, _) = ardupilot(&[], 1, 1200);
    let (late, _, _) = ardupilot(&["link:latency=0.1@1"], 1, 1200);
    let field = |r: &str, k: &str| ap_field(r, k);
    for f in 0..1200usize {
        assert_eq!(
            field(&late[f], "timestamp"),
            field(&healthy[f], "timestamp")
        );
        // 0.1 s is 40 frames at 400 Hz; the fault begins with frame 400 (t = 1 s).
        let source = if f >= 400 { f - 40 } else { f };
        for key in ["position", "velocity", "quaternion", "gyro", "accel_body"] {
            assert_eq!(
                field(&late[f], key),
                field(&healthy[source], key),
                "{key} at {f}"
            );
        }
    }
    assert!(
        field(&healthy[1199], "position")[0] > field(&healthy[1159], "position")[0] + 0.01,
        "moving, so the delay shows"
    );
}

#[test]
fn the_battery_sags_as_a_long_run_draws_its_charge() {
    // Full ahead on the four horizontal thrusters, for two minutes.
    let full_ahead = |sim: &mut Simulation| {
        for (i, c) in [-1.0, -1.0, 1.0, 1.0].iter().enumerate() {
            sim.set_command(i, *c);
        }
    };
    let mut sim = rov();
    full_ahead(&mut sim);
    let b = sim.vehicle.battery.unwrap();
    assert_eq!(b.capacity_ah, Some(15.0));
    let mut drawn_ah = 0.0;
    let mut volts = Vec::new();
    for s in 0..120 {
        for _ in 0..1000 {
            drawn_ah += sim.drive().current * 1e-3 / 3600.0;
            sim.step();
        }
        if s % 20 == 19 {
            volts.push(sim.drive().voltage);
        }
    }
    assert!((sim.charge_used_ah - drawn_ah).abs() < 1e-12);
    assert!(
        drawn_ah > 0.5,
        "four thrusters at full for two minutes: {drawn_ah} Ah"
    );
    assert!(
        volts.windows(2).all(|w| w[1] < w[0]),
        "falls with time: {volts:?}"
    );
    // The open-circuit voltage on the file's straight line: 16 V to 12 V over 15 Ah.
    let ocv = b.open_circuit_voltage_after(sim.charge_used_ah);
    assert!((ocv - (16.0 - 4.0 * drawn_ah / 15.0)).abs() < 1e-12);
    let load = sim.drive().current;
    assert!((sim.drive().voltage - (ocv - 0.015 * load)).abs() < 1e-9);
    // Without a capacity, the same run ends at the voltage it started with.
    let mut fresh = rov();
    fresh.vehicle.battery.as_mut().unwrap().capacity_ah = None;
    full_ahead(&mut fresh);
    fresh.advance(20_000_000);
    let v20 = fresh.drive().voltage;
    fresh.advance(100_000_000);
    assert!((fresh.drive().voltage - v20).abs() < 1e-6);
    assert!(fresh.drive().voltage > volts[5] + 0.01);
}

#[test]
fn battery_capacity_is_checked_like_every_other_key() {
    let text = std::fs::read_to_string(repo().join("params/vehicles/bluerov2.toml")).unwrap();
    let path = repo().join("params/vehicles/test.toml");
    let build = |t: &str| {
        let file = marine_sitl::config::parse_vehicle_str(t, &path)?;
        marine_sitl::config::build_vehicle(&file, &path)
    };
    let err = |t: String| build(&t).unwrap_err().to_string();
    let e = err(text.replace("capacity_ah = 15.0", "capacity_ah = -1.0"));
    assert!(
        e.contains("test.toml") && e.contains("battery.capacity_ah: must be positive"),
        "{e}"
    );
    let e = err(text.replace("empty_voltage_v = 12.0", "empty_voltage_v = 17.0"));
    assert!(
        e.contains("battery.empty_voltage_v") && e.contains("below voltage_v (16 V)"),
        "{e}"
    );
    let e = err(text.replace("capacity_ah = 15.0", ""));
    assert!(
        e.contains("means nothing without battery.capacity_ah"),
        "{e}"
    );
    let e = err(text.replace("capacity_ah = 15.0", "capacity_ah = \"lots\""));
    assert!(e.contains("line") && e.contains("capacity_ah"), "{e}");
}

fn marine_sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

#[test]
fn simulate_logs_the_active_faults_in_the_last_column() {
    let out = std::env::temp_dir().join(format!("marine-sitl-faults-{}.csv", std::process::id()));
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/bluerov2.toml",
        "--duration",
        "0.03",
        "--dt",
        "0.003",
        "--every",
        "0.003",
        "--set",
        "motor5=0.5",
        "--fault",
        "motor5:fail@0.01:0.0205",
        "--fault",
        "motor6:efficiency=0.5@0.015",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let mut lines = text.lines();
    assert!(lines
        .next()
        .unwrap()
        .ends_with(",motor5,motor6,zeta,current_n,current_e,wind_speed_rel,wind_angle_rel,faults"));
    let faults: Vec<(String, String)> = lines
        .map(|l| {
            let (rest, faults) = l.rsplit_once(',').unwrap();
            (
                rest.split(',').next().unwrap().to_string(),
                faults.to_string(),
            )
        })
        .collect();
    let expect = |t: &str| match t {
        "0.012000" => "motor5:fail",
        "0.015000" | "0.018000" => "motor5:fail;motor6:efficiency=0.5",
        "0.021000" | "0.024000" | "0.027000" | "0.030000" => "motor6:efficiency=0.5",
        _ => "",
    };
    assert_eq!(faults.len(), 11, "t = 0 … 0.03 s every 3 ms");
    for (t, f) in &faults {
        assert_eq!(f, expect(t), "at {t}");
    }
}

#[test]
fn bad_faults_on_the_command_line_say_what_is_wrong() {
    let stderr = |args: &[&str]| {
        let o = marine_sitl(args);
        assert!(!o.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let sim = |fault: &str| {
        stderr(&[
            "simulate",
            "params/vehicles/bluerov2.toml",
            "--duration",
            "1",
            "--fault",
            fault,
        ])
    };
    let e = sim("motor9:fail@20:40");
    assert!(
        e.contains("--fault motor9:fail@20:40: no actuator named `motor9`; this vehicle has: motor1, motor2, motor3, motor4, motor5, motor6"),
        "{e}"
    );
    let e = sim("motor3:melt@20");
    assert!(
        e.contains("--fault motor3:melt@20: `motor3` has no fault `melt`"),
        "{e}"
    );
    let e = sim("motor1:efficiency=2@10");
    assert!(e.contains("F must be within 0..1"), "{e}");
    let e = sim("motor1:efficiency@10");
    assert!(e.contains("`efficiency` needs a value"), "{e}");
    let e = sim("motor3:fail@40:20");
    assert!(
        e.contains("--fault motor3:fail@40:20: TO 20 s must be after FROM 40 s"),
        "{e}"
    );
    let e = sim("gps:loss@30:60");
    assert!(e.contains("`simulate` has no sensors"), "{e}");
    // The JSON link: ArduPilot makes its own sensors. Refused before anything is bound.
    let e = stderr(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--port",
        "0",
        "--exit-after",
        "5",
        "--fault",
        "gps:loss@30:60",
    ]);
    assert!(
        e.contains("sensor faults act on the MAVLink HIL link"),
        "{e}"
    );
}

#[test]
fn run_tells_when_each_fault_starts_and_ends() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            "params/vehicles/bluerov2.toml",
            "--port",
            "0",
            "--exit-after",
            "20",
            "--fault",
            "motor1:fail@0.5:1",
            "--fault",
            "link:latency=0.05@0.25",
        ])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = address_in(&first);
    let ap = FakeArduPilot::new(addr);
    for f in 0..=600 {
        ap.exchange(400, f, &[1380, 1380, 1620, 1620, 1500, 1500]);
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let text: Vec<String> = lines.map_while(Result::ok).collect();
    let has = |s: &str| text.iter().any(|l| l.contains(s));
    assert!(has("fault planned: motor1 fail 0.5–1 s"), "{text:?}");
    assert!(
        has("fault planned: link latency=0.05 from 0.25 s"),
        "{text:?}"
    );
    assert!(
        has("t 0.250 s: fault starts: link latency=0.05"),
        "{text:?}"
    );
    assert!(has("t 0.500 s: fault starts: motor1 fail"), "{text:?}");
    assert!(has("t 1.000 s: fault ends: motor1 fail"), "{text:?}");
}

#[test]
fn hil_lockstep_goes_on_through_dropped_sensor_sets() {
    use marine_sitl::link::hil_runner::ClockOptions;
    use marine_sitl::link::transport::LinkSpec;
    use std::time::{Duration, Instant};

    let mut sim = Simulation::new(load("asv_twin.toml"), 1000);
    sim.set_faults(plan(&sim, &["link:drop=0.5@0"]));
    let sensors = SensorSuite::for_vehicle(&sim.vehicle, None).unwrap();
    let session = HilSession::new(sensors, sim.vehicle.kind, 1_700_000_000_000_000);
    let clock = ClockOptions {
        speedup: None,
        lockstep_timeout: Duration::from_millis(5),
        ..ClockOptions::default()
    };
    let run = HilRun::start(sim, session, LinkSpec::UdpIn("127.0.0.1:0".into()), clock);
    let to = run.addr.unwrap();
    // PX4's side: answer every HIL_SENSOR with lockstep actuator controls.
    let px4 = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    px4.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let controls = |seq: u8| {
        let msg = MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
            flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
            ..Default::default()
        });
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        let mut bytes = Vec::new();
        mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, header, &msg).unwrap();
        bytes
    };
    px4.send_to(&controls(0), to).unwrap();
    let started = Instant::now();
    let mut buf = [0u8; 8192];
    let mut seq = 1u8;
    while started.elapsed() < Duration::from_millis(1500) {
        let Ok((n, _)) = px4.recv_from(&mut buf) else {
            continue;
        };
        let mut reader = mavlink::MavlinkReader::new(std::io::Cursor::new(buf[..n].to_vec()));
        while let Ok((_, m)) = reader.read_any_message::<MavMessage>() {
            if matches!(m, MavMessage::HIL_SENSOR(_)) {
                px4.send_to(&controls(seq), to).unwrap();
                seq = seq.wrapping_add(1);
            }
        }
    }
    let (sim, stats) = run.finish();
    assert!(
        stats.sensor_messages > 100,
        "the simulation kept stepping: {stats:?}"
    );
    let fraction = stats.sensor_sets_dropped as f64 / stats.sensor_messages as f64;
    assert!((0.3..0.7).contains(&fraction), "{fraction}: {stats:?}");
    assert!(
        stats.lockstep_timeouts >= stats.sensor_sets_dropped / 2,
        "a dropped set is waited for, boundedly: {stats:?}"
    );
    assert!(sim.time_us >= 4000 * stats.sensor_messages);
}
