//! A downward rangefinder: distance along the body's down axis to the seafloor (or ground).

use crate::sim::Kinematics;
use nalgebra::Vector3;

/// Range (m) from the body origin along body +z to a horizontal floor at NED depth
/// `floor_z`, or `None` when the beam points too far from the floor (more than 70° off) or
/// the floor is behind it. Capped at `max_range`.
pub fn downward_range(k: &Kinematics, floor_z: f64, max_range: f64) -> Option<f64> {
    let down = k.attitude * Vector3::z();
    if down.z < 0.34 {
        return None;
    }
    let vertical = floor_z - k.position_ned.z;
    if vertical < 0.0 {
        return None;
    }
    Some((vertical / down.z).min(max_range))
}
