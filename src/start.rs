//! Where a vehicle starts: at rest in its static equilibrium, unless told otherwise.
//!
//! A boat starts at its draft and trim, a buoyant ROV awash at the surface, a submerged body at
//! the attitude its weight and buoyancy give it, a rover on the ground — so that an autopilot
//! booting against the simulator (calibrating its barometer, aligning its EKF) sees a vehicle
//! at rest, not one settling. A vehicle file's `[initial]` may give the position and attitude
//! explicitly; `--start N,E,D[,YAW_DEG]` places the vehicle on the map (an AUV launched at
//! depth, a rover at a waypoint) with the rest found from the equilibrium.

use crate::math::{unit_quat_of, Euler};
use crate::physics::equilibrium::{buoyancy, rest_state, Buoyancy, EquilibriumError, PartialPose};
use crate::physics::{BodyState, Environment};
use crate::vehicle::{Dynamics, Vehicle};
use nalgebra::Vector3;
use std::str::FromStr;

/// `--start N,E,D[,YAW_DEG]`: metres north, east and down of home, heading in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    pub north: f64,
    pub east: f64,
    pub down: f64,
    pub yaw_deg: Option<f64>,
}

impl FromStr for Start {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let bad = |why: &str| format!("--start {text}: {why} (expected N,E,D or N,E,D,YAW_DEG)");
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        if !(3..=4).contains(&parts.len()) {
            return Err(bad(&format!("{} numbers", parts.len())));
        }
        let mut v = [0.0; 4];
        for (k, p) in parts.iter().enumerate() {
            v[k] = p
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(&format!("`{p}` is not a finite number")))?;
        }
        Ok(Start {
            north: v[0],
            east: v[1],
            down: v[2],
            yaw_deg: (parts.len() == 4).then_some(v[3]),
        })
    }
}

/// As `--start` takes it, exactly (Rust's shortest round-trip form of each number).
impl std::fmt::Display for Start {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?},{:?},{:?}", self.north, self.east, self.down)?;
        if let Some(y) = self.yaw_deg {
            write!(f, ",{y:?}")?;
        }
        Ok(())
    }
}

/// A vehicle file's `[initial]` pose as written: what is absent is found at rest.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FilePose {
    pub position_ned: Option<Vector3<f64>>,
    /// Roll, pitch, yaw (rad).
    pub euler: Option<Euler>,
}

/// Why a vehicle cannot start where it was asked to.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartError {
    #[error("{what} puts the vehicle in the air (D = {down} m): a {kind} starts at or below the surface (D ≥ 0)")]
    InTheAir {
        what: &'static str,
        kind: &'static str,
        down: f64,
    },
    #[error(
        "{what} puts the hull below the seafloor: a contact point {below:.3} m under it at \
         {floor} m (start shallower than {max_down:.3} m)"
    )]
    BelowSeafloor {
        what: &'static str,
        below: f64,
        floor: f64,
        max_down: f64,
    },
    #[error("a surface craft floats at its draft and trim: give D = 0, not {down}")]
    SurfaceDepth { down: f64 },
    /// The vehicle's tether cannot reach it there (`[tether]`'s key and why).
    #[error("its tether cannot reach it there: tether.{key}: {reason}")]
    Tether { key: &'static str, reason: String },
    #[error("a ground robot starts on the ground: give D = 0, not {down}")]
    GroundDepth { down: f64 },
    #[error(transparent)]
    Equilibrium(#[from] EquilibriumError),
}

/// The initial body state for the file's `[initial]` pose: as written where it is written,
/// the static equilibrium for the rest.
pub fn initial_from_file(
    dynamics: &Dynamics,
    env: &Environment,
    pose: &FilePose,
) -> Result<BodyState, StartError> {
    let what = "[initial] position_ned_m";
    let p = pose.position_ned.unwrap_or_else(Vector3::zeros);
    let e = pose.euler;
    let state = match dynamics {
        Dynamics::Wheeled(robot) => on_the_ground(p.x, p.y, robot.height, e.map_or(0.0, |e| e.yaw)),
        Dynamics::Marine(body) => {
            let s = rest_state(
                body,
                env,
                &PartialPose {
                    north: p.x,
                    east: p.y,
                    depth: pose.position_ned.map(|p| p.z),
                    roll: e.map(|e| e.roll),
                    pitch: e.map(|e| e.pitch),
                    yaw: e.map_or(0.0, |e| e.yaw),
                },
            )?;
            if pose.position_ned.is_some()
                && matches!(body.restoring, crate::physics::Restoring::Submerged { .. })
            {
                let r = crate::math::quat_to_matrix(&s.attitude);
                let frac = body.submerged_fraction(s.position_ned.z + (r * body.r_b).z);
                if frac == 0.0 {
                    return Err(StartError::InTheAir {
                        what,
                        kind: "submerged vehicle",
                        down: p.z,
                    });
                }
            }
            s
        }
    };
    check_seafloor(dynamics, env, &state, what)?;
    Ok(state)
}

/// The initial body state for `--start`: the vehicle at (N, E, D) facing YAW, at rest. A
/// surface craft takes its draft and trim from its equilibrium (D must be 0), as a ground robot
/// stands on the ground; a submerged body takes the attitude its weight and buoyancy give it,
/// and a buoyant one asked to start shallower than it floats starts floating.
pub fn initial_from_start(
    dynamics: &Dynamics,
    env: &Environment,
    start: &Start,
    file_yaw: f64,
) -> Result<BodyState, StartError> {
    let what = "the start";
    let yaw = start.yaw_deg.map_or(file_yaw, f64::to_radians);
    let state = match dynamics {
        Dynamics::Wheeled(robot) => {
            if start.down != 0.0 {
                return Err(StartError::GroundDepth { down: start.down });
            }
            on_the_ground(start.north, start.east, robot.height, yaw)
        }
        Dynamics::Marine(body) => {
            let kind = buoyancy(body, env);
            let depth = match kind {
                Buoyancy::Surface if start.down != 0.0 => {
                    return Err(StartError::SurfaceDepth { down: start.down })
                }
                Buoyancy::Surface => None,
                _ if start.down < 0.0 => {
                    return Err(StartError::InTheAir {
                        what,
                        kind: "submerged vehicle",
                        down: start.down,
                    })
                }
                _ => Some(start.down),
            };
            let pose = PartialPose {
                north: start.north,
                east: start.east,
                depth,
                roll: None,
                pitch: None,
                yaw,
            };
            let s = rest_state(body, env, &pose)?;
            if let Buoyancy::Floats { .. } = kind {
                // Shallower than it floats: it floats.
                let afloat = rest_state(
                    body,
                    env,
                    &PartialPose {
                        depth: None,
                        ..pose
                    },
                )?;
                if afloat.position_ned.z > s.position_ned.z {
                    afloat
                } else {
                    s
                }
            } else {
                s
            }
        }
    };
    check_seafloor(dynamics, env, &state, what)?;
    Ok(state)
}

fn on_the_ground(north: f64, east: f64, height: f64, yaw: f64) -> BodyState {
    BodyState {
        position_ned: Vector3::new(north, east, -height),
        attitude: *unit_quat_of(Euler {
            roll: 0.0,
            pitch: 0.0,
            yaw,
        })
        .quaternion(),
        ..BodyState::default()
    }
}

fn check_seafloor(
    dynamics: &Dynamics,
    env: &Environment,
    s: &BodyState,
    what: &'static str,
) -> Result<(), StartError> {
    let Dynamics::Marine(body) = dynamics else {
        return Ok(());
    };
    let r = crate::math::quat_to_matrix(&s.attitude);
    let lowest = body
        .contact()
        .points
        .iter()
        .map(|p| (r * p).z)
        .fold(f64::NEG_INFINITY, f64::max);
    let below = s.position_ned.z + lowest - env.seafloor_depth;
    if below > 0.0 {
        return Err(StartError::BelowSeafloor {
            what,
            below,
            floor: env.seafloor_depth,
            max_down: env.seafloor_depth - lowest,
        });
    }
    Ok(())
}

impl Vehicle {
    /// Starts the vehicle at `start` from now on (also after a reset). Velocities stay those
    /// of the file's `[initial]`.
    pub fn place(&mut self, start: &Start) -> Result<(), StartError> {
        let file_yaw = self.initial.euler().yaw;
        let s = initial_from_start(&self.dynamics, &self.environment, start, file_yaw)?;
        let initial = BodyState {
            position_ned: s.position_ned,
            attitude: s.attitude,
            ..self.initial
        };
        if let Some(t) = &self.tether {
            let water = crate::physics::tether::Water::of(&self.environment);
            if let Some((key, reason)) = t.refusal(&initial, &water) {
                return Err(StartError::Tether { key, reason });
            }
        }
        self.initial = initial;
        Ok(())
    }
}
