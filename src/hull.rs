//! A vehicle's hull as one simple solid, sized from what its file holds: what the Foxglove
//! view draws and what the world's contacts between vehicles touch.

use crate::vehicle::{Dynamics, Vehicle};
use nalgebra::Vector3;

/// A vehicle's hull as one simple solid: a box, or a cylinder along x for a slender submerged body (a torpedo
/// AUV), centred on CO. Sized from what the vehicle file holds: the extent of the actuators
/// and seafloor contact points (symmetric about CO), the cross-flow strip length, a submerged
/// hull's height; a wheeled robot's wheelbase and track, twice its CO height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hull {
    /// Length (x), beam (y), height (z), m.
    pub size: Vector3<f64>,
    pub torpedo: bool,
}

impl Hull {
    pub fn of(vehicle: &Vehicle) -> Self {
        let span = |points: &[Vector3<f64>], axis: usize| {
            points
                .iter()
                .map(|p| 2.0 * p[axis].abs())
                .fold(0.0, f64::max)
        };
        match &vehicle.dynamics {
            Dynamics::Marine(body) => {
                let mut points: Vec<Vector3<f64>> = vehicle
                    .actuators
                    .iter()
                    .filter_map(|a| a.position().copied())
                    .collect();
                points.extend(body.contact().points.iter().copied());
                let strip_length = body.cross_flow.map_or(0.0, |c| c.length);
                let submerged_height = match body.restoring {
                    crate::physics::Restoring::Submerged { height } => height,
                    crate::physics::Restoring::Surface { .. } => 0.0,
                };
                let length = span(&points, 0).max(strip_length).max(0.1);
                let height = span(&points, 2).max(submerged_height).max(0.05);
                let beam = span(&points, 1);
                let torpedo = submerged_height > 0.0 && length >= 4.0 * beam.max(height);
                let beam = if torpedo {
                    beam.max(height)
                } else {
                    // Points all on the centreline (a monohull): a third of its length, at most
                    // its height.
                    beam.max(height.min(length / 3.0))
                };
                Self {
                    size: Vector3::new(length, beam, height),
                    torpedo,
                }
            }
            Dynamics::Wheeled(robot) => {
                let wheels: Vec<Vector3<f64>> = robot
                    .wheel_positions
                    .iter()
                    .map(|w| Vector3::new(w.x, w.y, 0.0))
                    .collect();
                let tyre = 2.0 * robot.wheel_radius;
                let beam = robot
                    .track
                    .max(2.0 * robot.center_distance)
                    .max(span(&wheels, 1))
                    .max(0.1);
                let length = (robot
                    .wheelbase
                    .max(2.0 * robot.center_distance)
                    .max(span(&wheels, 0))
                    + tyre)
                    .max(0.6 * beam);
                Self {
                    size: Vector3::new(length, beam, (2.0 * robot.height).max(0.05)),
                    torpedo: false,
                }
            }
        }
    }
}
