//! `[tether]`, in a vehicle file or a scenario (which replaces the vehicle's): its keys, and
//! their validation into a [`Tether`] with errors that name the key (docs/tether.md).

use crate::physics::tether::line::MAX_SEGMENTS;
use crate::physics::tether::{LineProperties, SlackRule, Tether};
use serde::Deserialize;

/// The fewest segments a file may give: fewer cannot hang in a curve worth the name.
pub const MIN_SEGMENTS: usize = 10;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TetherSection {
    /// Unstretched length out at the start (m).
    pub length_m: f64,
    /// Lumped-mass segments, 10–50.
    #[serde(default = "d_segments")]
    pub segments: usize,
    pub diameter_m: f64,
    /// Mass per metre in air (kg/m).
    pub mass_kg_per_m: f64,
    /// EA (N).
    pub axial_stiffness_n: f64,
    /// Internal damping: BA (N·s), or the damping ratio of the line's highest axial mode
    /// (MoorDyn's `BA = −ζ`); the ratio, 1, by default.
    pub internal_damping_n_s: Option<f64>,
    pub internal_damping_ratio: Option<f64>,
    /// Drag coefficients: across the line (on d·l) and along it (on π·d·l, MoorDyn's CdAx).
    pub cd_normal: f64,
    pub cd_tangential: f64,
    /// Added-mass coefficients across and along the line.
    #[serde(default = "one")]
    pub ca_normal: f64,
    #[serde(default)]
    pub ca_tangential: f64,
    /// Where the tether is made fast on the vehicle (m, FRD from CO).
    pub attachment_m: [f64; 3],
    /// The fixed top end: a dock, a pier (m, NED from home).
    pub top_ned_m: [f64; 3],
    /// Seabed contact per d·l of a node on it (MoorDyn's kBot, cBot): stiffness (Pa/m,
    /// default MoorDyn's 3 MPa/m) and damping (Pa·s/m, default critical for the line).
    #[serde(default = "d_seabed_stiffness")]
    pub seabed_stiffness_pa_per_m: f64,
    pub seabed_damping_pa_s_per_m: Option<f64>,
    /// What a scenario's winch may pay out to and haul in to (m); both default to the
    /// length. The longest is where the tether is taut and the vehicle can go no farther.
    pub min_length_m: Option<f64>,
    pub max_length_m: Option<f64>,
}

fn d_segments() -> usize {
    20
}
fn one() -> f64 {
    1.0
}
fn d_seabed_stiffness() -> f64 {
    3.0e6
}

/// Checks a `[tether]` table into a [`Tether`]. `invalid(key, reason)` makes the caller's
/// error for a key of the table (a vehicle file's names the file and the key, a scenario's
/// the line too); `water_density` is the vehicle's, for the default seabed damping.
pub fn build_tether<E>(
    s: &TetherSection,
    water_density: f64,
    invalid: &dyn Fn(&str, String) -> E,
) -> Result<Tether, E> {
    let positive = |key: &str, x: f64| -> Result<f64, E> {
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(invalid(key, format!("must be positive, got {x}")))
        }
    };
    let non_negative = |key: &str, x: f64| -> Result<f64, E> {
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(invalid(key, format!("must be zero or positive, got {x}")))
        }
    };
    let vec3 = |key: &str, v: [f64; 3]| -> Result<nalgebra::Vector3<f64>, E> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(nalgebra::Vector3::from(v))
        } else {
            Err(invalid(key, format!("{v:?} is not three finite numbers")))
        }
    };
    if !(s.length_m.is_finite() && s.length_m > 0.0) {
        return Err(invalid(
            "length_m",
            format!(
                "a tether needs a length: must be positive, got {}",
                s.length_m
            ),
        ));
    }
    let length = s.length_m;
    if !(MIN_SEGMENTS..=MAX_SEGMENTS).contains(&s.segments) {
        return Err(invalid(
            "segments",
            format!("must be {MIN_SEGMENTS}–{MAX_SEGMENTS}, got {}", s.segments),
        ));
    }
    let diameter = positive("diameter_m", s.diameter_m)?;
    let mass_per_m = positive("mass_kg_per_m", s.mass_kg_per_m)?;
    let ea = positive("axial_stiffness_n", s.axial_stiffness_n)?;
    let segment_length = length / s.segments as f64;
    let mut props = LineProperties {
        diameter,
        mass_per_m,
        ea,
        internal_damping: 0.0,
        cd_normal: non_negative("cd_normal", s.cd_normal)?,
        cd_tangential: non_negative("cd_tangential", s.cd_tangential)?,
        ca_normal: non_negative("ca_normal", s.ca_normal)?,
        ca_tangential: non_negative("ca_tangential", s.ca_tangential)?,
        seabed_stiffness: positive("seabed_stiffness_pa_per_m", s.seabed_stiffness_pa_per_m)?,
        seabed_damping: 0.0,
        slack: SlackRule::NeverPush,
    };
    props.internal_damping = match (s.internal_damping_n_s, s.internal_damping_ratio) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                "internal_damping_n_s",
                "give internal_damping_n_s or internal_damping_ratio, not both".into(),
            ))
        }
        (Some(ba), None) => non_negative("internal_damping_n_s", ba)?,
        (None, ratio) => {
            let ratio = non_negative("internal_damping_ratio", ratio.unwrap_or(1.0))?;
            props.damping_for_ratio(ratio, segment_length)
        }
    };
    // Critical damping of a node pressed into the seabed: c = 2·√(k·m) per d·l, with m the
    // node's mass and the water it carries across the line.
    let normal_mass_per_m = mass_per_m + water_density * props.area() * props.ca_normal;
    props.seabed_damping = match s.seabed_damping_pa_s_per_m {
        Some(c) => non_negative("seabed_damping_pa_s_per_m", c)?,
        None => 2.0 * (props.seabed_stiffness * normal_mass_per_m / diameter).sqrt(),
    };
    let min_length = positive("min_length_m", s.min_length_m.unwrap_or(length))?;
    let max_length = positive("max_length_m", s.max_length_m.unwrap_or(length))?;
    if min_length > length {
        return Err(invalid(
            "min_length_m",
            format!("{min_length} m is more than the {length} m out at the start"),
        ));
    }
    if max_length < length {
        return Err(invalid(
            "max_length_m",
            format!("{max_length} m is less than the {length} m out at the start"),
        ));
    }
    Ok(Tether {
        props,
        length,
        segments: s.segments,
        attachment: vec3("attachment_m", s.attachment_m)?,
        top: vec3("top_ned_m", s.top_ned_m)?,
        min_length,
        max_length,
        winch: crate::physics::tether::Winch::default(),
    })
}
