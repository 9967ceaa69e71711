//! The catalogue against Fossen's PythonVehicleSimulator (tests/reference/pvs_*.csv).
//!
//! The reference integrates with semi-implicit Euler at 20 ms; we use RK4, at 1 ms and at the
//! step `simulate` takes by default (`recommended_dt`, 50 ms for both vehicles, samples between
//! steps from RK4's continuous extension, as `simulate`'s rows). Each test runs both: each must
//! pass the issue's tolerance against the reference, and the two must differ from each other
//! by less than that tolerance. We take the reference's parameters and
//! physics and never tune to its outcome.

mod common;
use common::*;
use marine_sitl::stability::recommended_dt;
use marine_sitl::vehicle::SimState;
use marine_sitl::{Simulation, Vehicle};

/// The steps every comparison runs at (µs): 1 ms, and the vehicle's recommended step.
fn steps(vehicle: &Vehicle) -> [u64; 2] {
    [1000, recommended_dt(vehicle).unwrap().dt_us]
}

/// Runs `sim` to `end_us` as `simulate` does: the commands set by `set(t)` at each step's
/// start, steps ending at the `edges` where they change (s) and at `end_us`, and `sample`
/// given the state at every multiple of `every_us` — between steps from RK4's continuous
/// extension of the step they fall in.
fn drive(
    sim: &mut Simulation,
    end_us: u64,
    every_us: u64,
    edges: &[f64],
    mut set: impl FnMut(f64, &mut Simulation),
    mut sample: impl FnMut(u64, &SimState),
) {
    let dt_us = sim.dt_us;
    let edges_us: Vec<u64> = edges.iter().map(|t| (t * 1e6).round() as u64).collect();
    let mut next_sample = 0;
    loop {
        // Divided, not multiplied by 1e-6: the quotient is correctly rounded, so a step at
        // 30.02 s is at the `30.02` of a window, at any step.
        set(sim.time_us as f64 / 1e6, sim);
        if next_sample == sim.time_us {
            sample(sim.time_us, &sim.state);
            next_sample += every_us;
        }
        if sim.time_us >= end_us {
            break;
        }
        let mut until = (sim.time_us + dt_us).min(end_us);
        for e in &edges_us {
            if *e > sim.time_us && *e < until {
                until = *e;
            }
        }
        sim.advance(until - sim.time_us);
        assert!(sim.blow_up().is_none(), "{:?}", sim.blow_up());
        while next_sample < sim.time_us {
            sample(next_sample, &sim.state_at(next_sample).unwrap());
            next_sample += every_us;
        }
    }
}

/// A quantity of one run at both steps against the reference: each within `tol` of it
/// (relative to |reference|), and the two within `tol` of each other, so the recommended step
/// changes the result by less than the comparison allows.
fn both_within(what: &str, at: [f64; 2], reference: f64, tol: f64, dt_us: [u64; 2]) {
    let scale = reference.abs();
    for (v, dt) in at.iter().zip(dt_us) {
        let off = (v - reference) / scale;
        println!(
            "  {what} at {dt} µs: {v:.5} (reference {reference:.5}, {:+.3}%)",
            off * 100.0
        );
        assert!(
            off.abs() < tol,
            "{what} at {dt} µs: {v} against the reference {reference}: off by {:.3}%, tolerance {:.2}%",
            off * 100.0,
            tol * 100.0
        );
    }
    let diff = (at[1] - at[0]) / scale;
    println!(
        "  {what}: {} µs − {} µs = {:+.3e} ({:+.2e}% of the reference; tolerance {:.2}%)",
        dt_us[1],
        dt_us[0],
        at[1] - at[0],
        diff * 100.0,
        tol * 100.0
    );
    assert!(
        diff.abs() < tol,
        "{what}: {} at {} µs against {} at {} µs differ by {:.3}% of the reference {reference}, more than the tolerance {:.2}%",
        at[1],
        dt_us[1],
        at[0],
        dt_us[0],
        diff * 100.0,
        tol * 100.0
    );
}

/// Runs a vehicle with per-actuator commands as a function of time, changing at `edges`
/// (s); returns (t, x, y, u) sampled every 20 ms, as the reference rows are.
fn run(
    vehicle: Vehicle,
    dt_us: u64,
    duration_s: f64,
    edges: &[f64],
    commands: impl Fn(f64) -> Vec<f64>,
) -> Vec<[f64; 4]> {
    let mut sim = Simulation::new(vehicle, dt_us);
    let mut out = Vec::new();
    let end = (duration_s * 1e6) as u64;
    let set = |t: f64, sim: &mut Simulation| {
        for (i, c) in commands(t).into_iter().enumerate() {
            sim.set_command(i, c);
        }
    };
    drive(&mut sim, end, 20_000, edges, set, |t_us, s| {
        let b = &s.body;
        out.push([
            t_us as f64 / 1e6,
            b.position_ned.x,
            b.position_ned.y,
            b.velocity_body.x,
        ]);
    });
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
    let dt = steps(&reference_otter());
    let last = dt.map(|dt| {
        let ours = run(reference_otter(), dt, 100.0, &[], |_| vec![c, c]);
        let last = *ours.last().unwrap();
        assert!((last[0] - 100.0).abs() < 1e-9);
        last
    });
    let (u_ref, x_ref) = (reference.at("u", 100.0), reference.at("x", 100.0));
    println!("otter (with the reference's payload quirks) n=100:");
    both_within("u(100 s)", last.map(|l| l[3]), u_ref, 0.005, dt);
    both_within("x(100 s)", last.map(|l| l[1]), x_ref, 0.01, dt);
}

#[test]
fn the_catalogue_otter_differs_from_the_reference_by_its_payload_push_alone() {
    // Without the reference's double-counted payload, nothing but thrust and surge damping
    // acts along x at a steady straight run: u = 2·k·n²/X_u exactly.
    let straight = RefTrajectory::read(&reference("pvs_otter_n100_100.csv"));
    let n = 100.0;
    let c = n / n_max("otter.toml");
    let v = load("otter.toml");
    let dt = steps(&v);
    let u = dt.map(|dt| {
        run(load("otter.toml"), dt, 100.0, &[], |_| vec![c, c])
            .last()
            .unwrap()[3]
    });
    let x_u = v.marine().unwrap().damping.linear[(0, 0)];
    let analytic = 2.0 * 0.01108 * n * n / x_u;
    let u_ref = straight.at("u", 100.0);
    println!(
        "catalogue otter n=100: u {:.4} (T/X_u {analytic:.4}; reference {u_ref:.4}, {:+.2}%)",
        u[0],
        100.0 * (u[0] - u_ref) / u_ref
    );
    both_within("u(100 s) against T/X_u", u, analytic, 1e-4, dt);
    // And the reference's own creep at rest is what its quirks make: x(30 s) = 2.378 m.
    let x30_ref = RefTrajectory::read(&reference("pvs_otter_stepInput.csv")).at("x", 30.0);
    let dt = steps(&reference_otter());
    let x30 = dt.map(|dt| {
        run(reference_otter(), dt, 30.0, &[], |_| vec![0.0, 0.0])
            .last()
            .unwrap()[1]
    });
    println!("reference otter at rest:");
    both_within("x(30 s)", x30, x30_ref, 0.02, dt);
}

#[test]
fn otter_step_input_follows_the_reference_path() {
    let reference = RefTrajectory::read(&reference("pvs_otter_stepInput.csv"));
    let n = n_max("otter.toml");
    // Reference: n = [80, 120] rad/s for 30 < t < 100 s (its first step with thrust is at
    // t = 30.02 s), else 0; 120 rad/s is beyond n_max and saturates.
    let dt = steps(&reference_otter());
    let ours = dt.map(|dt| {
        run(reference_otter(), dt, 200.0, &[30.02, 100.0], |t| {
            if (30.02..100.0).contains(&t) {
                vec![80.0 / n, 120.0 / n]
            } else {
                vec![0.0, 0.0]
            }
        })
    });
    let (ti, xi, yi) = (reference.col("t"), reference.col("x"), reference.col("y"));
    // Position RMS over the reference's rows of run `a` against `b` (None: the reference).
    let rms_against = |a: &[[f64; 4]], b: Option<&[[f64; 4]]>| {
        let mut sum_sq = 0.0;
        let mut count = 0;
        for row in &reference.rows {
            let k = (row[ti] / 0.02).round() as usize;
            if k >= a.len() {
                break;
            }
            let (bx, by) = match b {
                Some(b) => (b[k][1], b[k][2]),
                None => (row[xi], row[yi]),
            };
            let (dx, dy) = (a[k][1] - bx, a[k][2] - by);
            sum_sq += dx * dx + dy * dy;
            count += 1;
        }
        (sum_sq / count as f64).sqrt()
    };
    let mut path = 0.0;
    for w in reference.rows.windows(2) {
        path += ((w[1][xi] - w[0][xi]).powi(2) + (w[1][yi] - w[0][yi]).powi(2)).sqrt();
    }
    for (o, dt) in ours.iter().zip(dt) {
        let rms = rms_against(o, None);
        println!(
            "otter step input at {dt} µs: position error RMS {rms:.3} m over a {path:.1} m path ({:.3}%)",
            100.0 * rms / path
        );
        assert!(
            rms < 0.02 * path,
            "at {dt} µs: RMS {rms} m vs path {path} m"
        );
    }
    let between = rms_against(&ours[1], Some(&ours[0]));
    paths_agree("otter step input", dt, between, path);
}

#[test]
fn remus100_straight_at_1525_rpm_matches_the_reference() {
    let reference = RefTrajectory::read(&reference("pvs_remus100_straight_1525rpm.csv"));
    let dt = steps(&load("remus100.toml"));
    let last = dt.map(|dt| {
        *run(load("remus100.toml"), dt, 100.0, &[], |_| {
            vec![1.0, 0.0, 0.0]
        })
        .last()
        .unwrap()
    });
    let (u_ref, x_ref) = (reference.at("u", 100.0), reference.at("x", 100.0));
    println!("remus100 1525 rpm:");
    both_within(
        "steady surge u(100 s)",
        last.map(|l| l[3]),
        u_ref,
        0.005,
        dt,
    );
    both_within("x(100 s)", last.map(|l| l[1]), x_ref, 0.01, dt);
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
fn run_remus(
    dt_us: u64,
    duration_s: f64,
    start_depth: f64,
    edges: &[f64],
    commands: impl Fn(f64) -> [f64; 3],
) -> Vec<Sample> {
    let mut sim = Simulation::new(load_at("remus100.toml", Some(start_depth)), dt_us);
    let max_rudder = fin_max("rudder");
    let max_stern = fin_max("stern_plane");
    let n_max = n_max("remus100.toml");
    let mut out = Vec::new();
    let end = (duration_s * 1e6).round() as u64;
    let mut psi_prev = 0.0;
    let mut psi_unwrapped = 0.0;
    let set = |t: f64, sim: &mut Simulation| {
        let [rudder, stern, rpm] = commands(t);
        sim.set_command(0, rpm / n_max);
        sim.set_command(1, rudder / max_rudder);
        sim.set_command(2, stern / max_stern);
    };
    drive(&mut sim, end, 100_000, edges, set, |t_us, s| {
        let b = &s.body;
        let e = b.euler();
        psi_unwrapped += marine_sitl::math::unwrap_angle(psi_prev, e.yaw) - psi_prev;
        psi_prev = e.yaw;
        out.push(Sample {
            t: t_us as f64 / 1e6,
            pos: [
                b.position_ned.x,
                b.position_ned.y,
                b.position_ned.z - start_depth,
            ],
            theta: e.pitch,
            psi: psi_unwrapped,
            r: b.rates_body.z,
        });
    });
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
    let dt = remus_steps();
    let ours = dt.map(|dt| {
        run_remus(dt, 200.0, REMUS_START_DEPTH, &[], |_| {
            [rudder_deg.to_radians(), 0.0, rpm]
        })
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
    println!("remus100 rudder {rudder_deg:+}° {rpm} rpm:");
    let r = [steady(&ours[0]), steady(&ours[1])];
    both_within("steady yaw rate (rad/s)", r, steady(&reference), 0.03, dt);
    let d = [diameter(&ours[0]), diameter(&ours[1])];
    both_within("turning diameter (m)", d, diameter(&reference), 0.03, dt);
}

/// The steps the REMUS comparisons run at (its recommended step is the same at any depth).
fn remus_steps() -> [u64; 2] {
    steps(&load_at("remus100.toml", Some(REMUS_START_DEPTH)))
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
    let dt = remus_steps();
    let a = dt.map(|dt| {
        let ours = run_remus(dt, 100.0, REMUS_START_DEPTH, &[], |_| {
            [0.0, stern_deg.to_radians(), rpm]
        });
        at(&ours, 100.0)
    });
    let b = at(&reference, 100.0);
    println!("remus100 stern plane {stern_deg:+}° {rpm} rpm:");
    both_within("depth change (m)", a.map(|s| s.pos[2]), b.pos[2], 0.03, dt);
    both_within("pitch (rad)", a.map(|s| s.theta), b.theta, 0.03, dt);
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
    let schedule = |t: f64| {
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
    };
    let dt = remus_steps();
    let ours = dt.map(|dt| {
        run_remus(
            dt,
            150.0,
            REMUS_START_DEPTH,
            &[20.02, 40.02, 60.0, 80.0, 100.0],
            schedule,
        )
    });
    // Position RMS of `a` against `b` at the reference's times.
    let rms_against = |a: &[Sample], b: &[Sample]| {
        let mut sum_sq = 0.0;
        for r in &reference {
            let (p, q) = (at(a, r.t), at(b, r.t));
            sum_sq += (0..3).map(|i| (p.pos[i] - q.pos[i]).powi(2)).sum::<f64>();
        }
        (sum_sq / reference.len() as f64).sqrt()
    };
    let mut path = 0.0;
    for w in reference.windows(2) {
        path += (0..3)
            .map(|i| (w[1].pos[i] - w[0].pos[i]).powi(2))
            .sum::<f64>()
            .sqrt();
    }
    for (o, dt) in ours.iter().zip(dt) {
        let rms = rms_against(o, &reference);
        let heading_end = (at(o, 150.0).psi - at(&reference, 150.0).psi).to_degrees();
        println!(
            "remus100 rudder/stern steps at 1400 rpm, {dt} µs: position RMS {rms:.3} m over a {path:.1} m path ({:.3}%), heading at 150 s off by {heading_end:+.2}°",
            100.0 * rms / path
        );
        assert!(
            rms < 0.02 * path,
            "at {dt} µs: RMS {rms} m vs path {path} m"
        );
    }
    let between = rms_against(&ours[1], &ours[0]);
    paths_agree("remus100 rudder/stern steps", dt, between, path);
}

/// The path at the recommended step (`dt[1]`) against the one at 1 ms (`dt[0]`): their
/// position RMS must be within the path tests' 2 % tolerance.
fn paths_agree(what: &str, dt: [u64; 2], between: f64, path: f64) {
    println!(
        "{what}: {} µs against {} µs, position RMS {between:.3e} m ({:.2e}% of the path; tolerance 2%)",
        dt[1],
        dt[0],
        100.0 * between / path
    );
    assert!(
        between < 0.02 * path,
        "{what}: {} µs against {} µs: position RMS {between} m over a {path} m path, more than the tolerance 2%",
        dt[1],
        dt[0]
    );
}
