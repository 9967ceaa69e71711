//! Wind on a surface craft's topsides (Fossen 2021 §10.1, eqs. 10.1–10.12):
//!
//! `X = q·A_F·C_X(γ)`, `Y = q·A_L·C_Y(γ)`, `N = q·A_L·L·C_N(γ)`, `q = ½·ρ_a·V_rw²`,
//!
//! with the relative wind `u_rw = u − u_w`, `v_rw = v − v_w` (the wind's velocity in body
//! axes, the craft's over the ground), its speed V_rw and angle `γ = −atan2(v_rw, u_rw)`
//! (0: wind from ahead, 90°: from port), and Fossen's coefficient forms for a craft symmetric
//! fore and aft and port and starboard: `C_X = −c_x·cos γ`, `C_Y = c_y·sin γ`,
//! `C_N = c_n·sin 2γ` (his typical ranges c_x 0.50–0.90, c_y 0.70–0.95, c_n 0.05–0.20).

use super::fossen::wrench_at;
use super::{BodyState, Environment};
use nalgebra::{Matrix3, Vector3, Vector6};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindLoad {
    /// Frontal and lateral projected areas above the water (m²).
    pub frontal_area: f64,
    pub lateral_area: f64,
    /// Length overall (m), the yaw moment's arm.
    pub length: f64,
    pub c_x: f64,
    pub c_y: f64,
    pub c_n: f64,
    /// Where the force acts, body axes from CO (m): the centre of the lateral area, above
    /// the water (z negative), so that a beam wind also heels the craft.
    pub center: Vector3<f64>,
}

/// The relative wind in body axes: speed V_rw (m/s) and angle γ (rad), Fossen's convention.
pub fn relative_wind(s: &BodyState, r: &Matrix3<f64>, env: &Environment) -> (f64, f64) {
    let (u_rw, v_rw) = relative_wind_body(s, r, env);
    ((u_rw * u_rw + v_rw * v_rw).sqrt(), -v_rw.atan2(u_rw))
}

/// The relative wind's body components (u_rw, v_rw) (m/s).
fn relative_wind_body(s: &BodyState, r: &Matrix3<f64>, env: &Environment) -> (f64, f64) {
    let w = r.transpose() * env.wind_ned;
    (s.velocity_body.x - w.x, s.velocity_body.y - w.y)
}

impl WindLoad {
    /// The wind's generalised force at CO (+τ side).
    pub fn force(&self, s: &BodyState, r: &Matrix3<f64>, env: &Environment) -> Vector6<f64> {
        if env.wind_ned == Vector3::zeros() {
            // In calm air the craft's own motion meets still air: that drag is in the hull's
            // damping already, as the vehicle files are identified.
            return Vector6::zeros();
        }
        // cos γ and sin γ straight from the components (γ = −atan2(v_rw, u_rw)): at every
        // evaluation in a wind, an arctangent and three sines fewer.
        let (u_rw, v_rw) = relative_wind_body(s, r, env);
        let speed_sq = u_rw * u_rw + v_rw * v_rw;
        let speed = speed_sq.sqrt();
        let (cos_g, sin_g) = if speed > 0.0 {
            (u_rw / speed, -v_rw / speed)
        } else {
            (1.0, 0.0)
        };
        let q = 0.5 * env.air_density * speed_sq;
        let x = q * self.frontal_area * (-self.c_x * cos_g);
        let y = q * self.lateral_area * (self.c_y * sin_g);
        let n = q * self.lateral_area * self.length * (self.c_n * 2.0 * sin_g * cos_g);
        let mut tau = wrench_at(&Vector3::new(x, y, 0.0), &self.center);
        // The yaw moment is the coefficient's (it already holds where the force acts along
        // the hull), not the lever of `center`.
        tau[5] = n;
        tau
    }
}
