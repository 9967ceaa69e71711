//! Soak: the BlueROV2 Heavy at 1 kHz for a long stretch of simulated time under commands
//! that never settle, holding what must hold however long it runs — the attitude quaternion
//! of unit norm, the kinetic energy under what the thrusters can put in against the damping,
//! no NaN, the same final state bit for bit on a second run — and no heap allocation in the
//! step loop (a counting allocator wraps the system's in this test binary).
//!
//! `cargo test --test soak` runs 5 simulated minutes (twice, for the bit-for-bit check); the
//! full hour is `cargo test --release --test soak -- --ignored --nocapture`, which prints
//! its figures.

mod common;
use common::counting::{allocations, Counting};
use common::*;
use marine_sitl::actuators::allocation::allocation_matrix;
use marine_sitl::link::ardupilot::{encode_servo_packet, ArduPilotLink};
use marine_sitl::physics::BodyState;
use marine_sitl::sim::{Simulation, DEFAULT_DT_US};
use marine_sitl::vehicle::SimState;
use nalgebra::{Matrix6, Vector6};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn heavy() -> marine_sitl::Vehicle {
    marine_sitl::config::load_vehicle(&repo().join("params/vehicles/bluerov2_heavy.toml")).unwrap()
}

/// Commands that never settle: each thruster on a sine of its own period (7 to 23 s, so the
/// pattern does not repeat within the hour), reversed in sign every 97 s, with a full-power
/// burst of 2 s every minute. Vertical thrusters (5–8) at half amplitude: a T200 pushes less
/// in reverse than forward, so the ROV wanders from the surface down to the seafloor (10 m)
/// and back, and the soak goes through breaching and seafloor contact too.
fn command(i: usize, t: f64) -> f64 {
    let period = 7.0 + 2.3 * i as f64;
    let phase = 0.7 * i as f64;
    let sign = if ((t / 97.0) as u64).is_multiple_of(2) {
        1.0
    } else {
        -1.0
    };
    let amplitude = if i >= 4 { 0.4 } else { 0.8 };
    let burst = if t % 60.0 < 2.0 && i < 4 { 1.0 } else { 0.0 };
    (sign * amplitude * (2.0 * std::f64::consts::PI * t / period + phase).sin() + burst)
        .clamp(-1.0, 1.0)
}

/// A bound on the kinetic energy from the thrusters' full thrust and the damping: in each
/// degree of freedom, the terminal speed under every thruster pushing its most in it (plus
/// the restoring force's most) against that DOF's linear and quadratic damping; the energy
/// ½·|ν*|ᵀ·|M|·|ν*| at all those speeds at once; twice that for transients.
fn energy_bound(v: &marine_sitl::Vehicle) -> f64 {
    let body = v.marine().unwrap();
    let env = &v.environment;
    let voltage = v
        .battery
        .map_or(v.fixed_voltage, |b| b.open_circuit_voltage);
    let columns = allocation_matrix(&v.actuators);
    let mut tau_max = Vector6::zeros();
    for (a, c) in v.actuators.iter().zip(&columns) {
        let thrust = a
            .target(1.0, voltage)
            .abs()
            .max(a.target(-1.0, voltage).abs());
        tau_max += c.column.abs() * thrust;
    }
    let (w, b) = (body.weight(env), body.buoyancy(env));
    let restoring = (w - b).abs() + w * body.r_g.norm() + b * body.r_b.norm();
    let mut nu_star = Vector6::zeros();
    for i in 0..6 {
        let f = tau_max[i] + restoring;
        let (dl, dq) = (body.damping.linear[(i, i)], body.damping.quadratic[i]);
        assert!(dl > 0.0 || dq > 0.0, "DOF {i} has no damping: no bound");
        // dq·v² + dl·v = f
        nu_star[i] = if dq > 0.0 {
            (-dl + (dl * dl + 4.0 * dq * f).sqrt()) / (2.0 * dq)
        } else {
            f / dl
        };
    }
    let m_abs: Matrix6<f64> = body.m_total.abs();
    2.0 * 0.5 * (nu_star.transpose() * m_abs * nu_star)[0]
}

struct SoakResult {
    final_state: SimState,
    max_norm_error: f64,
    max_energy: f64,
    depth_range: (f64, f64),
    steps: u64,
}

fn soak(duration_s: u64) -> SoakResult {
    let vehicle = heavy();
    let n = vehicle.actuators.len();
    let mut sim = Simulation::new(vehicle, DEFAULT_DT_US);
    let body = sim.vehicle.marine().unwrap().clone();
    let steps = duration_s * 1_000_000 / DEFAULT_DT_US;
    let (mut max_norm_error, mut max_energy) = (0.0f64, 0.0f64);
    let mut depth_range = (f64::INFINITY, f64::NEG_INFINITY);
    for _ in 0..steps {
        let t = sim.time_us as f64 * 1e-6;
        for i in 0..n {
            sim.set_command(i, command(i, t));
        }
        sim.step();
        let b: &BodyState = &sim.state.body;
        max_norm_error = max_norm_error.max((b.attitude.norm() - 1.0).abs());
        max_energy = max_energy.max(body.kinetic_energy(b));
        depth_range = (
            depth_range.0.min(b.position_ned.z),
            depth_range.1.max(b.position_ned.z),
        );
    }
    assert!(sim.blow_up().is_none(), "{}", sim.blow_up().unwrap());
    assert_eq!(sim.steps, steps);
    SoakResult {
        final_state: sim.state,
        max_norm_error,
        max_energy,
        depth_range,
        steps,
    }
}

fn bits(s: &SimState) -> Vec<u64> {
    let b = &s.body;
    b.position_ned
        .iter()
        .chain(b.attitude.coords.iter())
        .chain(b.velocity_body.iter())
        .chain(b.rates_body.iter())
        .chain(s.actuators.iter())
        .chain(s.joints.iter())
        .map(|x| x.to_bits())
        .collect()
}

fn check_soak(duration_s: u64) {
    let started = std::time::Instant::now();
    let a = soak(duration_s);
    let wall = started.elapsed().as_secs_f64();
    let bound = energy_bound(&heavy());
    eprintln!(
        "soak {duration_s} s: {} steps in {wall:.1} s; max |‖q‖−1| = {:.2e}; max kinetic energy {:.3} J (bound {:.1} J); depth {:.2}..{:.2} m",
        a.steps, a.max_norm_error, a.max_energy, bound, a.depth_range.0, a.depth_range.1
    );
    assert!(a.max_norm_error < 1e-12, "{}", a.max_norm_error);
    assert!(
        a.max_energy > 0.0 && a.max_energy < bound,
        "{} J against {bound} J",
        a.max_energy
    );
    assert!(bits(&a.final_state)
        .iter()
        .all(|&x| f64::from_bits(x).is_finite()));
    // Within the water column: the seafloor's contact springs hold it (10 m, plus the
    // centimetres a spring of 4 Hz gives under the thrust), the surface lets it breach.
    assert!(
        a.depth_range.0 > -0.5 && a.depth_range.1 < 10.5,
        "{:?}",
        a.depth_range
    );
    let b = soak(duration_s);
    assert_eq!(
        bits(&a.final_state),
        bits(&b.final_state),
        "a second run ended elsewhere"
    );
}

#[test]
fn five_minutes_at_1_khz_stay_sane_and_repeat_bit_for_bit() {
    check_soak(300);
}

#[test]
#[ignore = "the full hour: run with --release -- --ignored"]
fn one_hour_at_1_khz_stays_sane_and_repeats_bit_for_bit() {
    check_soak(3600);
}

#[test]
fn the_energy_bound_is_not_vacuous() {
    // Full forward on the four horizontal thrusters: the ROV reaches its top speed, and the
    // bound stays above it (it is a bound) by less than a hundredfold (it says something).
    let mut sim = Simulation::new(heavy(), DEFAULT_DT_US);
    for i in 0..4 {
        sim.set_command(i, [1.0, 1.0, -1.0, -1.0][i]);
    }
    for _ in 0..20_000 {
        sim.step();
    }
    let body = sim.vehicle.marine().unwrap();
    let e = body.kinetic_energy(&sim.state.body);
    let bound = energy_bound(&sim.vehicle);
    assert!(e > bound / 100.0 && e < bound, "{e} J against {bound} J");
}

#[test]
fn the_step_loop_allocates_nothing() {
    let mut sim = Simulation::new(heavy(), DEFAULT_DT_US);
    let n = sim.vehicle.actuators.len();
    let body = sim.vehicle.marine().unwrap().clone();
    let run = |sim: &mut Simulation, steps: u64| {
        let mut energy = 0.0;
        for _ in 0..steps {
            let t = sim.time_us as f64 * 1e-6;
            for i in 0..n {
                sim.set_command(i, command(i, t));
            }
            sim.step();
            sim.advance(2_500);
            let k = sim.kinematics();
            energy += body.kinetic_energy(&sim.state.body) + k.specific_force_body.z;
        }
        energy
    };
    run(&mut sim, 1_000);
    let before = allocations();
    let e = run(&mut sim, 20_000);
    let during = allocations() - before;
    assert!(e.is_finite());
    assert_eq!(during, 0, "{during} allocations in 20 000 steps");
}

#[test]
fn the_step_loop_in_a_sea_allocates_nothing() {
    let mut sim = Simulation::new(heavy(), DEFAULT_DT_US);
    sim.set_sea(marine_sitl::sea::SeaSpec {
        waves: Some(marine_sitl::scenario::parse_waves_flag("hs=0.5,tp=5").unwrap()),
        ..Default::default()
    });
    for _ in 0..1_000 {
        sim.step();
    }
    let before = allocations();
    for i in 0..20_000 {
        sim.set_command(0, (i as f64 * 1e-3).sin());
        sim.step();
    }
    let during = allocations() - before;
    assert!(sim.blow_up().is_none());
    assert_eq!(during, 0, "{during} allocations in 20 000 steps in waves");
}

#[test]
fn the_ardupilot_lockstep_allocates_nothing() {
    // The link's own path per frame: parse, map the PWM, advance, format the reply into the
    // reused string.
    let mut sim = Simulation::new(heavy(), DEFAULT_DT_US);
    let mut link = ArduPilotLink::new();
    let from: std::net::SocketAddr = "127.0.0.1:9003".parse().unwrap();
    let packets: Vec<Vec<u8>> = (0..4_000u32)
        .map(|i| {
            let p = 1500 + ((i % 400) as u16);
            encode_servo_packet(1000, i, &[p, 3000 - p, p, 3000 - p, 1500, 1500, 1600, 1400])
        })
        .collect();
    for p in &packets[..1_000] {
        link.handle(p, from, &mut sim).unwrap();
    }
    let before = allocations();
    let mut bytes = 0;
    for p in &packets[1_000..] {
        bytes += link
            .handle(p, from, &mut sim)
            .unwrap()
            .0
            .map_or(0, <[u8]>::len);
    }
    let during = allocations() - before;
    assert!(bytes > 0);
    assert_eq!(during, 0, "{during} allocations in 3 000 frames");
}

#[test]
fn the_trajectory_rows_allocate_nothing() {
    // `simulate --out`'s and `run --log`'s path per row, with a fault active (its text is
    // written on every row).
    use marine_sitl::faults::{parse_fault, FaultPlan};
    use marine_sitl::output::TrajectoryWriter;
    let vehicle = heavy();
    let names: Vec<&str> = vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
    let fault = parse_fault("motor2:efficiency=0.5@0", &names).unwrap();
    let mut csv = TrajectoryWriter::new(std::io::sink(), &names).unwrap();
    let mut sim = Simulation::new(vehicle.clone(), DEFAULT_DT_US);
    sim.set_faults(FaultPlan::new(vec![fault]));
    let mut rows = |sim: &mut Simulation, n: usize| {
        for i in 0..n {
            sim.set_command(0, (i as f64 * 1e-3).sin());
            sim.step();
            csv.write_row(sim).unwrap();
        }
    };
    rows(&mut sim, 1_000);
    let before = allocations();
    rows(&mut sim, 10_000);
    let during = allocations() - before;
    assert_eq!(during, 0, "{during} allocations in 10 000 rows");
}
