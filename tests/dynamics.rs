//! The 6-DOF dynamics against analytic results.

mod common;
use common::*;
use marine_sitl::math::{unit_quat_of, Euler};
use marine_sitl::physics::marine::Restoring;
use nalgebra::Vector6;

const NEUTRAL_VOLUME: f64 = 0.01; // 10 kg in fresh water

#[test]
fn neutral_level_body_at_rest_stays_at_rest_for_a_minute() {
    let mut sim = sim_from_str(
        &submerged_body(
            NEUTRAL_VOLUME,
            "[initial]\nposition_ned_m = [0.0, 0.0, 5.0]",
        ),
        1000,
    );
    let start = sim.state.body;
    sim.advance(60_000_000);
    let b = sim.state.body;
    println!(
        "at rest after 60 s: moved {:e} m",
        (b.position_ned - start.position_ned).norm()
    );
    assert!(
        (b.position_ned - start.position_ned).norm() < 1e-9,
        "{:?}",
        b.position_ned
    );
    assert!(b.velocity_body.norm() < 1e-9 && b.rates_body.norm() < 1e-9);
    assert!((b.attitude - start.attitude).norm() < 1e-9);
}

#[test]
fn buoyant_body_rises_and_floats_at_the_right_draft() {
    // B = 1.25·W; the hull (height 0.3 m) loses buoyancy linearly as it breaches, so it
    // floats with a submerged fraction W/B: CB depth = h·(W/B − ½).
    let extra = "[initial]\nposition_ned_m = [0.0, 0.0, 4.0]\n[hydrodynamics]\nadded_mass = [5, 5, 5, 0.1, 0.1, 0.1]\nlinear_damping = [20, 20, 40, 1, 1, 1]\nquadratic_damping = [20, 20, 40, 1, 1, 1]";
    let mut sim = sim_from_str(&submerged_body(0.0125, extra), 1000);
    sim.advance(5_000_000);
    assert!(sim.state.body.position_ned.z < 3.0, "it rises");
    sim.advance(115_000_000);
    let b = sim.state.body;
    let height = match sim.vehicle.marine().unwrap().restoring {
        Restoring::Submerged { height } => height,
        _ => unreachable!(),
    };
    let expected_cb_depth = height * (10.0 / 12.5 - 0.5);
    let cb_depth = b.position_ned.z + (b.unit_attitude() * sim.vehicle.marine().unwrap().r_b).z;
    println!("floats with the CB at {cb_depth:.6} m, expected {expected_cb_depth:.6} m");
    assert!(
        (cb_depth - expected_cb_depth).abs() < 1e-4,
        "CB at {cb_depth}, expected {expected_cb_depth}"
    );
    assert!(b.velocity_body.norm() < 1e-4);
    let e = b.euler();
    assert!(e.roll.abs() < 1e-6 && e.pitch.abs() < 1e-6, "floats level");
}

#[test]
fn terminal_surge_speed_matches_linear_plus_quadratic_damping() {
    let (d_lin, d_quad, force) = (4.0, 18.0, 30.0);
    let extra = format!(
        "[initial]\nposition_ned_m = [0, 0, 10]\n[hydrodynamics]\nadded_mass = [5.5, 12, 14, 0.1, 0.1, 0.1]\nlinear_damping = [{d_lin}, 6, 5, 0.1, 0.1, 0.1]\nquadratic_damping = [{d_quad}, 21, 37, 1.5, 1.5, 1.5]"
    );
    // CB straight above CG: no pitch coupling from a force along x through CO = CG.
    let mut sim = sim_from_str(&submerged_body(NEUTRAL_VOLUME, &extra), 1000);
    sim.external_wrench = Vector6::new(force, 0.0, 0.0, 0.0, 0.0, 0.0);
    sim.advance(60_000_000);
    let analytic = (-d_lin + (d_lin * d_lin + 4.0 * d_quad * force).sqrt()) / (2.0 * d_quad);
    let u = sim.state.body.velocity_body.x;
    println!(
        "terminal surge {u:.6} m/s, analytic {analytic:.6} ({:+.4} %)",
        100.0 * (u - analytic) / analytic
    );
    assert!(
        (u - analytic).abs() / analytic < 1e-3,
        "u = {u}, analytic {analytic}"
    );
}

#[test]
fn pure_rotation_keeps_the_quaternion_unit_for_a_million_steps() {
    let extra = "[initial]\nposition_ned_m = [0, 0, 10]\nrates_body_rad_s = [0.7, -1.3, 2.1]";
    // CB at CG so nothing rights it: free tumbling of an asymmetric body.
    let text = submerged_body(NEUTRAL_VOLUME, extra)
        .replace("cb_m = [0.0, 0.0, -0.05]", "cb_m = [0.0, 0.0, 0.0]");
    let mut sim = sim_from_str(&text, 1000);
    let mut worst: f64 = 0.0;
    for _ in 0..1_000_000 {
        sim.step();
        worst = worst.max((sim.state.body.attitude.norm() - 1.0).abs());
    }
    println!("|q| − 1 at most {worst:e} over 10⁶ steps");
    assert!(worst < 1e-12, "|q| drifted by {worst}");
    assert!(sim.state.body.rates_body.norm() > 1.0, "still spinning");
}

#[test]
fn kinetic_energy_never_increases_without_forcing_or_restoring() {
    let extra = "[initial]\nposition_ned_m = [0, 0, 10]\nvelocity_body_m_s = [1.5, -0.4, 0.3]\nrates_body_rad_s = [0.5, -0.8, 1.1]\n[hydrodynamics]\nadded_mass = [5.5, 12.7, 14.6, 0.12, 0.12, 0.12]\nlinear_damping = [4, 6, 5, 0.07, 0.07, 0.07]\nquadratic_damping = [18, 21, 37, 1.5, 1.5, 1.5]";
    let text = submerged_body(NEUTRAL_VOLUME, extra)
        .replace("cb_m = [0.0, 0.0, -0.05]", "cb_m = [0.0, 0.0, 0.0]");
    let mut sim = sim_from_str(&text, 1000);
    let mut ke = sim
        .vehicle
        .marine()
        .unwrap()
        .kinetic_energy(&sim.state.body);
    let ke0 = ke;
    for _ in 0..20_000 {
        sim.step();
        let now = sim
            .vehicle
            .marine()
            .unwrap()
            .kinetic_energy(&sim.state.body);
        assert!(
            now <= ke,
            "kinetic energy rose from {ke} to {now} at t = {} µs",
            sim.time_us
        );
        ke = now;
    }
    assert!(ke < 0.5 * ke0, "and it is dissipated");
}

#[test]
fn kinetic_energy_is_conserved_without_damping() {
    // Coriolis terms do no work: with no damping, only RK4's truncation error remains.
    let extra = "[initial]\nposition_ned_m = [0, 0, 10]\nvelocity_body_m_s = [1.5, -0.4, 0.3]\nrates_body_rad_s = [0.5, -0.8, 1.1]\n[hydrodynamics]\nadded_mass = [5.5, 12.7, 14.6, 0.12, 0.12, 0.12]";
    let text = submerged_body(NEUTRAL_VOLUME, extra)
        .replace("cb_m = [0.0, 0.0, -0.05]", "cb_m = [0.0, 0.0, 0.0]");
    let mut sim = sim_from_str(&text, 1000);
    let ke0 = sim
        .vehicle
        .marine()
        .unwrap()
        .kinetic_energy(&sim.state.body);
    sim.advance(20_000_000);
    let ke = sim
        .vehicle
        .marine()
        .unwrap()
        .kinetic_energy(&sim.state.body);
    assert!((ke - ke0).abs() / ke0 < 1e-8, "{ke0} → {ke}");
}

#[test]
fn heeled_body_rights_itself_with_the_predicted_period() {
    // Roll stiffness K = B·BG (CB 5 cm above CG), inertia I_xx + A_44. T = 2π√((I+A)/K).
    let extra = "[initial]\nposition_ned_m = [0, 0, 10]\neuler_deg = [5.0, 0.0, 0.0]\n[hydrodynamics]\nadded_mass = [5, 5, 5, 0.05, 0.05, 0.05]";
    let mut sim = sim_from_str(&submerged_body(NEUTRAL_VOLUME, extra), 1000);
    let v = &sim.vehicle;
    let stiffness = v.marine().unwrap().buoyancy(&v.environment) * 0.05;
    let predicted = 2.0 * std::f64::consts::PI * ((0.2 + 0.05) / stiffness).sqrt();
    // Time successive upward zero crossings of the roll angle.
    let mut crossings = Vec::new();
    let mut last = sim.state.body.euler().roll;
    while sim.time_us < 20_000_000 {
        sim.step();
        let roll = sim.state.body.euler().roll;
        if last < 0.0 && roll >= 0.0 {
            let t = sim.time_us as f64 * 1e-6 - 1e-3 * roll / (roll - last);
            crossings.push(t);
        }
        last = roll;
    }
    assert!(crossings.len() >= 3);
    let measured = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    println!(
        "roll period {measured:.5} s, predicted {predicted:.5} s ({:+.3} %)",
        100.0 * (measured - predicted) / predicted
    );
    assert!(
        (measured - predicted).abs() / predicted < 0.02,
        "period {measured} s, predicted {predicted} s"
    );
    // It rights towards upright.
    assert!(sim.state.body.euler().roll.abs() <= 5.0_f64.to_radians() * 1.001);
}

#[test]
fn a_heavy_body_comes_to_rest_on_the_seafloor() {
    let extra = "[initial]\nposition_ned_m = [0, 0, 18]\n[hydrodynamics]\nadded_mass = [5, 5, 5, 0.1, 0.1, 0.1]\nlinear_damping = [20, 20, 40, 1, 1, 1]";
    let text = submerged_body(0.008, extra)
        .replace("seafloor_depth_m = 1000.0", "seafloor_depth_m = 20.0");
    let mut sim = sim_from_str(&text, 1000);
    sim.advance(30_000_000);
    let b = sim.state.body;
    // The contact point (0.15 m below CO) rests within a centimetre of the floor.
    let bottom = b.position_ned.z + 0.15;
    assert!(bottom > 20.0 && bottom < 20.01, "bottom at {bottom}");
    assert!(b.velocity_body.norm() < 1e-3);
}

#[test]
fn a_neutral_body_drifts_with_the_current() {
    let extra = "[initial]\nposition_ned_m = [0, 0, 10]\neuler_deg = [0, 0, 30]\n[hydrodynamics]\nadded_mass = [5, 8, 8, 0.1, 0.1, 0.1]\nlinear_damping = [10, 15, 15, 1, 1, 1]\nquadratic_damping = [10, 20, 20, 1, 1, 1]";
    let text = submerged_body(NEUTRAL_VOLUME, extra).replace(
        "seafloor_depth_m = 1000.0",
        "seafloor_depth_m = 1000.0\ncurrent_ned_m_s = [0.3, -0.2, 0.0]",
    );
    let mut sim = sim_from_str(&text, 1000);
    sim.advance(40_000_000);
    let v = sim.state.body.velocity_ned();
    assert!(
        (v.x - 0.3).abs() < 1e-3 && (v.y + 0.2).abs() < 1e-3,
        "{v:?}"
    );
}

#[test]
fn restoring_holds_at_any_attitude_including_pitch_ninety() {
    // Nose straight down: the Euler rate matrix is singular here, the quaternion is not.
    let extra = "[initial]\nposition_ned_m = [0, 0, 10]\neuler_deg = [0, 90, 0]\n[hydrodynamics]\nadded_mass = [5, 5, 5, 0.05, 0.05, 0.05]\nlinear_damping = [5, 5, 5, 0.5, 0.5, 0.5]";
    let mut sim = sim_from_str(&submerged_body(NEUTRAL_VOLUME, extra), 1000);
    // Nudge it off the unstable-free axis so it swings back.
    sim.state.body.attitude = *unit_quat_of(Euler {
        roll: 0.0,
        pitch: 89.0_f64.to_radians(),
        yaw: 0.0,
    })
    .quaternion();
    sim.advance(60_000_000);
    let e = sim.state.body.euler();
    assert!(
        e.pitch.abs() < 0.05,
        "rights itself from nose-down, pitch {}",
        e.pitch
    );
    assert!(sim.state.body.position_ned.iter().all(|x| x.is_finite()));
}
