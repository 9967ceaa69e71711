//! `marine-sitl check`: validate a vehicle file and print what follows from it.

use super::error::CliError;
use super::load::load_vehicle;
use crate::actuators::allocation::allocation_matrix;
use crate::config::schema::VehicleKind;
use crate::math::quat_to_matrix;
use crate::physics::equilibrium::{buoyancy, rest_state, Buoyancy, PartialPose};
use crate::physics::wheeled::{WheeledKind, WheeledRobot};
use crate::physics::{MarineBody, Restoring};
use crate::stability::{step_text, ShowEigenvalue, Stability};
use crate::vehicle::Dynamics;
use crate::vehicle::Vehicle;
use nalgebra::Matrix6;
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::Path;

pub fn run(path: &Path) -> Result<(), CliError> {
    let v = load_vehicle(path)?;
    super::error::print_out(&report(&v))
}

fn matrix6(out: &mut String, m: &Matrix6<f64>) {
    for i in 0..6 {
        out.push_str("    ");
        for j in 0..6 {
            let _ = write!(out, "{:>11.4}", m[(i, j)]);
        }
        out.push('\n');
    }
}

/// Heave, roll and pitch stiffness (N/m, N·m/rad) about the equilibrium at the surface (or,
/// for a submerged body, at depth: no heave stiffness there).
pub fn restoring_stiffness(v: &Vehicle, b: &MarineBody) -> (Option<f64>, f64, f64) {
    let env = &v.environment;
    match &b.restoring {
        Restoring::Surface { g_matrix, .. } => {
            (Some(g_matrix[(2, 2)]), g_matrix[(3, 3)], g_matrix[(4, 4)])
        }
        Restoring::Submerged { height } => {
            let (w, bu) = (b.weight(env), b.buoyancy(env));
            let k_roll = w * b.r_g.z - bu * b.r_b.z;
            // Floating at the surface, the waterplane stiffness is ρ·g·V/height.
            let k_heave = (bu > w).then(|| bu / height);
            (k_heave, k_roll, k_roll)
        }
    }
}

pub fn natural_period(mass: f64, stiffness: f64) -> Option<f64> {
    (stiffness > 0.0).then(|| 2.0 * PI * (mass / stiffness).sqrt())
}

/// `check --scenario`: the vehicle placed as the scenario starts it, with its tether, and
/// the tether at rest in its current.
pub fn run_in(path: &Path, scenario: &Path) -> Result<(), CliError> {
    let sea = super::load::SeaArgs {
        scenario: Some(scenario.to_path_buf()),
        ..Default::default()
    };
    let (v, spec, _) = super::load::load_placed(path, None, None, &sea)?;
    print!("{}", report_in(&v, &spec));
    Ok(())
}

pub fn report(v: &Vehicle) -> String {
    report_in(v, &crate::sea::SeaSpec::default())
}

/// [`report`], the tether at rest in `sea`'s current (a scenario's).
pub fn report_in(v: &Vehicle, sea: &crate::sea::SeaSpec) -> String {
    let mut o = String::new();
    let kind = match v.kind {
        VehicleKind::Surface => "surface craft",
        VehicleKind::Submerged => "submerged body",
        VehicleKind::Ground => "ground robot",
    };
    let _ = writeln!(o, "{}: {} — valid", v.name, kind);
    if !v.description.is_empty() {
        let _ = writeln!(o, "  {}", v.description);
    }
    match &v.dynamics {
        Dynamics::Marine(b) => marine_report(&mut o, v, b),
        Dynamics::Wheeled(w) => wheeled_report(&mut o, w),
    }
    stability_report(&mut o, v);
    if v.tether.is_some() {
        // The tether as a run starts it: at rest with the vehicle at its start, in the sea.
        let mut sim = crate::sim::Simulation::new(v.clone(), crate::sim::DEFAULT_DT_US);
        sim.set_sea(sea.clone());
        if let Some(t) = sim.tether() {
            let recommended = crate::stability::recommended_dt(v).map_or(0.01, |a| a.dt());
            let default = crate::sim::DEFAULT_DT_US as f64 * 1e-6;
            o.push_str(&t.describe(&[(default, "run's"), (recommended, "simulate's")]));
        }
    }
    navigation_report(&mut o, v);
    links_report(&mut o, v);
    o
}

/// The stiffest mode and the longest RK4 step it allows (see src/stability.rs), against the
/// default step, and any mode that grows at rest whatever the step.
fn stability_report(o: &mut String, v: &Vehicle) {
    let _ = writeln!(
        o,
        "\nnumerical stability (RK4; the dynamics linearised about rest)"
    );
    match Stability::of(v) {
        Err(e) => {
            let _ = writeln!(o, "  cannot linearise: {e}");
        }
        Ok(st) => {
            for line in st.describe(crate::sim::DEFAULT_DT_US as f64 * 1e-6) {
                let _ = writeln!(o, "  {line}");
            }
            let advice = st.recommended_dt(v);
            let _ = writeln!(
                o,
                "  recommended step for simulate: {} ({})",
                step_text(advice.dt_us),
                advice.reasons()
            );
            for m in st.unstable() {
                let _ = writeln!(
                    o,
                    "  unstable at rest   {}: λ = {} grows whatever the step",
                    m.label,
                    ShowEigenvalue(m.eigenvalue)
                );
            }
        }
    }
}

/// The DVL and acoustic positioning, which only some links send (say which).
fn navigation_report(o: &mut String, v: &Vehicle) {
    if let Some(d) = &v.sensors.dvl {
        let _ = writeln!(
            o,
            "\nDVL (side channel VISION_POSITION_DELTA + DISTANCE_SENSOR; HIL ODOMETRY)\n  \
             {:.0} Hz at ({:.2}, {:.2}, {:.2}) m FRD, bottom lock {:.2}–{:.0} m altitude, \
             tilt ≤ {:.0}°, speed ≤ {:.1} m/s, noise {:.3} m/s 1σ",
            d.rate_hz,
            d.position_m[0],
            d.position_m[1],
            d.position_m[2],
            d.min_altitude_m,
            d.max_altitude_m,
            d.max_tilt_deg,
            d.max_velocity_m_s,
            d.velocity_noise_m_s
        );
    }
    if let Some(a) = &v.sensors.acoustic {
        let t = a.topside_ned_m;
        let _ = writeln!(
            o,
            "\nAcoustic positioning (side channel GPS_INPUT below {:.1} m; the GPS above)\n  \
             {:.0} Hz, {:.1} m 1σ, {:.2} s late, within {:.0} m of the topside at \
             ({:.1}, {:.1}, {:.1}) m NED",
            a.min_depth_m, a.rate_hz, a.noise_m, a.latency_s, a.max_range_m, t[0], t[1], t[2]
        );
    }
}

fn wheeled_report(o: &mut String, w: &WheeledRobot) {
    let _ = writeln!(o, "\nwheeled kinematics: {:?}", w.kind);
    let _ = writeln!(o, "  wheel radius       {:.3} m", w.wheel_radius);
    let _ = writeln!(o, "  track              {:.3} m", w.track);
    let _ = writeln!(o, "  wheelbase          {:.3} m", w.wheelbase);
    let _ = writeln!(
        o,
        "  wheel speed        ±{:.2} rad/s (±{:.2} m/s), τ {:.3} s",
        w.wheel.max,
        w.wheel.max * w.wheel_radius,
        w.wheel.time_constant
    );
    if matches!(w.kind, WheeledKind::Ackermann | WheeledKind::PseudoOmni) {
        let _ = writeln!(
            o,
            "  steering           ±{:.1}°, {} , τ {:.3} s",
            w.steering.max.to_degrees(),
            if w.steering.max_rate.is_finite() {
                format!("{:.0} °/s", w.steering.max_rate.to_degrees())
            } else {
                "no rate limit".into()
            },
            w.steering.time_constant
        );
    }
    if w.kind == WheeledKind::Ackermann {
        let k = w.ackermann_curvature(w.steering.max);
        let (l, r) = w.ackermann_wheel_angles(k);
        let _ = writeln!(
            o,
            "  tightest turn      radius {:.3} m at the rear axle (front wheels {:.1}° / {:.1}°)",
            1.0 / k,
            l.to_degrees(),
            r.to_degrees()
        );
    }
    let _ = writeln!(o, "  body origin        {:.3} m above the ground", w.height);
}

fn marine_report(o: &mut String, v: &Vehicle, b: &MarineBody) {
    let env = &v.environment;
    let (w, bu) = (b.weight(env), b.buoyancy(env));
    let _ = writeln!(
        o,
        "\nmass and buoyancy (ρ = {} kg/m³, g = {} m/s²)",
        env.water_density, env.gravity
    );
    let _ = writeln!(o, "  mass               {:.3} kg", b.mass);
    let _ = writeln!(o, "  weight W           {:.3} N", w);
    let _ = writeln!(
        o,
        "  buoyancy B         {:.3} N (displaced volume {:.5} m³)",
        bu, b.volume
    );
    if v.kind == VehicleKind::Submerged {
        let net = bu - w;
        let _ = writeln!(
            o,
            "  net buoyancy       {:+.3} N ({})",
            net,
            if net > 0.0 {
                "floats"
            } else if net < 0.0 {
                "sinks"
            } else {
                "neutral"
            }
        );
    }
    let _ = writeln!(
        o,
        "  CG                 [{:.4}, {:.4}, {:.4}] m",
        b.r_g.x, b.r_g.y, b.r_g.z
    );
    let _ = writeln!(
        o,
        "  CB                 [{:.4}, {:.4}, {:.4}] m",
        b.r_b.x, b.r_b.y, b.r_b.z
    );

    let _ = writeln!(o, "\nrigid-body mass matrix M_RB (about CO)");
    matrix6(o, &b.m_rb);
    let _ = writeln!(o, "added mass M_A");
    matrix6(o, &b.m_a);
    let _ = writeln!(o, "total mass matrix M = M_RB + M_A");
    matrix6(o, &b.m_total);

    equilibrium_report(o, v, b);

    let (k_heave, k_roll, k_pitch) = restoring_stiffness(v, b);
    let _ = writeln!(o, "\nnatural periods (undamped, about the equilibrium)");
    let fmt = |mass: f64, k: Option<f64>, what: &str| match k.and_then(|k| natural_period(mass, k))
    {
        Some(t) => format!(
            "  {what:<8} {t:.3} s (stiffness {:.3}, inertia {:.4})",
            k.unwrap_or(0.0),
            mass
        ),
        None => format!("  {what:<8} none (no restoring stiffness)"),
    };
    let _ = writeln!(o, "{}", fmt(b.m_total[(2, 2)], k_heave, "heave"));
    let _ = writeln!(o, "{}", fmt(b.m_total[(3, 3)], Some(k_roll), "roll"));
    let _ = writeln!(o, "{}", fmt(b.m_total[(4, 4)], Some(k_pitch), "pitch"));

    if v.kind == VehicleKind::Surface {
        // Seeds: m_ur/m_v = (m − Y_ṙ)/(m − Y_v̇) < 1 (stern dominancy); Y_ṙ = −M_A[1,5].
        let m = b.mass;
        let ratio = (m + b.m_a[(1, 5)]) / (m + b.m_a[(1, 1)]);
        let _ = writeln!(
            o,
            "\nstern dominancy  m_ur/m_v = (m − Y_ṙ)/(m − Y_v̇) = {:.4} → {}",
            ratio,
            if ratio < 1.0 {
                "holds (< 1)"
            } else {
                "does NOT hold (≥ 1)"
            }
        );
    }

    let _ = writeln!(o, "\nactuators ({})", v.actuators.len());
    for (i, a) in v.actuators.iter().enumerate() {
        let _ = writeln!(
            o,
            "  {i:>2} {:<14} {:<15} PWM {:.0}/{:.0}/{:.0} µs{}",
            a.name,
            a.kind_name(),
            a.pwm.min_us,
            a.pwm.trim_us,
            a.pwm.max_us,
            if a.pwm.reversed { " reversed" } else { "" }
        );
    }
    if let Some(b) = &v.battery {
        let _ = writeln!(
            o,
            "  battery {:.2} V open-circuit, {:.3} Ω, at least {:.2} V at the thrusters; {}",
            b.open_circuit_voltage,
            b.internal_resistance,
            b.min_voltage,
            match b.capacity_ah {
                Some(c) => format!(
                    "{c} Ah to empty, the open-circuit voltage falling linearly to {:.2} V",
                    b.empty_voltage
                ),
                None => "no capacity: it never runs down".to_string(),
            }
        );
    }
    let cols = allocation_matrix(&v.actuators);
    if !cols.is_empty() {
        let _ = writeln!(
            o,
            "\nallocation matrix A (F_B = A·F_m; rows X Y Z K M N, one column per unit force)"
        );
        let _ = write!(o, "    ");
        for (k, c) in cols.iter().enumerate() {
            let _ = write!(o, "{:>9}", format!("F{}", k + 1));
            let _ = c;
        }
        o.push('\n');
        for (r, label) in ["X", "Y", "Z", "K", "M", "N"].iter().enumerate() {
            let _ = write!(o, "  {label} ");
            for c in &cols {
                let _ = write!(o, "{:>9.4}", c.column[r]);
            }
            o.push('\n');
        }
        for (k, c) in cols.iter().enumerate() {
            let _ = writeln!(o, "    F{} = {}", k + 1, c.label);
        }
    }
}

/// Where the vehicle rests with no commands (what it starts at unless told otherwise), and
/// where it does start.
fn equilibrium_report(o: &mut String, v: &Vehicle, b: &MarineBody) {
    let env = &v.environment;
    let _ = writeln!(o, "\nstatic equilibrium (at rest, no commands)");
    let pose = PartialPose {
        north: 0.0,
        east: 0.0,
        depth: None,
        roll: None,
        pitch: None,
        yaw: 0.0,
    };
    let rest = match rest_state(b, env, &pose) {
        Ok(s) => s,
        Err(e) => {
            let _ = writeln!(o, "  none: {e}");
            return;
        }
    };
    // Degrees for display, without a "−0.000" for what is zero to rounding.
    let deg = |x: f64| if x.abs() < 1e-9 { 0.0 } else { x.to_degrees() };
    let e = rest.euler();
    let z = rest.position_ned.z;
    let r = quat_to_matrix(&rest.attitude);
    let frac = b.submerged_fraction(z + (r * b.r_b).z);
    match buoyancy(b, env) {
        Buoyancy::Surface => {
            let _ = writeln!(
                o,
                "  floats at its draft: CO {:.4} m {} the waterline of its restoring model",
                z.abs(),
                if z >= 0.0 { "below" } else { "above" }
            );
        }
        Buoyancy::Floats { net_n } => {
            let _ = writeln!(
                o,
                "  floats awash (net buoyancy {net_n:+.4} N): CO {z:.4} m deep, {:.1} % of the hull submerged",
                100.0 * frac
            );
        }
        Buoyancy::Neutral => {
            let _ = writeln!(
                o,
                "  neutral: rests at any depth once fully submerged (shallowest: CO {z:.4} m deep, the hull's top at the surface)"
            );
        }
        Buoyancy::Sinks { net_n } => {
            let _ = writeln!(
                o,
                "  sinks (net buoyancy {net_n:+.4} N): no rest in the water column; it settles on the seafloor at {} m",
                env.seafloor_depth
            );
        }
    }
    let _ = writeln!(
        o,
        "  trim {:+.3}° ({}), heel {:+.3}° ({})",
        deg(e.pitch),
        match deg(e.pitch) {
            p if p > 0.0 => "bow up",
            p if p < 0.0 => "bow down",
            _ => "level",
        },
        deg(e.roll),
        match deg(e.roll) {
            r if r > 0.0 => "to starboard",
            r if r < 0.0 => "to port",
            _ => "upright",
        }
    );
    let s = &v.initial;
    let ie = s.euler();
    let _ = writeln!(
        o,
        "  starts at N {:.3}  E {:.3}  D {:.4} m, roll {:+.3}° pitch {:+.3}° yaw {:+.3}°{}",
        s.position_ned.x,
        s.position_ned.y,
        s.position_ned.z,
        deg(ie.roll),
        deg(ie.pitch),
        deg(ie.yaw),
        if s.velocity_body.norm() + s.rates_body.norm() > 0.0 {
            ", moving (from [initial])"
        } else {
            ""
        }
    );
}

fn links_report(o: &mut String, v: &Vehicle) {
    let maps = [
        ("ArduPilot servo channels", &v.ardupilot_channels),
        (
            "MAVLink PWM (SERVO_OUTPUT_RAW) channels",
            &v.mavlink_pwm_channels,
        ),
    ];
    for (title, chans) in maps {
        if chans.is_empty() {
            continue;
        }
        let _ = writeln!(o, "\n{title}");
        for c in chans {
            let _ = writeln!(
                o,
                "  SERVO{:<2} → {:<14} {:.0}/{:.0}/{:.0} µs{}{}",
                c.channel,
                v.actuators[c.actuator].name,
                c.pwm.min_us,
                c.pwm.trim_us,
                c.pwm.max_us,
                if c.pwm.reversed { " reversed" } else { "" },
                c.function
                    .map(|f| format!("  (function {f})"))
                    .unwrap_or_default()
            );
        }
    }
    if !v.px4_controls.is_empty() {
        let _ = writeln!(
            o,
            "\nPX4 HIL_ACTUATOR_CONTROLS{}",
            v.px4_airframe
                .map(|a| format!(" (airframe {a})"))
                .unwrap_or_default()
        );
        for c in &v.px4_controls {
            let _ = writeln!(
                o,
                "  controls[{}] → {}{}",
                c.index,
                v.actuators[c.actuator].name,
                if c.reversed { " reversed" } else { "" }
            );
        }
    }
    launch_report(o, v);
}

/// What `launch` starts for each autopilot.
fn launch_report(o: &mut String, v: &Vehicle) {
    let files = |paths: &[std::path::PathBuf]| {
        paths
            .iter()
            .map(|p| match crate::catalogue::read(p) {
                Ok(_) => p.display().to_string(),
                Err(_) => format!("{} (missing: launch will refuse)", p.display()),
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(a) = &v.autopilots.ardupilot {
        let _ = writeln!(
            o,
            "
launch --autopilot ardupilot: {}{}, --defaults {}{}{}",
            a.binary.as_str(),
            if a.frame.is_empty() {
                String::new()
            } else {
                format!(" (frame {})", a.frame)
            },
            a.defaults.join(", "),
            if a.defaults.is_empty() { "" } else { ", " },
            files(&a.params)
        );
    }
    if let Some(p) = &v.autopilots.px4 {
        let _ = writeln!(
            o,
            "{}launch --autopilot px4: airframe {}{}",
            if v.autopilots.ardupilot.is_some() {
                ""
            } else {
                "\n"
            },
            p.airframe,
            if p.params.is_empty() {
                String::new()
            } else {
                format!(", parameters from {}", files(&p.params))
            }
        );
    }
}
