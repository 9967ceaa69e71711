//! The catalogue against Fossen's PythonVehicleSimulator (tests/reference/pvs_*.csv).
//!
//! The reference integrates with semi-implicit Euler at 20 ms; we use RK4 at 1 ms. We take its
//! parameters and physics and never tune to its outcome; the tolerances are the issue's.

mod common;
use common::*;
use marine_sitl::Simulation;

/// Runs a vehicle with per-actuator commands as a function of time; returns (t, x, y, u)
/// sampled every 20 ms, as the reference rows are.
fn run(vehicle: &str, duration_s: f64, commands: impl Fn(f64) -> Vec<f64>) -> Vec<[f64; 4]> {
    let mut sim = Simulation::new(load(vehicle), 1000);
    let mut out = Vec::new();
    let end = (duration_s * 1e6) as u64;
    while sim.time_us <= end {
        let t = sim.time_us as f64 * 1e-6;
        if sim.time_us % 20_000 == 0 {
            let b = &sim.state.body;
            out.push([t, b.position_ned.x, b.position_ned.y, b.velocity_body.x]);
        }
        for (i, c) in commands(t).into_iter().enumerate() {
            sim.set_command(i, c);
        }
        sim.step();
    }
    out
}

fn n_max(vehicle: &str) -> f64 {
    match &load(vehicle).actuators[0].kind {
        marine_sitl::actuators::ActuatorKind::Propeller(p) => p.shaft_speed_max,
        _ => unreachable!(),
    }
}

#[test]
fn otter_at_100_rad_s_matches_the_reference() {
    let reference = RefTrajectory::read(&reference("pvs_otter_n100_100.csv"));
    let c = 100.0 / n_max("otter.toml");
    let ours = run("otter.toml", 100.0, |_| vec![c, c]);
    let last = ours.last().unwrap();
    assert!((last[0] - 100.0).abs() < 1e-9);
    let (u_ref, x_ref) = (reference.at("u", 100.0), reference.at("x", 100.0));
    let (du, dx) = ((last[3] - u_ref) / u_ref, (last[1] - x_ref) / x_ref);
    println!(
        "otter n=100: u {:.4} (ref {u_ref:.4}, {:+.3}%), x {:.3} (ref {x_ref:.3}, {:+.3}%)",
        last[3],
        du * 100.0,
        last[1],
        dx * 100.0
    );
    assert!(du.abs() < 0.005, "u(100 s) off by {:.3}%", du * 100.0);
    assert!(dx.abs() < 0.01, "x(100 s) off by {:.3}%", dx * 100.0);
}

#[test]
fn otter_step_input_follows_the_reference_path() {
    let reference = RefTrajectory::read(&reference("pvs_otter_stepInput.csv"));
    let n = n_max("otter.toml");
    // Reference: n = [80, 120] rad/s for 30 < t < 100 s (its first step with thrust is at
    // t = 30.02 s), else 0; 120 rad/s is beyond n_max and saturates.
    let ours = run("otter.toml", 200.0, |t| {
        if (30.02..100.0).contains(&t) {
            vec![80.0 / n, 120.0 / n]
        } else {
            vec![0.0, 0.0]
        }
    });
    let (ti, xi, yi) = (reference.col("t"), reference.col("x"), reference.col("y"));
    let mut sum_sq = 0.0;
    let mut count = 0;
    let mut path = 0.0;
    let mut prev: Option<(f64, f64)> = None;
    for row in &reference.rows {
        let k = (row[ti] / 0.02).round() as usize;
        if k >= ours.len() {
            break;
        }
        let (dx, dy) = (ours[k][1] - row[xi], ours[k][2] - row[yi]);
        sum_sq += dx * dx + dy * dy;
        count += 1;
        if let Some((px, py)) = prev {
            path += ((row[xi] - px).powi(2) + (row[yi] - py).powi(2)).sqrt();
        }
        prev = Some((row[xi], row[yi]));
    }
    let rms = (sum_sq / count as f64).sqrt();
    println!(
        "otter step input: position error RMS {rms:.3} m over a {path:.1} m path ({:.3}%)",
        100.0 * rms / path
    );
    assert!(rms < 0.02 * path, "RMS {rms} m vs path {path} m");
}

#[test]
fn remus100_straight_at_1525_rpm_matches_the_reference() {
    let reference = RefTrajectory::read(&reference("pvs_remus100_straight_1525rpm.csv"));
    let ours = run("remus100.toml", 100.0, |_| vec![1.0, 0.0, 0.0]);
    let last = ours.last().unwrap();
    let (u_ref, x_ref) = (reference.at("u", 100.0), reference.at("x", 100.0));
    let (du, dx) = ((last[3] - u_ref) / u_ref, (last[1] - x_ref) / x_ref);
    println!(
        "remus100 1525 rpm: u {:.4} (ref {u_ref:.4}, {:+.3}%), x {:.3} (ref {x_ref:.3}, {:+.3}%)",
        last[3],
        du * 100.0,
        last[1],
        dx * 100.0
    );
    assert!(du.abs() < 0.005, "steady surge off by {:.3}%", du * 100.0);
    assert!(dx.abs() < 0.01, "x(100 s) off by {:.3}%", dx * 100.0);
}
