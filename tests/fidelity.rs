//! The catalogue against Fossen's PythonVehicleSimulator (tests/reference/pvs_*.csv).
//!
//! The reference integrates with semi-implicit Euler at 20 ms; we use RK4 at 1 ms. We take its
//! parameters and physics and never tune to its outcome; the tolerances are the issue's.

mod common;
use common::*;
use marine_sitl::{Simulation, Vehicle};

/// Runs a vehicle with per-actuator commands as a function of time; returns (t, x, y, u)
/// sampled every 20 ms, as the reference rows are.
fn run(vehicle: Vehicle, duration_s: f64, commands: impl Fn(f64) -> Vec<f64>) -> Vec<[f64; 4]> {
    let mut sim = Simulation::new(vehicle, 1000);
    let mut out = Vec::new();
    let end = (duration_s * 1e6) as u64;
    while sim.time_us <= end {
        let t = sim.time_us as f64 * 1e-6;
        if sim.time_us.is_multiple_of(20_000) {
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

/// otter.py's Otter (c717e073): the catalogue's with the reference's choices put back (see
/// otter.toml): the payload's weight counted a second time on top of hydrostatics linearised
/// about the equilibrium that already carries it, the heave restoring force along the
/// body's z axis, so that on the trimmed hull part of that weight pushes the craft forward,
/// and the Munk moment in yaw.
fn reference_otter() -> Vehicle {
    let text = std::fs::read_to_string(repo().join("params/vehicles/otter.toml")).unwrap();
    let zeroed = "added_mass_coriolis_zeroed = [[5, 0], [0, 5], [5, 1], [1, 5]]";
    assert!(text.contains(zeroed));
    let text = text.replace(zeroed, "").replace(
        "[hydrostatics]\n",
        "[hydrostatics]\nheave_force = \"body_axis\"\n",
    ) + "\n[[hydrostatics.unbalanced_weights]]\nmass_kg = 25.0\nposition_m = [0.05, 0.0, -0.35]\n";
    vehicle_from_str(&text)
}

#[test]
fn otter_at_100_rad_s_matches_the_reference() {
    let reference = RefTrajectory::read(&reference("pvs_otter_n100_100.csv"));
    let c = 100.0 / n_max("otter.toml");
    let ours = run(reference_otter(), 100.0, |_| vec![c, c]);
    let last = ours.last().unwrap();
    assert!((last[0] - 100.0).abs() < 1e-9);
    let (u_ref, x_ref) = (reference.at("u", 100.0), reference.at("x", 100.0));
    let (du, dx) = ((last[3] - u_ref) / u_ref, (last[1] - x_ref) / x_ref);
    println!(
        "otter (with the reference's payload quirks) n=100: u {:.4} (ref {u_ref:.4}, {:+.3}%), x {:.3} (ref {x_ref:.3}, {:+.3}%)",
        last[3],
        du * 100.0,
        last[1],
        dx * 100.0
    );
    assert!(du.abs() < 0.005, "u(100 s) off by {:.3}%", du * 100.0);
    assert!(dx.abs() < 0.01, "x(100 s) off by {:.3}%", dx * 100.0);
}

#[test]
fn the_catalogue_otter_differs_from_the_reference_by_its_payload_push_alone() {
    // Without the reference's double-counted payload, nothing but thrust and surge damping
    // acts along x at a steady straight run: u = 2·k·n²/X_u exactly.
    let straight = RefTrajectory::read(&reference("pvs_otter_n100_100.csv"));
    let n = 100.0;
    let c = n / n_max("otter.toml");
    let ours = run(load("otter.toml"), 100.0, |_| vec![c, c]);
    let u = ours.last().unwrap()[3];
    let v = load("otter.toml");
    let x_u = v.marine().unwrap().damping.linear[(0, 0)];
    let analytic = 2.0 * 0.01108 * n * n / x_u;
    let u_ref = straight.at("u", 100.0);
    println!(
        "catalogue otter n=100: u {u:.4} (T/X_u {analytic:.4}; reference {u_ref:.4}, {:+.2}%)",
        100.0 * (u - u_ref) / u_ref
    );
    assert!(
        (u - analytic).abs() / analytic < 1e-4,
        "u {u} vs {analytic}"
    );
    // And the reference's own creep at rest is what its quirks make: x(30 s) = 2.378 m.
    let creep = run(reference_otter(), 30.0, |_| vec![0.0, 0.0]);
    let x30 = creep.last().unwrap()[1];
    let x30_ref = RefTrajectory::read(&reference("pvs_otter_stepInput.csv")).at("x", 30.0);
    println!("reference otter at rest: x(30 s) {x30:.3} m (reference {x30_ref:.3} m)");
    assert!((x30 - x30_ref).abs() < 0.02 * x30_ref, "{x30} vs {x30_ref}");
}

#[test]
fn otter_step_input_follows_the_reference_path() {
    let reference = RefTrajectory::read(&reference("pvs_otter_stepInput.csv"));
    let n = n_max("otter.toml");
    // Reference: n = [80, 120] rad/s for 30 < t < 100 s (its first step with thrust is at
    // t = 30.02 s), else 0; 120 rad/s is beyond n_max and saturates.
    let ours = run(reference_otter(), 200.0, |t| {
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
    let ours = run(load("remus100.toml"), 100.0, |_| vec![1.0, 0.0, 0.0]);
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

/// One sample of a run: (t, x, y, z, φ, θ, ψ unwrapped, u, r).
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    pos: [f64; 3],
    theta: f64,
    psi: f64,
    r: f64,
}

/// Runs `remus100.toml` from rest at `start_depth` with commands [rudder rad, stern rad, rpm]
/// as a function of t; samples every 0.1 s with z relative to the start (as the reference
/// rows, which start at z = 0 and have no free surface).
fn run_remus(duration_s: f64, start_depth: f64, commands: impl Fn(f64) -> [f64; 3]) -> Vec<Sample> {
    let mut sim = Simulation::new(load_at("remus100.toml", Some(start_depth)), 1000);
    let max_rudder = fin_max("rudder");
    let max_stern = fin_max("stern_plane");
    let n_max = n_max("remus100.toml");
    let mut out = Vec::new();
    let end = (duration_s * 1e6).round() as u64;
    let mut psi_prev = 0.0;
    let mut psi_unwrapped = 0.0;
    while sim.time_us <= end {
        let t = sim.time_us as f64 * 1e-6;
        if sim.time_us.is_multiple_of(100_000) {
            let b = &sim.state.body;
            let e = b.euler();
            psi_unwrapped += marine_sitl::math::unwrap_angle(psi_prev, e.yaw) - psi_prev;
            psi_prev = e.yaw;
            out.push(Sample {
                t,
                pos: [
                    b.position_ned.x,
                    b.position_ned.y,
                    b.position_ned.z - start_depth,
                ],
                theta: e.pitch,
                psi: psi_unwrapped,
                r: b.rates_body.z,
            });
        }
        let [rudder, stern, rpm] = commands(t);
        sim.set_command(0, rpm / n_max);
        sim.set_command(1, rudder / max_rudder);
        sim.set_command(2, stern / max_stern);
        sim.step();
    }
    out
}

fn fin_max(name: &str) -> f64 {
    let v = load("remus100.toml");
    match &v.actuators[v.actuator_index(name).unwrap()].kind {
        marine_sitl::actuators::ActuatorKind::Fin(f) => f.max_deflection,
        _ => unreachable!(),
    }
}

/// The reference's rows as samples.
fn reference_samples(file: &str) -> Vec<Sample> {
    let r = RefTrajectory::read(&reference(file));
    let c = |n: &str| r.col(n);
    let (t, x, y, z, th, ps, rr) = (c("t"), c("x"), c("y"), c("z"), c("theta"), c("psi"), c("r"));
    r.rows
        .iter()
        .map(|row| Sample {
            t: row[t],
            pos: [row[x], row[y], row[z]],
            theta: row[th],
            psi: row[ps],
            r: row[rr],
        })
        .collect()
}

/// Kåsa's algebraic least-squares circle through the (x, y) points: its diameter.
fn circle_diameter(points: &[[f64; 2]]) -> f64 {
    // Solve min Σ (x² + y² + D·x + E·y + F)² by the normal equations.
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for p in points {
        let row = nalgebra::Vector3::new(p[0], p[1], 1.0);
        let rhs = -(p[0] * p[0] + p[1] * p[1]);
        a += row * row.transpose();
        b += row * rhs;
    }
    let s = a.lu().solve(&b).expect("points on a circle");
    let (cx, cy) = (-s[0] / 2.0, -s[1] / 2.0);
    2.0 * (cx * cx + cy * cy - s[2]).sqrt()
}

fn mean_over(samples: &[Sample], from: f64, to: f64, f: impl Fn(&Sample) -> f64) -> f64 {
    let sel: Vec<f64> = samples
        .iter()
        .filter(|s| s.t >= from && s.t <= to)
        .map(f)
        .collect();
    sel.iter().sum::<f64>() / sel.len() as f64
}

fn at(samples: &[Sample], t: f64) -> Sample {
    *samples
        .iter()
        .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
        .unwrap()
}

const REMUS_START_DEPTH: f64 = 40.0;

/// A constant-rudder turning circle against the reference: steady yaw rate and diameter
/// over the last 100 s, within 3 %.
fn remus_turning_circle(file: &str, rudder_deg: f64, rpm: f64) {
    let reference = reference_samples(file);
    let ours = run_remus(200.0, REMUS_START_DEPTH, |_| {
        [rudder_deg.to_radians(), 0.0, rpm]
    });
    let steady = |s: &[Sample]| mean_over(s, 100.0, 200.0, |x| x.r);
    let diameter = |s: &[Sample]| {
        let pts: Vec<[f64; 2]> = s
            .iter()
            .filter(|x| x.t >= 100.0)
            .map(|x| [x.pos[0], x.pos[1]])
            .collect();
        circle_diameter(&pts)
    };
    let (r_ours, r_ref) = (steady(&ours), steady(&reference));
    let (d_ours, d_ref) = (diameter(&ours), diameter(&reference));
    let (dr, dd) = ((r_ours - r_ref) / r_ref, (d_ours - d_ref) / d_ref);
    println!(
        "remus100 rudder {rudder_deg:+}° {rpm} rpm: yaw rate {r_ours:.5} rad/s (ref {r_ref:.5}, {:+.2}%), turning diameter {d_ours:.2} m (ref {d_ref:.2}, {:+.2}%)",
        dr * 100.0,
        dd * 100.0
    );
    assert!(dr.abs() < 0.03, "steady yaw rate off by {:.2}%", dr * 100.0);
    assert!(
        dd.abs() < 0.03,
        "turning diameter off by {:.2}%",
        dd * 100.0
    );
}

#[test]
fn remus100_turning_circle_to_port_at_1300_rpm_matches_the_reference() {
    remus_turning_circle("pvs_remus100_rudder-6_1300rpm.csv", -6.0, 1300.0);
}

#[test]
fn remus100_slow_turning_circle_to_starboard_at_1000_rpm_matches_the_reference() {
    remus_turning_circle("pvs_remus100_rudder+5_1000rpm.csv", 5.0, 1000.0);
}

/// A constant stern-plane run against the reference: depth change and pitch after 100 s,
/// within 3 %.
fn remus_stern_plane_run(file: &str, stern_deg: f64, rpm: f64) {
    let reference = reference_samples(file);
    let ours = run_remus(100.0, REMUS_START_DEPTH, |_| {
        [0.0, stern_deg.to_radians(), rpm]
    });
    let (a, b) = (at(&ours, 100.0), at(&reference, 100.0));
    let (dz, dth) = (
        (a.pos[2] - b.pos[2]) / b.pos[2],
        (a.theta - b.theta) / b.theta,
    );
    println!(
        "remus100 stern plane {stern_deg:+}° {rpm} rpm: depth change {:.3} m (ref {:.3}, {:+.2}%), pitch {:.4} rad (ref {:.4}, {:+.2}%)",
        a.pos[2],
        b.pos[2],
        dz * 100.0,
        a.theta,
        b.theta,
        dth * 100.0
    );
    assert!(dz.abs() < 0.03, "depth change off by {:.2}%", dz * 100.0);
    assert!(dth.abs() < 0.03, "pitch off by {:.2}%", dth * 100.0);
}

#[test]
fn remus100_dive_on_the_stern_plane_at_1525_rpm_matches_the_reference() {
    remus_stern_plane_run("pvs_remus100_stern+4_1525rpm.csv", 4.0, 1525.0);
}

#[test]
fn remus100_slow_climb_at_1100_rpm_matches_the_reference() {
    remus_stern_plane_run("pvs_remus100_stern-3_1100rpm.csv", -3.0, 1100.0);
}

#[test]
fn remus100_rudder_and_stern_plane_steps_follow_the_reference_path() {
    // The reference's schedule (its stepInput): rudder +8° for 20 < t < 60 s, −8° for
    // 60 ≤ t < 100 s; stern plane −3° for 40 < t < 80 s; 1400 rpm. Its commands change at the
    // first 20 ms step inside each window: 20.02, 40.02, 60.00, 80.00, 100.00 s.
    let reference = reference_samples("pvs_remus100_rudder_stern_steps.csv");
    let ours = run_remus(150.0, REMUS_START_DEPTH, |t| {
        let rudder: f64 = if (20.02..60.0).contains(&t) {
            8.0
        } else if (60.0..100.0).contains(&t) {
            -8.0
        } else {
            0.0
        };
        let stern: f64 = if (40.02..80.0).contains(&t) {
            -3.0
        } else {
            0.0
        };
        [rudder.to_radians(), stern.to_radians(), 1400.0]
    });
    let mut sum_sq = 0.0;
    let mut path = 0.0;
    for (k, b) in reference.iter().enumerate() {
        let a = at(&ours, b.t);
        sum_sq += (0..3).map(|i| (a.pos[i] - b.pos[i]).powi(2)).sum::<f64>();
        if k > 0 {
            let p = reference[k - 1].pos;
            path += (0..3)
                .map(|i| (b.pos[i] - p[i]).powi(2))
                .sum::<f64>()
                .sqrt();
        }
    }
    let rms = (sum_sq / reference.len() as f64).sqrt();
    let heading_end = (at(&ours, 150.0).psi - at(&reference, 150.0).psi).to_degrees();
    println!(
        "remus100 rudder/stern steps at 1400 rpm: position RMS {rms:.3} m over a {path:.1} m path ({:.3}%), heading at 150 s off by {heading_end:+.2}°",
        100.0 * rms / path
    );
    assert!(rms < 0.02 * path, "RMS {rms} m vs path {path} m");
}
