//! A vehicle ready to simulate: its body, its actuators, its environment and how the links
//! address it, all built from one vehicle file.

use crate::actuators::{Actuator, Battery, FlowContext, PerActuator, PwmMap, MAX_ACTUATORS};
use crate::config::schema::{SensorsSection, VehicleKind};
use crate::math::quat_to_matrix;
use crate::math::GeoPoint;
use crate::physics::integrator::Integrable;
use crate::physics::marine::MarineEval;
use crate::physics::{BodyDerivative, BodyState, Environment, MarineBody};
use nalgebra::Vector6;

/// One servo channel → one actuator, with the PWM mapping the link uses for it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMap {
    /// 1-based channel.
    pub channel: usize,
    pub actuator: usize,
    pub pwm: PwmMap,
    pub function: Option<u16>,
}

/// A PX4 control index → one actuator.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlMap {
    pub index: usize,
    pub actuator: usize,
    pub reversed: bool,
}

#[derive(Debug, Clone)]
pub struct Vehicle {
    pub name: String,
    pub description: String,
    pub kind: VehicleKind,
    pub body: MarineBody,
    pub actuators: Vec<Actuator>,
    pub battery: Option<Battery>,
    /// Voltage the table thrusters see without a battery model (V).
    pub fixed_voltage: f64,
    pub environment: Environment,
    pub home: GeoPoint,
    pub initial: BodyState,
    pub ardupilot_channels: Vec<ChannelMap>,
    pub mavlink_pwm_channels: Vec<ChannelMap>,
    pub px4_controls: Vec<ControlMap>,
    pub px4_airframe: Option<u32>,
    pub sensors: SensorsSection,
}

/// The integrated state: the body and one state per actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimState {
    pub body: BodyState,
    pub actuators: PerActuator,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimDerivative {
    pub body: BodyDerivative,
    pub actuators: PerActuator,
}

impl Integrable for SimState {
    type Derivative = SimDerivative;

    fn advanced(&self, d: &SimDerivative, h: f64) -> SimState {
        let mut actuators = self.actuators;
        for (a, da) in actuators.iter_mut().zip(d.actuators.iter()) {
            *a += da * h;
        }
        SimState {
            body: self.body.advanced(&d.body, h),
            actuators,
        }
    }

    fn combine(d: [&SimDerivative; 4]) -> SimDerivative {
        let w = [1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0];
        let mut actuators = [0.0; MAX_ACTUATORS];
        for (k, dk) in d.iter().enumerate() {
            for (a, da) in actuators.iter_mut().zip(dk.actuators.iter()) {
                *a += w[k] * da;
            }
        }
        SimDerivative {
            body: BodyDerivative::weighted([&d[0].body, &d[1].body, &d[2].body, &d[3].body], w),
            actuators,
        }
    }

    fn after_step(&mut self) {
        self.body.renormalize();
    }
}

impl Vehicle {
    pub fn actuator_index(&self, name: &str) -> Option<usize> {
        self.actuators.iter().position(|a| a.name == name)
    }

    /// Voltage at the thrusters for these commands (battery sag, if modelled).
    pub fn voltage(&self, commands: &PerActuator) -> f64 {
        match &self.battery {
            None => self.fixed_voltage,
            Some(b) => {
                let current: f64 = self
                    .actuators
                    .iter()
                    .zip(commands.iter())
                    .map(|(a, c)| a.current(*c, b.open_circuit_voltage))
                    .sum();
                b.terminal_voltage(current)
            }
        }
    }

    /// The state at rest with the actuators' initial states.
    pub fn initial_state(&self) -> SimState {
        SimState {
            body: self.initial,
            actuators: [0.0; MAX_ACTUATORS],
        }
    }

    /// Sum of the actuators' generalised forces at a state.
    pub fn actuator_wrench(&self, s: &SimState, voltage: f64) -> Vector6<f64> {
        let r = quat_to_matrix(&s.body.attitude);
        let (_, nu_r) = self.body.relative_velocity(&s.body, &r, &self.environment);
        let ctx = FlowContext {
            velocity_r: nu_r.fixed_rows::<3>(0).into(),
            rates: s.body.rates_body,
            water_density: self.environment.water_density,
            voltage,
        };
        let mut tau = Vector6::zeros();
        for (a, x) in self.actuators.iter().zip(s.actuators.iter()) {
            tau += a.wrench(*x, &ctx);
        }
        tau
    }

    /// The full derivative under actuator commands and an external body wrench.
    pub fn derivative(
        &self,
        s: &SimState,
        commands: &PerActuator,
        external: &Vector6<f64>,
        voltage: f64,
    ) -> (SimDerivative, MarineEval) {
        let tau = external + self.actuator_wrench(s, voltage);
        let mut actuators = [0.0; MAX_ACTUATORS];
        for (i, a) in self.actuators.iter().enumerate() {
            actuators[i] = a.state_rate(s.actuators[i], commands[i], voltage);
        }
        let eval = self.body.evaluate(&s.body, &tau, &self.environment);
        (
            SimDerivative {
                body: eval.derivative,
                actuators,
            },
            eval,
        )
    }
}
