//! From a parsed vehicle file to a [`Vehicle`]: every physical check, every derived matrix.

use super::schema::*;
use super::ConfigError;
use crate::actuators::fin::{Fin, Incidence};
use crate::actuators::foil::FoilCoefficients;
use crate::actuators::propeller::{Propeller, PropellerThrust};
use crate::actuators::thruster_table::ThrusterTable;
use crate::actuators::{Actuator, ActuatorKind, Battery, PwmMap, TableThruster, MAX_ACTUATORS};
use crate::math::{Euler, GeoPoint};
use crate::physics::fossen::hmtrx;
use crate::physics::hydrodynamics::{hoerner, CrossFlowDrag, Damping, HullLiftDrag, StripRule};
use crate::physics::marine::SeafloorContact;
use crate::physics::wheeled::{JointDynamics, WheeledKind, WheeledRobot};
use crate::physics::wind_load::WindLoad;
use crate::physics::{BodyState, Environment, HeaveForce, MarineBody, Restoring};
use crate::start::{initial_from_file, FilePose, StartError};
use crate::vehicle::{
    ArduPilotSetup, AutopilotSetups, ChannelMap, ControlMap, Dynamics, Px4Setup, Vehicle,
};
use nalgebra::{Matrix3, Matrix6, Unit, Vector3, Vector6};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Most strips a cross-flow drag integral may have.
pub const MAX_CROSS_FLOW_STRIPS: usize = 1000;

struct Checker<'a> {
    path: &'a Path,
}

impl Checker<'_> {
    fn invalid(&self, key: &str, reason: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.to_path_buf(),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    fn finite(&self, key: &str, x: f64) -> Result<f64, ConfigError> {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.invalid(key, format!("{x} is not a finite number")))
        }
    }

    fn positive(&self, key: &str, x: f64) -> Result<f64, ConfigError> {
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(key, format!("must be positive, got {x}")))
        }
    }

    fn non_negative(&self, key: &str, x: f64) -> Result<f64, ConfigError> {
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(key, format!("must be zero or positive, got {x}")))
        }
    }

    fn vec3(&self, key: &str, v: [f64; 3]) -> Result<Vector3<f64>, ConfigError> {
        for x in v {
            self.finite(key, x)?;
        }
        Ok(Vector3::from(v))
    }

    fn unit(&self, key: &str, v: [f64; 3]) -> Result<Unit<Vector3<f64>>, ConfigError> {
        let v = self.vec3(key, v)?;
        if v.norm() < 1e-9 {
            return Err(self.invalid(key, "a direction must not be the zero vector"));
        }
        Ok(Unit::new_normalize(v))
    }

    fn relative_path(&self, file: &str) -> PathBuf {
        crate::catalogue::beside(self.path, file)
    }
}

fn build_battery(c: &Checker, b: &BatterySection) -> Result<Battery, ConfigError> {
    let open_circuit_voltage = c.positive("battery.voltage_v", b.voltage_v)?;
    let min_voltage = c.non_negative("battery.min_voltage_v", b.min_voltage_v)?;
    let capacity_ah = b
        .capacity_ah
        .map(|x| c.positive("battery.capacity_ah", x))
        .transpose()?;
    let empty_voltage = match (capacity_ah, b.empty_voltage_v) {
        (None, Some(_)) => {
            return Err(c.invalid(
                "battery.empty_voltage_v",
                "means nothing without battery.capacity_ah (the charge that takes the pack there)",
            ))
        }
        (None, None) => open_circuit_voltage,
        (Some(_), given) => {
            let (key, v) = match given {
                Some(v) => ("battery.empty_voltage_v", v),
                None => (
                    "battery.empty_voltage_v (default: min_voltage_v)",
                    min_voltage,
                ),
            };
            if !(v.is_finite() && v > 0.0 && v < open_circuit_voltage) {
                return Err(c.invalid(
                    key,
                    format!(
                        "the empty pack's open-circuit voltage must be positive and below voltage_v ({open_circuit_voltage} V), got {v}"
                    ),
                ));
            }
            v
        }
    };
    Ok(Battery {
        open_circuit_voltage,
        internal_resistance: c
            .non_negative("battery.internal_resistance_ohm", b.internal_resistance_ohm)?,
        min_voltage,
        capacity_ah,
        empty_voltage,
    })
}

/// True if a symmetric matrix is positive definite (Cholesky succeeds).
fn positive_definite<const N: usize>(m: &nalgebra::SMatrix<f64, N, N>) -> bool
where
    nalgebra::Const<N>: nalgebra::DimMin<nalgebra::Const<N>, Output = nalgebra::Const<N>>,
{
    let sym = (m + m.transpose()) * 0.5;
    sym.cholesky().is_some()
}

pub fn build_vehicle(file: &VehicleFile, path: &Path) -> Result<Vehicle, ConfigError> {
    let c = Checker { path };
    if file.vehicle.name.trim().is_empty() {
        return Err(c.invalid("vehicle.name", "must not be empty"));
    }

    let env_s = &file.environment;
    let environment = Environment {
        water_density: c.positive("environment.water_density_kg_m3", env_s.water_density_kg_m3)?,
        gravity: c.positive("environment.gravity_m_s2", env_s.gravity_m_s2)?,
        current_ned: c.vec3("environment.current_ned_m_s", env_s.current_ned_m_s)?,
        seafloor_depth: c.positive("environment.seafloor_depth_m", env_s.seafloor_depth_m)?,
        air_pressure: c.positive("environment.air_pressure_pa", env_s.air_pressure_pa)?,
        water_temperature_c: c
            .finite("environment.water_temperature_c", env_s.water_temperature_c)?,
        air_temperature_c: c.finite("environment.air_temperature_c", env_s.air_temperature_c)?,
        // Calm: a scenario's sea (src/sea/) sets these every step.
        ..Environment::default()
    };
    let h = &env_s.home;
    if !(h.lat_deg.is_finite() && (-90.0..=90.0).contains(&h.lat_deg)) {
        return Err(c.invalid(
            "environment.home.lat_deg",
            format!("must be within −90..90°, got {}", h.lat_deg),
        ));
    }
    if !(h.lon_deg.is_finite() && (-180.0..=180.0).contains(&h.lon_deg)) {
        return Err(c.invalid(
            "environment.home.lon_deg",
            format!("must be within −180..180°, got {}", h.lon_deg),
        ));
    }
    let home = GeoPoint {
        lat_deg: h.lat_deg,
        lon_deg: h.lon_deg,
        alt_m: c.finite("environment.home.alt_m", h.alt_m)?,
    };

    let (dynamics, actuators) = match file.vehicle.kind {
        VehicleKind::Ground => {
            if file.body.is_some() || file.hydrostatics.is_some() {
                return Err(c.invalid(
                    "body",
                    "a ground vehicle has [wheeled], not [body] or [hydrostatics]",
                ));
            }
            if !file.actuators.is_empty() {
                return Err(c.invalid(
                    "actuators",
                    "a ground vehicle's command inputs come from its [wheeled] model; map them in [ardupilot] / [px4] by name",
                ));
            }
            let robot = build_wheeled(&c, file)?;
            let inputs = robot
                .kind
                .inputs()
                .iter()
                .map(|n| Actuator {
                    name: n.to_string(),
                    pwm: PwmMap::default(),
                    kind: ActuatorKind::Input,
                })
                .collect();
            (Dynamics::Wheeled(robot), inputs)
        }
        _ => {
            if file.wheeled.is_some() {
                return Err(c.invalid("wheeled", "[wheeled] is for kind = \"ground\""));
            }
            (
                Dynamics::Marine(build_body(&c, file, &environment)?),
                build_actuators(&c, &file.actuators)?,
            )
        }
    };
    let index: HashMap<&str, usize> = actuators
        .iter()
        .enumerate()
        .map(|(i, a)| (a.name.as_str(), i))
        .collect();

    let battery = match &file.battery {
        None => None,
        Some(b) => Some(build_battery(&c, b)?),
    };
    let fixed_voltage = file
        .actuators
        .iter()
        .find_map(|a| match &a.model {
            ActuatorModel::TableThruster(t) => Some(t.voltage_v),
            _ => None,
        })
        .unwrap_or(16.0);

    if let (Dynamics::Wheeled(_), Some(_)) = (&dynamics, &file.battery) {
        return Err(c.invalid(
            "battery",
            "a ground robot's wheels are speed-controlled: no battery model",
        ));
    }
    let ardupilot_channels = match &file.ardupilot {
        Some(m) => build_channels(&c, "ardupilot", &m.channels, &index, &actuators)?,
        None => Vec::new(),
    };
    let mavlink_pwm_channels = match &file.mavlink_pwm {
        Some(m) => build_channels(&c, "mavlink_pwm", &m.channels, &index, &actuators)?,
        None => ardupilot_channels.clone(),
    };
    let (px4_controls, px4_airframe) = match &file.px4 {
        None => (Vec::new(), None),
        Some(p) => {
            let mut out = Vec::new();
            for (k, ctl) in p.controls.iter().enumerate() {
                let key = format!("px4.controls[{k}]");
                if ctl.index >= 16 {
                    return Err(c.invalid(
                        &format!("{key}.index"),
                        format!(
                            "HIL_ACTUATOR_CONTROLS has 16 controls (0..15), got {}",
                            ctl.index
                        ),
                    ));
                }
                let actuator = *index.get(ctl.actuator.as_str()).ok_or_else(|| {
                    c.invalid(
                        &format!("{key}.actuator"),
                        format!("no actuator named `{}`", ctl.actuator),
                    )
                })?;
                out.push(ControlMap {
                    index: ctl.index,
                    actuator,
                    reversed: ctl.reversed,
                });
            }
            (out, p.airframe)
        }
    };

    let init = &file.initial;
    let euler = match init.euler_deg {
        None => None,
        Some(e) => {
            for x in e {
                c.finite("initial.euler_deg", x)?;
            }
            if matches!(dynamics, Dynamics::Wheeled(_)) && (e[0] != 0.0 || e[1] != 0.0) {
                return Err(c.invalid(
                    "initial.euler_deg",
                    "a ground robot starts level: roll and pitch must be 0",
                ));
            }
            Some(Euler {
                roll: e[0].to_radians(),
                pitch: e[1].to_radians(),
                yaw: e[2].to_radians(),
            })
        }
    };
    let position_ned = match init.position_ned_m {
        None => None,
        Some(p) => Some(c.vec3("initial.position_ned_m", p)?),
    };
    let pose = FilePose {
        position_ned,
        euler,
    };
    let at_rest = initial_from_file(&dynamics, &environment, &pose).map_err(|e| {
        let key = match e {
            StartError::Equilibrium(_) => "body (cg_m, cb_m, weights)",
            _ => "initial.position_ned_m",
        };
        c.invalid(key, e.to_string())
    })?;
    let initial = BodyState {
        velocity_body: c.vec3("initial.velocity_body_m_s", init.velocity_body_m_s)?,
        rates_body: c.vec3("initial.rates_body_rad_s", init.rates_body_rad_s)?,
        ..at_rest
    };

    check_sensors(&c, &file.sensors)?;
    let autopilots = build_autopilot_setups(&c, file, px4_airframe)?;
    let tether = match &file.tether {
        None => None,
        Some(s) => {
            if matches!(dynamics, Dynamics::Wheeled(_)) {
                return Err(c.invalid("tether", "[tether] is for marine craft"));
            }
            let invalid = |key: &str, reason: String| c.invalid(&format!("tether.{key}"), reason);
            let t = super::tether::build_tether(s, environment.water_density, &invalid)?;
            let water = crate::physics::tether::Water::of(&environment);
            if let Some((key, why)) = t.refusal(&initial, &water) {
                return Err(invalid(key, why));
            }
            Some(t)
        }
    };

    Ok(Vehicle {
        name: file.vehicle.name.clone(),
        description: file.vehicle.description.clone(),
        kind: file.vehicle.kind,
        dynamics,
        actuators,
        battery,
        fixed_voltage,
        environment,
        home,
        initial,
        ardupilot_channels,
        mavlink_pwm_channels,
        px4_controls,
        px4_airframe,
        sensors: file.sensors.clone(),
        autopilots,
        tether,
    })
}

/// How `launch` starts each autopilot for this vehicle: the `[ardupilot]` binary and parameter
/// files, the `[px4]` airframe and its overrides. The files are read by `launch`, not here: a
/// copy of a catalogue file elsewhere still simulates (`check` says which are missing).
fn build_autopilot_setups(
    c: &Checker,
    file: &VehicleFile,
    px4_airframe: Option<u32>,
) -> Result<AutopilotSetups, ConfigError> {
    let ours = |_section: &str, files: &[String]| -> Result<Vec<PathBuf>, ConfigError> {
        Ok(files.iter().map(|f| c.relative_path(f)).collect())
    };
    let ardupilot = match &file.ardupilot {
        Some(a) => match a.binary {
            Some(binary) => Some(ArduPilotSetup {
                binary,
                frame: a.frame.clone().unwrap_or_default(),
                defaults: a.defaults.clone(),
                params: ours("ardupilot", &a.params)?,
            }),
            None if !a.defaults.is_empty() || !a.params.is_empty() || a.frame.is_some() => {
                return Err(c.invalid(
                    "ardupilot.binary",
                    "parameter files or a frame without the binary they are for: give `binary = \"ardusub\"` or `\"ardurover\"`",
                ))
            }
            None => None,
        },
        None => None,
    };
    let px4 = match (&file.px4, px4_airframe) {
        (Some(p), Some(airframe)) => Some(Px4Setup {
            airframe,
            params: ours("px4", &p.params)?,
        }),
        (Some(p), None) if !p.params.is_empty() => {
            return Err(c.invalid(
                "px4.airframe",
                "parameter overrides without the airframe they are for",
            ))
        }
        _ => None,
    };
    Ok(AutopilotSetups { ardupilot, px4 })
}

fn build_body(
    c: &Checker,
    file: &VehicleFile,
    env: &Environment,
) -> Result<MarineBody, ConfigError> {
    let b = file.body.as_ref().ok_or_else(|| {
        c.invalid(
            "body",
            "a marine vehicle needs a [body] table (mass, inertia, volume)",
        )
    })?;
    let mass = c.positive("body.mass_kg", b.mass_kg)?;
    let inertia: Matrix3<f64> = b.inertia_kg_m2.0;
    for x in inertia.iter() {
        c.finite("body.inertia_kg_m2", *x)?;
    }
    if (inertia - inertia.transpose()).abs().max() > 1e-9 * inertia.abs().max().max(1.0) {
        return Err(c.invalid("body.inertia_kg_m2", "the inertia matrix must be symmetric"));
    }
    if !positive_definite(&inertia) {
        return Err(c.invalid(
            "body.inertia_kg_m2",
            "the inertia matrix is not positive definite (a principal moment is zero or negative, or the products of inertia are too large)",
        ));
    }
    let r_g = c.vec3("body.cg_m", b.cg_m)?;
    let r_b = c.vec3("body.cb_m", b.cb_m)?;
    let volume = c.non_negative("body.displaced_volume_m3", b.displaced_volume_m3)?;
    let height = match b.height_m {
        Some(h) => c.positive("body.height_m", h)?,
        None => volume.cbrt().max(0.05),
    };

    let hy = &file.hydrodynamics;
    let m_a = hy.added_mass.map(|m| m.0).unwrap_or_else(Matrix6::zeros);
    for i in 0..6 {
        if m_a[(i, i)] < 0.0 || !m_a[(i, i)].is_finite() {
            return Err(c.invalid(
                "hydrodynamics.added_mass",
                format!(
                    "give added mass as positive magnitudes (−X_u̇ …); entry {} is {}",
                    i + 1,
                    m_a[(i, i)]
                ),
            ));
        }
    }
    let d_lin = hy
        .linear_damping
        .map(|m| m.0)
        .unwrap_or_else(Matrix6::zeros);
    for i in 0..6 {
        c.non_negative("hydrodynamics.linear_damping (diagonal)", d_lin[(i, i)])?;
        c.non_negative("hydrodynamics.quadratic_damping", hy.quadratic_damping[i])?;
        c.non_negative(
            "hydrodynamics.linear_damping_decay_s_per_m",
            hy.linear_damping_decay_s_per_m[i],
        )?;
    }
    let damping = Damping::new(
        d_lin,
        Vector6::from(hy.quadratic_damping),
        Vector6::from(hy.linear_damping_decay_s_per_m),
    );

    let restoring = match file.vehicle.kind {
        VehicleKind::Submerged | VehicleKind::Ground => {
            if file.hydrostatics.is_some() {
                return Err(c.invalid(
                    "hydrostatics",
                    "a submerged vehicle floats by its CB and volume; [hydrostatics] is for kind = \"surface\"",
                ));
            }
            Restoring::Submerged { height }
        }
        VehicleKind::Surface => {
            let hs = file.hydrostatics.as_ref().ok_or_else(|| {
                c.invalid("hydrostatics", "a surface vehicle needs [hydrostatics] (restoring_matrix, or waterplane area and GMs)")
            })?;
            let displaced = env.water_density * volume;
            if (displaced - mass).abs() > 0.02 * mass {
                return Err(c.invalid(
                    "body.displaced_volume_m3",
                    format!(
                        "a surface craft must float at z = 0: ρ·V = {displaced:.2} kg but the mass is {mass:.2} kg (use [[hydrostatics.unbalanced_weights]] for weight beyond the equilibrium)"
                    ),
                ));
            }
            let g_matrix = match (&hs.restoring_matrix, hs.waterplane_area_m2) {
                (Some(g), None) => g.0,
                (None, Some(awp)) => {
                    let awp = c.positive("hydrostatics.waterplane_area_m2", awp)?;
                    let gm_t = hs
                        .gm_transverse_m
                        .ok_or_else(|| c.invalid("hydrostatics.gm_transverse_m", "required with waterplane_area_m2"))?;
                    let gm_l = hs
                        .gm_longitudinal_m
                        .ok_or_else(|| c.invalid("hydrostatics.gm_longitudinal_m", "required with waterplane_area_m2"))?;
                    let rg = env.water_density * env.gravity;
                    let g_cf = Matrix6::from_diagonal(&Vector6::new(
                        0.0,
                        0.0,
                        rg * awp,
                        rg * volume * c.finite("hydrostatics.gm_transverse_m", gm_t)?,
                        rg * volume * c.finite("hydrostatics.gm_longitudinal_m", gm_l)?,
                        0.0,
                    ));
                    let cf = hs.center_of_flotation_m;
                    let hm = hmtrx(&Vector3::new(cf[0], cf[1], 0.0));
                    hm.transpose() * g_cf * hm
                }
                (Some(_), Some(_)) => {
                    return Err(c.invalid("hydrostatics", "give either restoring_matrix or waterplane_area_m2 with the GMs, not both"))
                }
                (None, None) => {
                    return Err(c.invalid("hydrostatics", "needs restoring_matrix, or waterplane_area_m2 with gm_transverse_m and gm_longitudinal_m"))
                }
            };
            for k in 2..5 {
                if g_matrix[(k, k)].is_nan() || g_matrix[(k, k)] <= 0.0 {
                    return Err(c.invalid(
                        "hydrostatics",
                        format!("restoring stiffness G{0}{0} = {1} must be positive (heave, roll and pitch must be stable)", k + 1, g_matrix[(k, k)]),
                    ));
                }
            }
            let mut unbalanced = Vec::new();
            for (k, w) in hs.unbalanced_weights.iter().enumerate() {
                let key = format!("hydrostatics.unbalanced_weights[{k}]");
                unbalanced.push((
                    c.non_negative(&format!("{key}.mass_kg"), w.mass_kg)?,
                    c.vec3(&format!("{key}.position_m"), w.position_m)?,
                ));
            }
            Restoring::Surface {
                g_matrix,
                unbalanced_weights: unbalanced,
                heave: match hs.heave_force {
                    HeaveForceName::Vertical => HeaveForce::Vertical,
                    HeaveForceName::BodyAxis => HeaveForce::BodyAxis,
                },
            }
        }
    };

    // Seafloor contact: stiff enough to hold the vehicle within centimetres, critically damped.
    let points: Vec<Vector3<f64>> = match &b.contact_points_m {
        Some(ps) if !ps.is_empty() => ps
            .iter()
            .map(|p| c.vec3("body.contact_points_m", *p))
            .collect::<Result<_, _>>()?,
        Some(_) => {
            return Err(c.invalid(
                "body.contact_points_m",
                "give at least one point or leave the key out",
            ))
        }
        None => vec![Vector3::new(0.0, 0.0, height / 2.0)],
    };

    let mut body = MarineBody::new(
        mass,
        inertia,
        r_g,
        r_b,
        volume,
        m_a,
        damping,
        restoring,
        SeafloorContact {
            points: Vec::new(),
            stiffness: 0.0,
            damping: 0.0,
            friction: 0.5,
        },
    )
    .ok_or_else(|| {
        c.invalid(
            "hydrodynamics.added_mass",
            "the total mass matrix M_RB + M_A is singular",
        )
    })?;
    if !positive_definite(&body.m_total) {
        return Err(c.invalid(
            "hydrodynamics.added_mass",
            "the total mass matrix M_RB + M_A is not positive definite",
        ));
    }
    let heave_mass = body.m_total[(2, 2)];
    let omega = 2.0 * std::f64::consts::PI * 4.0;
    let n = points.len() as f64;
    body.set_contact(SeafloorContact {
        stiffness: heave_mass * omega * omega / n,
        damping: 2.0 * heave_mass * omega / n,
        friction: 0.5,
        points,
    });

    if !hy.added_mass_coriolis_zeroed.is_empty() {
        let mut mask = Matrix6::from_element(1.0);
        for [i, j] in &hy.added_mass_coriolis_zeroed {
            if *i >= 6 || *j >= 6 {
                return Err(c.invalid(
                    "hydrodynamics.added_mass_coriolis_zeroed",
                    format!("index [{i}, {j}] is outside 0..5"),
                ));
            }
            mask[(*i, *j)] = 0.0;
        }
        body.set_ca_mask(mask);
    }
    if let Some(cf) = &hy.cross_flow {
        let length = c.positive("hydrodynamics.cross_flow.length_m", cf.length_m)?;
        let beam = c.positive("hydrodynamics.cross_flow.beam_m", cf.beam_m)?;
        let draft = c.positive("hydrodynamics.cross_flow.draft_m", cf.draft_m)?;
        if cf.strips == 0 {
            return Err(c.invalid("hydrodynamics.cross_flow.strips", "must be at least 1"));
        }
        // Past a thousand the integral does not change (a hundred million strips, summed
        // one by one as they were then, once made a step take seconds; the sum is in closed
        // form now, exact in f64 to far more strips than this).
        if cf.strips > MAX_CROSS_FLOW_STRIPS {
            return Err(c.invalid(
                "hydrodynamics.cross_flow.strips",
                format!(
                    "{} strips: at most {MAX_CROSS_FLOW_STRIPS} (20 are plenty)",
                    cf.strips
                ),
            ));
        }
        body.cross_flow = Some(CrossFlowDrag {
            length,
            draft,
            drag_coefficient: match cf.drag_coefficient {
                Some(cd) => c.non_negative("hydrodynamics.cross_flow.drag_coefficient", cd)?,
                None => hoerner(beam, draft),
            },
            strips: cf.strips,
            rule: match cf.integration {
                StripIntegration::Trapezoid => StripRule::Trapezoid,
                StripIntegration::NodeSum => StripRule::NodeSum,
            },
        });
    }
    if let Some(w) = &file.wind {
        if !matches!(body.restoring, Restoring::Surface { .. }) {
            return Err(c.invalid(
                "wind",
                "is for surface craft (a submerged body has no topsides)",
            ));
        }
        body.wind_load = Some(WindLoad {
            frontal_area: c.positive("wind.frontal_area_m2", w.frontal_area_m2)?,
            lateral_area: c.positive("wind.lateral_area_m2", w.lateral_area_m2)?,
            length: c.positive("wind.length_m", w.length_m)?,
            c_x: c.non_negative("wind.c_x", w.c_x)?,
            c_y: c.non_negative("wind.c_y", w.c_y)?,
            c_n: c.finite("wind.c_n", w.c_n)?,
            center: c.vec3("wind.center_m", w.center_m)?,
        });
    }
    if let Some([l, b]) = file.hydrostatics.as_ref().and_then(|h| h.waterplane_m) {
        body.waterplane = Some([
            c.positive("hydrostatics.waterplane_m", l)?,
            c.positive("hydrostatics.waterplane_m", b)?,
        ]);
    }
    if let Some(hl) = &hy.hull_lift_drag {
        body.hull_lift_drag = Some(HullLiftDrag {
            span: c.positive("hydrodynamics.hull_lift_drag.span_m", hl.span_m)?,
            area: c.positive("hydrodynamics.hull_lift_drag.area_m2", hl.area_m2)?,
            cd0: c.non_negative("hydrodynamics.hull_lift_drag.cd0", hl.cd0)?,
            oswald: c.positive(
                "hydrodynamics.hull_lift_drag.oswald_efficiency",
                hl.oswald_efficiency,
            )?,
        });
    }
    Ok(body)
}

fn pwm_map(c: &Checker, key: &str, p: &PwmSection) -> Result<PwmMap, ConfigError> {
    if !(p.min_us < p.trim_us && p.trim_us < p.max_us) {
        return Err(c.invalid(
            key,
            format!(
                "needs min_us < trim_us < max_us, got {} / {} / {}",
                p.min_us, p.trim_us, p.max_us
            ),
        ));
    }
    Ok(PwmMap {
        min_us: p.min_us,
        trim_us: p.trim_us,
        max_us: p.max_us,
        reversed: p.reversed,
    })
}

fn build_actuators(
    c: &Checker,
    sections: &[ActuatorSection],
) -> Result<Vec<Actuator>, ConfigError> {
    if sections.len() > MAX_ACTUATORS {
        return Err(c.invalid(
            "actuators",
            format!("at most {MAX_ACTUATORS} actuators, got {}", sections.len()),
        ));
    }
    let mut tables: HashMap<PathBuf, Arc<ThrusterTable>> = HashMap::new();
    let mut out: Vec<Actuator> = Vec::new();
    for (k, section) in sections.iter().enumerate() {
        let key = format!("actuators[{k}] ({})", section.name);
        if section.name.trim().is_empty() {
            return Err(c.invalid(&format!("actuators[{k}].name"), "must not be empty"));
        }
        if out.iter().any(|a| a.name == section.name) {
            return Err(c.invalid(&key, format!("two actuators are named `{}`", section.name)));
        }
        let pwm = pwm_map(c, &format!("{key}.pwm"), &section.pwm)?;
        let position = c.vec3(&format!("{key}.position_m"), section.position_m)?;
        let time_constant =
            c.non_negative(&format!("{key}.time_constant_s"), section.time_constant_s)?;
        let kind = match &section.model {
            ActuatorModel::TableThruster(t) => {
                let table_path = c.relative_path(&t.table);
                let table = match tables.get(&table_path) {
                    Some(t) => t.clone(),
                    None => {
                        let loaded = Arc::new(ThrusterTable::from_csv(&table_path)?);
                        tables.insert(table_path, loaded.clone());
                        loaded
                    }
                };
                ActuatorKind::TableThruster(TableThruster::new(
                    position,
                    c.unit(&format!("{key}.direction"), t.direction)?,
                    table,
                    // The table is indexed by the ESC's pulse width: 1100/1500/1900.
                    PwmMap::default(),
                    time_constant,
                ))
            }
            ActuatorModel::Propeller(p) => {
                ActuatorKind::Propeller(build_propeller(c, &key, p, position, time_constant)?)
            }
            ActuatorModel::Fin { fin, lift } => {
                ActuatorKind::Fin(build_fin(c, &key, fin, lift, position, time_constant)?)
            }
        };
        let actuator = Actuator {
            name: section.name.clone(),
            pwm,
            kind,
        };
        out.push(actuator);
    }
    Ok(out)
}

fn build_propeller(
    c: &Checker,
    key: &str,
    p: &PropellerSection,
    position: Vector3<f64>,
    time_constant: f64,
) -> Result<Propeller, ConfigError> {
    let n_max = c.positive(&format!("{key}.shaft_speed_max"), p.shaft_speed_max)?;
    let n_min = match p.shaft_speed_min {
        Some(n) if n.is_finite() && n <= 0.0 => n,
        Some(n) => {
            return Err(c.invalid(
                &format!("{key}.shaft_speed_min"),
                format!("must be zero or negative, got {n}"),
            ))
        }
        None => -n_max,
    };
    let to_rev_per_s = match p.shaft_speed_unit {
        ShaftSpeedUnit::RadS => 1.0 / (2.0 * std::f64::consts::PI),
        ShaftSpeedUnit::Rpm => 1.0 / 60.0,
    };
    let thrust = match (p.k_forward, p.diameter_m) {
        (Some(kf), None) => PropellerThrust::Quadratic {
            k_forward: c.non_negative(&format!("{key}.k_forward"), kf)?,
            k_reverse: c.non_negative(&format!("{key}.k_reverse"), p.k_reverse.unwrap_or(kf))?,
        },
        (None, Some(d)) => {
            let need = |name: &str, v: Option<f64>| {
                v.ok_or_else(|| {
                    c.invalid(
                        &format!("{key}.{name}"),
                        "required by the open-water model (diameter_m)",
                    )
                })
            };
            let kt0 = need("kt0", p.kt0)?;
            let kq0 = need("kq0", p.kq0)?;
            let j_max = c.positive(&format!("{key}.j_max"), need("j_max", p.j_max)?)?;
            PropellerThrust::OpenWater {
                diameter: c.positive(&format!("{key}.diameter_m"), d)?,
                kt0,
                kt_slope: (need("kt_at_j_max", p.kt_at_j_max)? - kt0) / j_max,
                kq0,
                kq_slope: (need("kq_at_j_max", p.kq_at_j_max)? - kq0) / j_max,
                wake_fraction: c.finite(&format!("{key}.wake_fraction"), p.wake_fraction)?,
            }
        }
        (Some(_), Some(_)) => return Err(c.invalid(
            key,
            "give either k_forward (quadratic model) or diameter_m (open-water model), not both",
        )),
        (None, None) => {
            return Err(c.invalid(
                key,
                "needs k_forward (quadratic model) or diameter_m with kt0… (open-water model)",
            ))
        }
    };
    Ok(Propeller {
        position,
        direction: c.unit(&format!("{key}.direction"), p.direction)?,
        shaft_speed_max: n_max,
        shaft_speed_min: n_min,
        to_rev_per_s,
        time_constant,
        thrust,
        thrust_deduction: c.finite(&format!("{key}.thrust_deduction"), p.thrust_deduction)?,
        torque_reaction_factor: c.finite(
            &format!("{key}.torque_reaction_factor"),
            p.torque_reaction_factor,
        )?,
    })
}

fn build_fin(
    c: &Checker,
    key: &str,
    f: &FinSection,
    lift: &LiftModelSection,
    position: Vector3<f64>,
    time_constant: f64,
) -> Result<Fin, ConfigError> {
    let hinge = c.unit(&format!("{key}.hinge_axis"), f.hinge_axis)?;
    let chord0 = c.unit(&format!("{key}.chord_direction"), f.chord_direction)?;
    if hinge.dot(&chord0).abs() > 1e-6 {
        return Err(c.invalid(
            &format!("{key}.chord_direction"),
            "the chord must be perpendicular to the hinge axis",
        ));
    }
    let coefficients = match lift {
        LiftModelSection::Linear(l) => FoilCoefficients::Linear {
            cl_alpha: c.finite(&format!("{key}.lift.cl_alpha_per_rad"), l.cl_alpha_per_rad)?,
            cd0: c.non_negative(&format!("{key}.lift.cd0"), l.cd0)?,
            cd_alpha2: c.non_negative(
                &format!("{key}.lift.cd_alpha2_per_rad2"),
                l.cd_alpha2_per_rad2,
            )?,
        },
        LiftModelSection::Table(t) => {
            FoilCoefficients::from_csv(&c.relative_path(&t.file), &t.source, t.reynolds)?
        }
    };
    let max_deflection = c
        .positive(&format!("{key}.max_deflection_deg"), f.max_deflection_deg)?
        .to_radians();
    Ok(Fin {
        position,
        hinge_axis: hinge,
        chord: chord0,
        area: c.positive(&format!("{key}.area_m2"), f.area_m2)?,
        chord_length: match f.chord_m {
            Some(ch) => c.positive(&format!("{key}.chord_m"), ch)?,
            None => f.area_m2.sqrt(),
        },
        max_deflection,
        rate_limit: match f.rate_limit_deg_s {
            Some(r) => c
                .positive(&format!("{key}.rate_limit_deg_s"), r)?
                .to_radians(),
            None => f64::INFINITY,
        },
        time_constant,
        coefficients,
        incidence: match f.incidence {
            FinIncidence::LocalFlow => Incidence::LocalFlow,
            FinIncidence::Deflection => Incidence::DeflectionOnly,
        },
    })
}

fn build_channels(
    c: &Checker,
    section: &str,
    channels: &[ChannelSection],
    index: &HashMap<&str, usize>,
    actuators: &[Actuator],
) -> Result<Vec<ChannelMap>, ConfigError> {
    let mut out: Vec<ChannelMap> = Vec::new();
    for (k, ch) in channels.iter().enumerate() {
        let key = format!("{section}.channels[{k}]");
        if !(1..=32).contains(&ch.channel) {
            return Err(c.invalid(
                &format!("{key}.channel"),
                format!("servo channels are 1..32, got {}", ch.channel),
            ));
        }
        if out.iter().any(|o| o.channel == ch.channel) {
            return Err(c.invalid(
                &format!("{key}.channel"),
                format!("channel {} is mapped twice", ch.channel),
            ));
        }
        let actuator = *index.get(ch.actuator.as_str()).ok_or_else(|| {
            c.invalid(
                &format!("{key}.actuator"),
                format!("no actuator named `{}`", ch.actuator),
            )
        })?;
        let base = actuators[actuator].pwm;
        let pwm = PwmSection {
            min_us: ch.min_us.unwrap_or(base.min_us),
            trim_us: ch.trim_us.unwrap_or(base.trim_us),
            max_us: ch.max_us.unwrap_or(base.max_us),
            reversed: ch.reversed.unwrap_or(base.reversed),
        };
        out.push(ChannelMap {
            channel: ch.channel,
            actuator,
            pwm: pwm_map(c, &key, &pwm)?,
            function: ch.function,
        });
    }
    Ok(out)
}

fn build_wheeled(c: &Checker, file: &VehicleFile) -> Result<WheeledRobot, ConfigError> {
    let w = file.wheeled.as_ref().ok_or_else(|| {
        c.invalid(
            "wheeled",
            "a ground vehicle needs a [wheeled] table (model, wheel radius, track…)",
        )
    })?;
    let kind = match w.model {
        WheeledModelName::Unicycle => WheeledKind::Unicycle,
        WheeledModelName::Ackermann => WheeledKind::Ackermann,
        WheeledModelName::Omni3 => WheeledKind::Omni3,
        WheeledModelName::Mecanum => WheeledKind::Mecanum,
        WheeledModelName::PseudoOmni => WheeledKind::PseudoOmni,
    };
    let need = |key: &str, v: Option<f64>| {
        v.ok_or_else(|| {
            c.invalid(
                &format!("wheeled.{key}"),
                format!("required by the {:?} model", w.model),
            )
        })
    };
    let radius = c.positive("wheeled.wheel_radius_m", w.wheel_radius_m)?;
    let track = match kind {
        WheeledKind::Omni3 => w.track_m.unwrap_or(0.0),
        _ => c.positive("wheeled.track_m", need("track_m", w.track_m)?)?,
    };
    let wheelbase = match kind {
        WheeledKind::Ackermann | WheeledKind::Mecanum | WheeledKind::PseudoOmni => {
            c.positive("wheeled.wheelbase_m", need("wheelbase_m", w.wheelbase_m)?)?
        }
        _ => w.wheelbase_m.unwrap_or(0.0),
    };
    let center_distance = match kind {
        WheeledKind::Omni3 => c.positive(
            "wheeled.center_distance_m",
            need("center_distance_m", w.center_distance_m)?,
        )?,
        _ => w.center_distance_m.unwrap_or(0.0),
    };
    let steered = matches!(kind, WheeledKind::Ackermann | WheeledKind::PseudoOmni);
    let max_steer = if steered {
        c.positive(
            "wheeled.max_steering_deg",
            need("max_steering_deg", w.max_steering_deg)?,
        )?
        .to_radians()
    } else {
        0.0
    };
    if kind == WheeledKind::Ackermann {
        // The inner wheel reaches 90° when the ICR meets it: keep the ICR outside the track.
        let robot_k = (max_steer.tan() / wheelbase).abs();
        if max_steer >= 80f64.to_radians() || robot_k * track / 2.0 >= 0.9 {
            return Err(c.invalid(
                "wheeled.max_steering_deg",
                "too large for this track and wheelbase: the instantaneous centre of rotation would reach the inner wheel",
            ));
        }
    }
    let wheel = JointDynamics {
        time_constant: c.positive("wheeled.wheel_time_constant_s", w.wheel_time_constant_s)?,
        max: c.positive("wheeled.max_wheel_speed_rad_s", w.max_wheel_speed_rad_s)?,
        max_rate: match w.max_wheel_accel_rad_s2 {
            Some(a) => c.positive("wheeled.max_wheel_accel_rad_s2", a)?,
            None => f64::INFINITY,
        },
    };
    let steering = JointDynamics {
        time_constant: c.positive(
            "wheeled.steering_time_constant_s",
            w.steering_time_constant_s,
        )?,
        max: if steered { max_steer } else { 1.0 },
        max_rate: match w.max_steering_rate_deg_s {
            Some(r) => c
                .positive("wheeled.max_steering_rate_deg_s", r)?
                .to_radians(),
            None => f64::INFINITY,
        },
    };
    let (max_speed, max_yaw_rate) = if kind == WheeledKind::PseudoOmni {
        (
            c.positive(
                "wheeled.max_speed_m_s",
                need("max_speed_m_s", w.max_speed_m_s)?,
            )?,
            c.positive(
                "wheeled.max_yaw_rate_deg_s",
                need("max_yaw_rate_deg_s", w.max_yaw_rate_deg_s)?,
            )?
            .to_radians(),
        )
    } else {
        (w.max_wheel_speed_rad_s * radius, 0.0)
    };
    let height = c.non_negative("wheeled.height_m", w.height_m)?;
    WheeledRobot::new(
        kind,
        radius,
        track,
        wheelbase,
        center_distance,
        wheel,
        steering,
        max_speed,
        max_yaw_rate,
        height,
    )
    .ok_or_else(|| {
        c.invalid(
            "wheeled",
            "the wheel geometry gives a singular kinematic matrix",
        )
    })
}

/// The DVL and acoustic positioning: rates the links can keep, ranges that are ranges.
fn check_sensors(c: &Checker, s: &SensorsSection) -> Result<(), ConfigError> {
    if let Some(d) = &s.dvl {
        let rate = c.positive("sensors.dvl.rate_hz", d.rate_hz)?;
        if rate > 100.0 {
            return Err(c.invalid("sensors.dvl.rate_hz", format!("{rate} Hz: at most 100")));
        }
        c.vec3("sensors.dvl.position_m", d.position_m)?;
        let min = c.non_negative("sensors.dvl.min_altitude_m", d.min_altitude_m)?;
        let max = c.positive("sensors.dvl.max_altitude_m", d.max_altitude_m)?;
        if max <= min {
            return Err(c.invalid(
                "sensors.dvl.max_altitude_m",
                format!("{max} m is not above min_altitude_m = {min} m"),
            ));
        }
        let tilt = c.positive("sensors.dvl.max_tilt_deg", d.max_tilt_deg)?;
        if tilt >= 90.0 {
            return Err(c.invalid("sensors.dvl.max_tilt_deg", format!("{tilt}°: below 90")));
        }
        c.positive("sensors.dvl.max_velocity_m_s", d.max_velocity_m_s)?;
        c.non_negative("sensors.dvl.velocity_noise_m_s", d.velocity_noise_m_s)?;
        c.vec3("sensors.dvl.velocity_bias_m_s", d.velocity_bias_m_s)?;
    }
    if let Some(a) = &s.acoustic {
        let rate = c.positive("sensors.acoustic.rate_hz", a.rate_hz)?;
        if rate > 20.0 {
            return Err(c.invalid("sensors.acoustic.rate_hz", format!("{rate} Hz: at most 20")));
        }
        c.non_negative("sensors.acoustic.noise_m", a.noise_m)?;
        let latency = c.non_negative("sensors.acoustic.latency_s", a.latency_s)?;
        if latency > 10.0 {
            return Err(c.invalid(
                "sensors.acoustic.latency_s",
                format!("{latency} s: at most 10"),
            ));
        }
        c.positive("sensors.acoustic.max_range_m", a.max_range_m)?;
        c.non_negative("sensors.acoustic.min_depth_m", a.min_depth_m)?;
        c.vec3("sensors.acoustic.topside_ned_m", a.topside_ned_m)?;
        c.vec3("sensors.acoustic.locator_m", a.locator_m)?;
    }
    Ok(())
}
