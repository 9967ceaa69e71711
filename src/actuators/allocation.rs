//! The seeds' allocation matrix `F_B = A·F_m`, computed from each actuator's geometry.
//!
//! A thruster contributes one column `[d; r × d]` per newton of thrust. A fin contributes two,
//! per newton of lift and of drag in straight-ahead flow at zero deflection (its force is
//! nonlinear in the deflection, so this is the direction in which its forces act, not a gain).

use super::{Actuator, ActuatorKind};
use crate::physics::fossen::wrench_at;
use nalgebra::{Vector3, Vector6};

/// One column of A with what it stands for.
#[derive(Debug, Clone, PartialEq)]
pub struct AllocationColumn {
    pub label: String,
    pub column: Vector6<f64>,
}

pub fn allocation_matrix(actuators: &[Actuator]) -> Vec<AllocationColumn> {
    let mut cols = Vec::new();
    for a in actuators {
        match &a.kind {
            ActuatorKind::TableThruster(t) => cols.push(AllocationColumn {
                label: format!("{} thrust", a.name),
                column: wrench_at(t.direction.as_ref(), &t.position),
            }),
            ActuatorKind::Propeller(p) => cols.push(AllocationColumn {
                label: format!("{} thrust", a.name),
                column: wrench_at(p.direction.as_ref(), &p.position),
            }),
            ActuatorKind::Fin(f) => {
                // Moving forward, the water comes from +x.
                let towards_flow = Vector3::x();
                let lift = f.hinge_axis.as_ref().cross(&towards_flow);
                cols.push(AllocationColumn {
                    label: format!("{} lift", a.name),
                    column: wrench_at(&lift, &f.position),
                });
                cols.push(AllocationColumn {
                    label: format!("{} drag", a.name),
                    column: wrench_at(&-towards_flow, &f.position),
                });
            }
            ActuatorKind::Input => {}
        }
    }
    cols
}
