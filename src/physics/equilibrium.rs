//! Static equilibrium: where a marine craft rests with nothing but gravity and the water
//! acting on it — the draft, trim and heel a boat floats at, the awash draft of a buoyant ROV,
//! the attitude a submerged body hangs at.
//!
//! The restoring force is nonlinear in the pose (the quaternion, the breaching hull, weights
//! that turn with the body), so the pose is found by Newton's method on the restoring force
//! itself: whatever the vehicle file's model, the vehicle found here starts at rest under it.

use super::marine::{MarineBody, Restoring};
use super::{BodyState, Environment};
use crate::math::{quat_to_matrix, unit_quat_of, Euler};
use nalgebra::{Matrix3, Vector3};

/// How a craft meets the water when left alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Buoyancy {
    /// A surface craft: floats at the draft and trim of its restoring model.
    Surface,
    /// A submerged body with more buoyancy than weight: floats awash at the surface.
    Floats { net_n: f64 },
    /// Buoyancy equals weight: rests at any depth once fully submerged.
    Neutral,
    /// Heavier than the water it displaces: sinks at `net_n` (negative).
    Sinks { net_n: f64 },
}

/// Relative difference of buoyancy and weight below which a body counts as neutral.
const NEUTRAL_TOLERANCE: f64 = 1e-9;

pub fn buoyancy(body: &MarineBody, env: &Environment) -> Buoyancy {
    match body.restoring {
        Restoring::Surface { .. } => Buoyancy::Surface,
        Restoring::Submerged { .. } => {
            let (w, b) = (body.weight(env), body.buoyancy(env));
            let net_n = b - w;
            if net_n.abs() <= NEUTRAL_TOLERANCE * w {
                Buoyancy::Neutral
            } else if net_n > 0.0 {
                Buoyancy::Floats { net_n }
            } else {
                Buoyancy::Sinks { net_n }
            }
        }
    }
}

/// A pose with some of depth, roll and pitch given and the others to be found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartialPose {
    pub north: f64,
    pub east: f64,
    /// NED depth of CO (m).
    pub depth: Option<f64>,
    pub roll: Option<f64>,
    pub pitch: Option<f64>,
    pub yaw: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EquilibriumError {
    #[error(
        "no static equilibrium near upright: the restoring moments do not balance within \
         {max_deg:.0}° of roll and pitch (is the CG above the CB, or a weight far off the \
         centreline?)"
    )]
    NotFound { max_deg: f64 },
}

/// The state at rest: the given parts of `pose` as they are, the others solved so that the
/// vertical restoring force and the roll and pitch moments vanish. A neutral body whose depth
/// is not given rests just fully submerged (its top at the surface); a sinking one at the
/// surface, where it starts to sink.
pub fn rest_state(
    body: &MarineBody,
    env: &Environment,
    pose: &PartialPose,
) -> Result<BodyState, EquilibriumError> {
    let kind = buoyancy(body, env);
    let height = match body.restoring {
        Restoring::Submerged { height } => height,
        Restoring::Surface { .. } => 0.0,
    };
    let mut depth = pose.depth;
    if depth.is_none() && matches!(kind, Buoyancy::Neutral | Buoyancy::Sinks { .. }) {
        // The attitude does not depend on the depth once submerged: find it deep, then
        // raise the body until its hull just touches the surface from below.
        let deep = PartialPose {
            depth: Some(1e3),
            ..*pose
        };
        let s = solve(body, env, &deep)?;
        depth = Some(match kind {
            Buoyancy::Neutral => {
                let cb = (quat_to_matrix(&s.attitude) * body.r_b).z;
                height / 2.0 - cb
            }
            _ => 0.0,
        });
    }
    let depth_guess = match (depth, kind) {
        (Some(_), _) => None,
        // Awash: the submerged fraction that carries the weight, level.
        (None, Buoyancy::Floats { .. }) => {
            let frac = body.weight(env) / body.buoyancy(env);
            Some(height * (frac - 0.5) - body.r_b.z)
        }
        _ => Some(0.0),
    };
    solve_from(
        body,
        env,
        &PartialPose { depth, ..*pose },
        depth_guess.unwrap_or(0.0),
    )
}

fn solve(
    body: &MarineBody,
    env: &Environment,
    pose: &PartialPose,
) -> Result<BodyState, EquilibriumError> {
    solve_from(body, env, pose, 0.0)
}

/// The unknowns (depth, roll, pitch: those not given) and their equations (vertical force,
/// roll moment, pitch moment), by Newton's method with a finite-difference Jacobian.
fn solve_from(
    body: &MarineBody,
    env: &Environment,
    pose: &PartialPose,
    depth_guess: f64,
) -> Result<BodyState, EquilibriumError> {
    const MAX_TILT_DEG: f64 = 80.0;
    let given = [pose.depth, pose.roll, pose.pitch];
    let mut x = [
        pose.depth.unwrap_or(depth_guess),
        pose.roll.unwrap_or(0.0),
        pose.pitch.unwrap_or(0.0),
    ];
    let unknown: Vec<usize> = (0..3).filter(|&i| given[i].is_none()).collect();
    let state = |x: &[f64; 3]| BodyState {
        position_ned: Vector3::new(pose.north, pose.east, x[0]),
        attitude: *unit_quat_of(Euler {
            roll: x[1],
            pitch: x[2],
            yaw: pose.yaw,
        })
        .quaternion(),
        ..BodyState::default()
    };
    if unknown.is_empty() {
        return Ok(state(&x));
    }
    // [vertical force (NED), roll moment, pitch moment (body)] at a pose.
    let residual = |x: &[f64; 3]| {
        let s = state(x);
        let r = quat_to_matrix(&s.attitude);
        let (f, _) = body.restoring_force(&s, &r, env);
        let vertical = (r * Vector3::new(f[0], f[1], f[2])).z;
        [vertical, f[3], f[4]]
    };
    // Scales that make "zero" mean the same for every vehicle: the weight and its moment
    // over a millimetre.
    let weight = body.weight(env).max(1e-3);
    let tolerance = [weight * 1e-12, weight * 1e-15, weight * 1e-15];
    let max_step = [0.05, 0.05, 0.05];
    for _ in 0..200 {
        let r0 = residual(&x);
        if unknown.iter().all(|&i| r0[i].abs() <= tolerance[i]) {
            return Ok(state(&x));
        }
        // Rows and columns of the given quantities are the identity, with no correction.
        let mut jacobian = Matrix3::<f64>::identity();
        let mut rhs = Vector3::zeros();
        for &j in &unknown {
            let h = 1e-7;
            let (mut up, mut down) = (x, x);
            up[j] += h;
            down[j] -= h;
            let (ru, rd) = (residual(&up), residual(&down));
            for &i in &unknown {
                jacobian[(i, j)] = (ru[i] - rd[i]) / (2.0 * h);
            }
            rhs[j] = -r0[j];
        }
        let Some(step) = jacobian.lu().solve(&rhs) else {
            break;
        };
        let mut moved = 0.0f64;
        for &i in &unknown {
            let d = step[i].clamp(-max_step[i], max_step[i]);
            x[i] += d;
            moved = moved.max(d.abs());
        }
        if x[1].abs().max(x[2].abs()) > MAX_TILT_DEG.to_radians() {
            break;
        }
        if moved < 1e-14 {
            return Ok(state(&x));
        }
    }
    Err(EquilibriumError::NotFound {
        max_deg: MAX_TILT_DEG,
    })
}
