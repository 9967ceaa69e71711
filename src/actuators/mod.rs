//! Actuators: each turns a normalised command (−1..1) into a force on the body through its
//! own characteristic and dynamics, from its place and direction in the body.
//!
//! Every actuator has one dynamic state (thrust for a table thruster, shaft speed for a
//! propeller, deflection for a fin) that the integrator advances with the body.

pub mod allocation;
pub mod fin;
pub mod foil;
pub mod propeller;
pub mod pwm;
pub mod thruster_table;

use crate::physics::fossen::wrench_at;
use fin::Fin;
use nalgebra::{Unit, Vector3, Vector6};
use propeller::Propeller;
pub use pwm::PwmMap;
use std::sync::Arc;
use thruster_table::ThrusterTable;

/// Most actuators a vehicle may have (the state lives in fixed-size arrays).
pub const MAX_ACTUATORS: usize = 16;

/// One number per actuator: commands, states, rates.
pub type PerActuator = [f64; MAX_ACTUATORS];

#[derive(Debug, Clone, PartialEq)]
pub struct TableThruster {
    pub position: Vector3<f64>,
    pub direction: Unit<Vector3<f64>>,
    pub table: Arc<ThrusterTable>,
    /// The PWM the table is indexed by for a normalised command.
    pub table_pwm: PwmMap,
    pub time_constant: f64,
    /// [d; r × d], the wrench of one newton of thrust (kept: the thrust is the state, and this
    /// part of its wrench never changes).
    unit_wrench: Vector6<f64>,
    /// |r|, its distance from the CO (m).
    pub reach: f64,
}

impl TableThruster {
    pub fn new(
        position: Vector3<f64>,
        direction: Unit<Vector3<f64>>,
        table: Arc<ThrusterTable>,
        table_pwm: PwmMap,
        time_constant: f64,
    ) -> Self {
        Self {
            unit_wrench: wrench_at(direction.as_ref(), &position),
            reach: position.norm(),
            position,
            direction,
            table,
            table_pwm,
            time_constant,
        }
    }

    /// Its generalised force (at CO, body axes) at a thrust (N).
    pub fn wrench(&self, thrust: f64) -> Vector6<f64> {
        self.unit_wrench * thrust
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum ActuatorKind {
    TableThruster(TableThruster),
    Propeller(Propeller),
    Fin(Fin),
    /// A command input that a wheeled robot's controller reads (wheel speed, steering,
    /// twist): no force of its own, its state is its command.
    Input,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Actuator {
    pub name: String,
    /// Default PWM mapping for the links (a channel map may override it).
    pub pwm: PwmMap,
    pub kind: ActuatorKind,
}

/// What an actuator sees of the body during one evaluation.
#[derive(Debug, Clone, Copy)]
pub struct FlowContext {
    /// Body velocity relative to the water (body axes).
    pub velocity_r: Vector3<f64>,
    pub rates: Vector3<f64>,
    pub water_density: f64,
    /// Battery voltage at the thrusters (V).
    pub voltage: f64,
}

impl Actuator {
    /// The value the actuator's state settles to under `command` (thrust, shaft speed,
    /// deflection). Constant while the command is: the simulation computes it once a step.
    pub fn target(&self, command: f64, voltage: f64) -> f64 {
        match &self.kind {
            ActuatorKind::TableThruster(t) => t.table.thrust(t.table_pwm.to_pwm(command), voltage),
            ActuatorKind::Propeller(p) => p.target(command),
            ActuatorKind::Fin(f) => command * f.max_deflection,
            ActuatorKind::Input => command,
        }
    }

    fn time_constant(&self) -> f64 {
        match &self.kind {
            ActuatorKind::TableThruster(t) => t.time_constant,
            ActuatorKind::Propeller(p) => p.time_constant,
            ActuatorKind::Fin(f) => {
                f.time_constant
                    .max(if f.rate_limit.is_finite() { 1e-9 } else { 0.0 })
            }
            ActuatorKind::Input => 0.0,
        }
    }

    /// True when the state is an algebraic function of the command (no lag, no rate limit).
    pub fn is_instant(&self) -> bool {
        self.time_constant() == 0.0
    }

    /// The time constant of the first-order lag `state_rate` integrates (s), `None` for an
    /// instant actuator. A fin with a rate limit but no lag of its own slews through the 10 ms
    /// lag `Fin::deflection_rate` gives it, so that is its τ.
    pub fn lag_time_constant(&self) -> Option<f64> {
        if self.is_instant() {
            return None;
        }
        Some(match &self.kind {
            ActuatorKind::Fin(f) => f.effective_time_constant(),
            _ => self.time_constant(),
        })
    }

    /// 1/τ of its lag (1/s), 0 for an instant actuator: what [`Self::state_rate_at`] takes,
    /// found once a step rather than divided by at every stage.
    pub fn lag_rate(&self) -> f64 {
        self.lag_time_constant().map_or(0.0, |tau| 1.0 / tau)
    }

    /// Time derivative of the state towards its target.
    pub fn state_rate(&self, state: f64, target: f64) -> f64 {
        self.state_rate_at(state, target, self.lag_rate())
    }

    /// [`Self::state_rate`] with its [`Self::lag_rate`] at hand: a first-order lag, and a
    /// fin's rate limit after it.
    pub fn state_rate_at(&self, state: f64, target: f64, lag_rate: f64) -> f64 {
        let rate = (target - state) * lag_rate;
        match &self.kind {
            ActuatorKind::Fin(f) => rate.clamp(-f.rate_limit, f.rate_limit),
            _ => rate,
        }
    }

    /// Generalised force on the body (at CO, body axes) at the given state.
    pub fn wrench(&self, state: f64, ctx: &FlowContext) -> Vector6<f64> {
        match &self.kind {
            ActuatorKind::TableThruster(t) => t.wrench(state),
            ActuatorKind::Propeller(p) => {
                let (thrust, torque) =
                    p.thrust_torque(state, ctx.velocity_r.norm(), ctx.water_density);
                let mut w = wrench_at(
                    &(p.direction.as_ref() * ((1.0 - p.thrust_deduction) * thrust)),
                    &p.position,
                );
                let m = p.direction.as_ref() * (p.torque_reaction_factor * torque);
                w[3] += m.x;
                w[4] += m.y;
                w[5] += m.z;
                w
            }
            ActuatorKind::Fin(f) => {
                f.forces(state, &ctx.velocity_r, &ctx.rates, ctx.water_density)
                    .wrench
            }
            ActuatorKind::Input => Vector6::zeros(),
        }
    }

    /// Where the actuator acts on the body (m, FRD from CO); none for a command input.
    pub fn position(&self) -> Option<&Vector3<f64>> {
        match &self.kind {
            ActuatorKind::TableThruster(t) => Some(&t.position),
            ActuatorKind::Propeller(p) => Some(&p.position),
            ActuatorKind::Fin(f) => Some(&f.position),
            ActuatorKind::Input => None,
        }
    }

    /// Human-readable kind for `check`.
    pub fn kind_name(&self) -> &'static str {
        match &self.kind {
            ActuatorKind::TableThruster(_) => "table thruster",
            ActuatorKind::Propeller(_) => "propeller",
            ActuatorKind::Fin(_) => "fin",
            ActuatorKind::Input => "command input",
        }
    }
}

/// Depth over which an actuator leaving the water loses its force (m): thrust and lift fall
/// linearly from full at `IMMERSION_BAND_M`/2 below the surface to none at as much above it,
/// the size of a T200's duct. A thruster in the air ventilates and pushes nothing, so an ROV at
/// the surface cannot lift itself out of the water.
pub const IMMERSION_BAND_M: f64 = 0.1;

/// The fraction of its force an actuator gives at NED depth `z` (0 in the air, 1 under water).
pub fn immersion(z: f64) -> f64 {
    (0.5 + z / IMMERSION_BAND_M).clamp(0.0, 1.0)
}

/// A battery whose terminal voltage sags with the current the thrusters draw and, given a
/// capacity, falls as the charge is used.
///
/// The open-circuit voltage is linear in the state of charge: from `open_circuit_voltage`
/// as the run starts down to `empty_voltage` once `capacity_ah` has been drawn, and flat
/// there after (the pack's own cut-off is the autopilot's business). A lithium pack's real
/// curve is flatter in the middle and steeper at both ends; the straight line keeps the sag
/// easy to predict, and is exact at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    /// Open-circuit voltage at the start of the run (V).
    pub open_circuit_voltage: f64,
    pub internal_resistance: f64,
    pub min_voltage: f64,
    /// Charge the pack can give from the start of the run to empty (Ah); `None`: it never
    /// runs down.
    pub capacity_ah: Option<f64>,
    /// Open-circuit voltage when empty (V).
    pub empty_voltage: f64,
}

impl Battery {
    /// The state of charge after `used_ah` drawn (1 at the start, 0 empty), if the pack has a
    /// capacity.
    pub fn state_of_charge(&self, used_ah: f64) -> Option<f64> {
        self.capacity_ah
            .map(|c| (1.0 - used_ah / c).clamp(0.0, 1.0))
    }

    /// Open-circuit voltage after `used_ah` drawn.
    pub fn open_circuit_voltage_after(&self, used_ah: f64) -> f64 {
        match self.state_of_charge(used_ah) {
            None => self.open_circuit_voltage,
            Some(soc) => {
                self.empty_voltage + soc * (self.open_circuit_voltage - self.empty_voltage)
            }
        }
    }

    /// Terminal voltage under `current` (A) after `used_ah` drawn.
    pub fn terminal_voltage(&self, used_ah: f64, current: f64) -> f64 {
        (self.open_circuit_voltage_after(used_ah) - self.internal_resistance * current)
            .max(self.min_voltage)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_open_circuit_voltage_falls_linearly_to_empty_and_stays() {
        let b = Battery {
            open_circuit_voltage: 16.0,
            internal_resistance: 0.1,
            min_voltage: 11.0,
            capacity_ah: Some(10.0),
            empty_voltage: 12.0,
        };
        assert_eq!(b.open_circuit_voltage_after(0.0), 16.0);
        assert_eq!(b.open_circuit_voltage_after(5.0), 14.0);
        assert_eq!(b.open_circuit_voltage_after(10.0), 12.0);
        assert_eq!(b.open_circuit_voltage_after(50.0), 12.0);
        assert_eq!(b.terminal_voltage(5.0, 10.0), 13.0);
        assert_eq!(
            b.terminal_voltage(10.0, 30.0),
            11.0,
            "floored at min_voltage"
        );
        let forever = Battery {
            capacity_ah: None,
            ..b
        };
        assert_eq!(forever.open_circuit_voltage_after(1e6), 16.0);
        assert_eq!(forever.state_of_charge(1.0), None);
    }
}
