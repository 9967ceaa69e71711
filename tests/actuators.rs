//! Actuator characteristics: the T200 table, the propeller models, control surfaces, PWM
//! mapping, command clamping and the allocation matrix from geometry.

mod common;
use common::*;
use marine_sitl::actuators::allocation::allocation_matrix;
use marine_sitl::actuators::fin::{Fin, Incidence};
use marine_sitl::actuators::foil::FoilCoefficients;
use marine_sitl::actuators::thruster_table::ThrusterTable;
use marine_sitl::actuators::{ActuatorKind, PwmMap};
use nalgebra::{Unit, Vector3};

fn t200() -> ThrusterTable {
    ThrusterTable::from_csv(&repo().join("params/actuators/t200.csv")).unwrap()
}

#[test]
fn t200_returns_the_table_exactly_at_every_table_point() {
    let table = t200();
    let text = std::fs::read_to_string(repo().join("params/actuators/t200.csv")).unwrap();
    let mut n = 0;
    for line in text.lines().filter(|l| !l.starts_with('#')).skip(1) {
        let c: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (volts, pwm, current, newtons) = (c[0], c[1], c[3], c[7]);
        assert_eq!(table.thrust(pwm, volts), newtons, "{volts} V {pwm} µs");
        assert_eq!(table.current(pwm, volts), current);
        n += 1;
    }
    assert_eq!(n, 6 * 201);
}

#[test]
fn t200_deadband_is_the_datas_own_and_narrows_with_voltage() {
    let t = t200();
    // 12 V: zero from 1464 to 1536 µs; 16 V: 1472–1528; 20 V: 1476–1528 (reference README).
    for (v, lo, hi) in [
        (12.0, 1464.0, 1536.0),
        (16.0, 1472.0, 1528.0),
        (20.0, 1476.0, 1528.0),
    ] {
        assert_eq!(t.thrust(lo, v), 0.0);
        assert_eq!(t.thrust(hi, v), 0.0);
        assert_eq!(t.thrust(1500.0, v), 0.0);
        assert!(t.thrust(lo - 4.0, v) < 0.0, "{v} V below the band");
        assert!(t.thrust(hi + 4.0, v) > 0.0, "{v} V above the band");
    }
    // Between table points the characteristic is linear in PWM.
    let (a, b) = (t.thrust(1700.0, 16.0), t.thrust(1704.0, 16.0));
    assert!((t.thrust(1702.0, 16.0) - (a + b) / 2.0).abs() < 1e-12);
    // And linear in voltage between the measured voltages.
    let (a, b) = (t.thrust(1800.0, 14.0), t.thrust(1800.0, 16.0));
    assert!((t.thrust(1800.0, 15.0) - (a + b) / 2.0).abs() < 1e-12);
    // Maximum at 16 V: +5.25 kgf forward, −4.07 kgf reverse.
    assert!((t.thrust(1900.0, 16.0) / 9.80665 - 5.25).abs() < 0.01);
    assert!((t.thrust(1100.0, 16.0) / 9.80665 + 4.07).abs() < 0.01);
}

#[test]
fn a_bad_table_row_is_named_by_line() {
    let text = "# comment\nvoltage_V,pwm_us,rpm,current_A,voltage_meas_V,power_W,force_kgf,force_N,efficiency_g_per_W\n16,1100,1,2,3,4,5,6,7\n16,1104,1,2,3,4,5,x,7\n";
    let e = ThrusterTable::parse_csv(text, std::path::Path::new("bad.csv"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.csv:4") && e.contains("column 8 is not a number"),
        "{e}"
    );
}

#[test]
fn the_battery_sags_with_the_thrusters_current() {
    let mut sim = marine_sitl::Simulation::new(load("bluerov2.toml"), 1000);
    let idle = sim.vehicle.voltage(sim.commands());
    for i in 0..4 {
        sim.set_command(i, 1.0);
    }
    let loaded = sim.vehicle.voltage(sim.commands());
    assert_eq!(idle, 16.0);
    assert!(
        loaded < idle - 0.5,
        "four thrusters at full draw tens of amps: {loaded} V"
    );
    // Sagged voltage means less thrust than at the open-circuit voltage.
    let t = t200();
    assert!(t.thrust(1900.0, loaded) < t.thrust(1900.0, idle));
}

#[test]
fn thrust_follows_a_first_order_lag() {
    let mut sim = marine_sitl::Simulation::new(load("asv_twin.toml"), 1000);
    sim.set_command(0, 1.0);
    let target = t200().thrust(1900.0, sim.vehicle.voltage(sim.commands()));
    sim.advance(100_000); // one time constant
    let frac = sim.state.actuators[0] / target;
    assert!(
        (frac - (1.0 - (-1.0f64).exp())).abs() < 0.01,
        "63 % after τ, got {frac}"
    );
}

#[test]
fn quadratic_propeller_thrust_and_limits() {
    let v = load("otter.toml");
    let ActuatorKind::Propeller(p) = &v.actuators[0].kind else {
        panic!()
    };
    let (t, _) = p.thrust_torque(100.0, 0.0, 1025.0);
    assert!((t - 0.01108 * 100.0 * 100.0).abs() < 1e-9);
    let (t, _) = p.thrust_torque(-50.0, 0.0, 1025.0);
    assert!((t + 0.006445 * 2500.0).abs() < 1e-9);
    // Beyond the shaft-speed limit the thrust saturates.
    let (t_max, _) = p.thrust_torque(1e6, 0.0, 1025.0);
    assert!(
        (t_max - 0.5 * 24.4 * 9.81).abs() < 1e-6,
        "24.4 kgf bollard for both: {t_max}"
    );
    assert!((p.target(1.0) - p.shaft_speed_max).abs() < 1e-12);
    assert!((p.target(-1.0) - p.shaft_speed_min).abs() < 1e-12);
}

#[test]
fn open_water_propeller_loses_thrust_with_advance_speed() {
    let v = load("remus100.toml");
    let ActuatorKind::Propeller(p) = &v.actuators[0].kind else {
        panic!()
    };
    let (t0, q0) = p.thrust_torque(1525.0, 0.0, 1026.0);
    let n = 1525.0 / 60.0;
    assert!((t0 - 1026.0 * 0.14f64.powi(4) * 0.4566 * n * n).abs() < 1e-9);
    assert!((q0 - 1026.0 * 0.14f64.powi(5) * 0.07 * n * n).abs() < 1e-9);
    // At the design point J = J_max the linear K_T fit gives K_T(J_max).
    let speed = 0.6632 * n * 0.14 / 0.944;
    let (t, _) = p.thrust_torque(1525.0, speed, 1026.0);
    assert!((t - 1026.0 * 0.14f64.powi(4) * 0.1798 * n * n).abs() < 1e-9);
}

fn rudder(coefficients: FoilCoefficients) -> Fin {
    Fin {
        position: Vector3::new(-1.0, 0.0, 0.0),
        hinge_axis: Unit::new_normalize(Vector3::new(0.0, 0.0, -1.0)),
        chord: Unit::new_normalize(Vector3::x()),
        area: 0.02,
        chord_length: 0.1,
        max_deflection: 0.6,
        rate_limit: f64::INFINITY,
        time_constant: 0.0,
        coefficients,
        incidence: Incidence::LocalFlow,
    }
}

#[test]
fn fin_lift_is_perpendicular_to_the_flow_and_turns_the_craft() {
    let fin = rudder(FoilCoefficients::Linear {
        cl_alpha: 3.0,
        cd0: 0.01,
        cd_alpha2: 1.0,
    });
    let v = Vector3::new(2.0, 0.0, 0.0);
    let f = fin.forces(0.1, &v, &Vector3::zeros(), 1000.0);
    let q = 0.5 * 1000.0 * 4.0 * 0.02;
    assert!((f.alpha - 0.1).abs() < 1e-12);
    assert!(
        (f.wrench[1] + q * 0.3).abs() < 1e-9,
        "lift to port at the stern"
    );
    assert!(
        (f.wrench[0] + q * (0.01 + 0.01)).abs() < 1e-9,
        "drag opposes the motion"
    );
    assert!(f.wrench[5] > 0.0, "positive deflection yaws to starboard");
    // Zero deflection, straight flow: only the profile drag.
    let f0 = fin.forces(0.0, &v, &Vector3::zeros(), 1000.0);
    assert!(f0.wrench[1].abs() < 1e-12 && f0.wrench[5].abs() < 1e-12);
}

#[test]
fn a_deflection_only_fin_is_remus100s_lift_from_the_deflection_alone() {
    // remus100.py: Y_r = −½ρ·(u² + v²)·A_r·C_L·δ_r, X_r = −½ρ·(u² + v²)·A_r·C_L·δ_r²,
    // N_r = x_r·Y_r — whatever the sideslip and yaw rate at the tail.
    let mut fin = rudder(FoilCoefficients::Linear {
        cl_alpha: 0.5,
        cd0: 0.0,
        cd_alpha2: 0.5,
    });
    fin.incidence = Incidence::DeflectionOnly;
    let (rho, delta) = (1026.0, 0.1);
    let v = Vector3::new(2.0, -0.3, 0.4);
    let f = fin.forces(delta, &v, &Vector3::new(0.2, -0.1, 0.5), rho);
    let q = 0.5 * rho * (2.0f64 * 2.0 + 0.3 * 0.3) * 0.02;
    let y = -q * 0.5 * delta;
    assert!((f.alpha - delta).abs() < 1e-12, "α = δ");
    let turned = fin.forces(delta + std::f64::consts::TAU, &v, &Vector3::zeros(), rho);
    assert!(
        (turned.alpha - delta).abs() < 1e-12,
        "α is δ wrapped: {}",
        turned.alpha
    );
    assert!((f.wrench[1] - y).abs() < 1e-9, "Y {} vs {y}", f.wrench[1]);
    assert!((f.wrench[0] + q * 0.5 * delta * delta).abs() < 1e-9, "X");
    assert!(f.wrench[2].abs() < 1e-12, "no force along the hinge");
    let x_r = fin.position.x;
    assert!((f.wrench[5] - x_r * y).abs() < 1e-9, "N = x_r·Y_r");
    assert!(f.wrench[3].abs() < 1e-12 && f.wrench[4].abs() < 1e-12);
    // The local-flow model of the same fin in the same motion sees the tail's sideslip.
    fin.incidence = Incidence::LocalFlow;
    let local = fin.forces(delta, &v, &Vector3::new(0.2, -0.1, 0.5), rho);
    assert!((local.alpha - delta).abs() > 0.1, "α {} ≠ δ", local.alpha);
}

#[test]
fn fin_sees_the_flow_of_the_bodys_rotation() {
    // Turning to starboard at r, the stern fin moves to port: with δ = 0 it meets the water
    // at an angle and its lift resists the turn (the fin's yaw damping).
    let fin = rudder(FoilCoefficients::Linear {
        cl_alpha: 3.0,
        cd0: 0.0,
        cd_alpha2: 0.0,
    });
    let v = Vector3::new(2.0, 0.0, 0.0);
    let f = fin.forces(0.0, &v, &Vector3::new(0.0, 0.0, 0.5), 1000.0);
    // The stern moves to port, so the chord points to starboard of the motion: α < 0.
    assert!(
        (f.alpha + (0.5f64 * 1.0 / 2.0).atan()).abs() < 1e-9,
        "α = −atan(r·|x|/u), got {}",
        f.alpha
    );
    assert!(f.wrench[5] < 0.0, "damps the yaw rate");
}

#[test]
fn naca0012_table_covers_stall_and_reversed_flow() {
    let c = FoilCoefficients::from_csv(
        &repo().join("params/foils/naca0012.csv"),
        "sheldahl_klimas_1981",
        2e6,
    )
    .unwrap();
    let (cl5, _, _) = c.at(5f64.to_radians());
    let (cl90, cd90, _) = c.at(90f64.to_radians());
    let (cl_back, _, _) = c.at(175f64.to_radians());
    assert!(cl5 > 0.4 && cl5 < 0.7, "attached flow: C_L(5°) = {cl5}");
    assert!(
        cl90.abs() < 0.2 && cd90 > 1.5,
        "flat plate at 90°: {cl90}, {cd90}"
    );
    assert!(cl_back < -0.5, "reversed flow lifts as at −5°: {cl_back}");
    // Symmetric section.
    let (a, _, _) = c.at(-12f64.to_radians());
    let (b, _, _) = c.at(12f64.to_radians());
    assert!((a + b).abs() < 1e-9);
    // A rudder moving backwards (flow from astern) gets α near 180°.
    let fin = rudder(c);
    let f = fin.forces(
        0.0,
        &Vector3::new(-1.0, 0.0, 0.0),
        &Vector3::zeros(),
        1000.0,
    );
    assert!((f.alpha.abs() - std::f64::consts::PI).abs() < 1e-9);
}

#[test]
fn fin_deflection_is_rate_limited() {
    let v = load("asv_rudder.toml");
    let i = v.actuator_index("rudder").unwrap();
    let mut sim = marine_sitl::Simulation::new(v, 1000);
    sim.set_command(i, 1.0);
    sim.advance(100_000);
    let delta = sim.state.actuators[i];
    assert!(
        (delta - 12f64.to_radians()).abs() < 0.3f64.to_radians(),
        "120 °/s for 0.1 s: {}°",
        delta.to_degrees()
    );
    sim.advance(2_000_000);
    assert!(
        (sim.state.actuators[i] - 35f64.to_radians()).abs() < 1e-3,
        "settles at the limit"
    );
}

#[test]
fn pwm_maps_to_commands_and_back() {
    let m = PwmMap::default();
    assert_eq!(m.to_command(1500.0), 0.0);
    assert_eq!(m.to_command(1900.0), 1.0);
    assert_eq!(m.to_command(1100.0), -1.0);
    assert_eq!(m.to_command(2200.0), 1.0);
    assert_eq!(m.to_command(1300.0), -0.5);
    let skew = PwmMap {
        min_us: 1000.0,
        trim_us: 1200.0,
        max_us: 2000.0,
        reversed: true,
    };
    assert_eq!(skew.to_command(1600.0), -0.5);
    assert_eq!(skew.to_command(1100.0), 0.5);
    for c in [-1.0, -0.3, 0.0, 0.7, 1.0] {
        assert!((skew.to_command(skew.to_pwm(c)) - c).abs() < 1e-12);
    }
}

#[test]
fn bad_commands_are_clamped_and_counted_never_passed_on() {
    let mut sim = marine_sitl::Simulation::new(load("otter.toml"), 1000);
    sim.set_command(0, f64::NAN);
    sim.set_command(1, 3.0);
    assert_eq!(sim.commands()[0], 0.0);
    assert_eq!(sim.commands()[1], 1.0);
    sim.set_command(1, f64::NEG_INFINITY);
    assert_eq!(sim.commands()[1], 0.0);
    assert_eq!(sim.input_stats.commands_not_finite, 2);
    assert_eq!(sim.input_stats.commands_clamped, 1);
    sim.advance(1_000_000);
    assert!(sim.state.body.position_ned.iter().all(|x| x.is_finite()));
}

#[test]
fn allocation_matrix_comes_from_geometry() {
    // The seeds' 2-D ASV: F_B = [[1, 1], [0, 0], [d, −d]]·[F_L, F_R] with d the half-track.
    let v = load("otter.toml");
    let a = allocation_matrix(&v.actuators);
    assert_eq!(a.len(), 2);
    let (l, r) = (a[0].column, a[1].column);
    assert_eq!((l[0], l[1], r[0], r[1]), (1.0, 0.0, 1.0, 0.0));
    assert!((l[5] - 0.395).abs() < 1e-12 && (r[5] + 0.395).abs() < 1e-12);
    // The seeds' 2-D AUV: [[1, 0], [0, 1], [0, d]] with F_rud the rudder's side force.
    let v = load("auv_2d.toml");
    let a = allocation_matrix(&v.actuators);
    let (prop, lift) = (a[0].column, a[1].column);
    assert_eq!((prop[0], prop[1], prop[5]), (1.0, 0.0, 0.0));
    assert!((lift[0]).abs() < 1e-12 && (lift[1] + 1.0).abs() < 1e-12);
    assert!(
        (lift[5] - 0.55).abs() < 1e-12,
        "rudder lever arm: {}",
        lift[5]
    );
}
