//! A vehicle ready to simulate: its body, its actuators, its environment and how the links
//! address it, all built from one vehicle file.

use crate::actuators::thruster_table::{GridPoint, ThrusterTable};
use crate::actuators::{
    immersion, Actuator, ActuatorKind, Battery, FlowContext, PerActuator, PwmMap, IMMERSION_BAND_M,
    MAX_ACTUATORS,
};
use crate::config::schema::{SensorsSection, VehicleKind};
use crate::math::GeoPoint;
use crate::math::{quat_derivative, quat_to_matrix};
use crate::physics::integrator::Integrable;
use crate::physics::marine::Flow;
use crate::physics::wheeled::{Joints, SteerPlan, WheeledRobot, MAX_JOINTS};
use crate::physics::{BodyDerivative, BodyState, Environment, MarineBody, Restoring};
use nalgebra::{SMatrix, SVector, Vector3, Vector6};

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

/// How the vehicle moves: Fossen's dynamics in the water, or wheel kinematics on the ground.
// One per vehicle and read every evaluation: kept inline rather than boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Dynamics {
    Marine(MarineBody),
    Wheeled(WheeledRobot),
}

#[derive(Debug, Clone)]
pub struct Vehicle {
    pub name: String,
    pub description: String,
    pub kind: VehicleKind,
    pub dynamics: Dynamics,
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
    /// How `launch` starts each autopilot for this vehicle.
    pub autopilots: AutopilotSetups,
    /// An umbilical to a fixed point topside, if it has one.
    pub tether: Option<crate::physics::tether::Tether>,
}

/// What the interop matrix proved for starting each autopilot with a vehicle (its file's
/// `[ardupilot]` and `[px4]` sections); `launch` reads it, the simulation never does.
#[derive(Debug, Clone, Default)]
pub struct AutopilotSetups {
    pub ardupilot: Option<ArduPilotSetup>,
    pub px4: Option<Px4Setup>,
}

#[derive(Debug, Clone)]
pub struct ArduPilotSetup {
    pub binary: crate::config::schema::ArduPilotBinary,
    /// As `sim_vehicle.py -f` names it; empty if the file does not say.
    pub frame: String,
    /// ArduPilot's own default parameter files (`Tools/autotest/default_params/…`), in order.
    pub defaults: Vec<String>,
    /// Ours, after them (on disk or built in: read with `catalogue::read`).
    pub params: Vec<std::path::PathBuf>,
}

#[derive(Debug, Clone)]
pub struct Px4Setup {
    /// SYS_AUTOSTART.
    pub airframe: u32,
    /// `export PX4_PARAM_NAME=VALUE` files (on disk or built in).
    pub params: Vec<std::path::PathBuf>,
}

/// What the actuators are given for one step: the commands they act on (after any fault),
/// their targets, the gain on each one's force (1 unless a fault lowers it), and the
/// battery's voltage at the thrusters and the current they draw. Constant over the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    pub commands: PerActuator,
    pub targets: PerActuator,
    pub gains: PerActuator,
    /// Each actuator's [`Actuator::lag_rate`].
    pub lag_rates: PerActuator,
    pub voltage: f64,
    pub current: f64,
    /// A pseudo-omni rover's steering wishes for the commands (empty otherwise).
    pub steer: SteerPlan,
}

/// A step's table thrusters as one matrix. A table thruster's force is its state (its thrust)
/// along a body-fixed direction at a body-fixed point, so the wrench of all of them is
/// `columns · x` with column i = gain_i·[d_i; r_i × d_i] — formed once a step, where the gains
/// are fixed, and applied at each RK4 stage to that stage's thrusts, while each thruster is
/// fully under water. (A propeller's or a fin's force depends on the flow: those are
/// evaluated one by one at every stage.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepThrust {
    /// The columns in two halves of [`HALF`] actuators: most vehicles have no more than
    /// eight, and their wrench is then one 6×8 product, not a 6×16 one half of zeros.
    columns: [SMatrix<f64, 6, HALF>; 2],
    /// Which actuators the matrix holds (bit i for actuator i).
    members: u32,
    /// The farthest of them from the CO (m).
    reach: f64,
}

const HALF: usize = MAX_ACTUATORS / 2;

// `StepThrust::members` has a bit per actuator.
const _: () = assert!(MAX_ACTUATORS <= 32 && MAX_ACTUATORS.is_multiple_of(2));

impl StepThrust {
    /// No actuator in it.
    pub fn empty() -> Self {
        Self {
            columns: [SMatrix::zeros(); 2],
            members: 0,
            reach: 0.0,
        }
    }

    /// Back to empty. Only the members' columns were ever written (the others stay zero), so
    /// only they are cleared: nothing for a vehicle without table thrusters.
    fn clear(&mut self) {
        let mut rest = self.members;
        while rest != 0 {
            let i = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            self.columns[i / HALF].column_mut(i % HALF).fill(0.0);
        }
        self.members = 0;
        self.reach = 0.0;
    }

    /// True where every member is fully under water (or the craft cannot breach: a surface
    /// craft's thrusters stay at their draft), so their immersion is 1 at this state.
    fn applies(&self, s: &SimState, env: &Environment, can_breach: bool) -> bool {
        !can_breach
            || s.body.position_ned.z + env.surface_elevation - self.reach >= IMMERSION_BAND_M / 2.0
    }

    fn wrench(&self, s: &SimState) -> Vector6<f64> {
        let half = |h: usize| SVector::<f64, HALF>::from_fn(|i, _| s.actuators[h * HALF + i]);
        let mut w = self.columns[0] * half(0);
        if self.members >> HALF != 0 {
            w += self.columns[1] * half(1);
        }
        w
    }
}

/// A voltage's place on the voltage grid of the thruster tables, found once for all the
/// thrusters that share a table (they are looked up one after the other).
struct VoltagePoint<'a> {
    voltage: f64,
    last: Option<(&'a ThrusterTable, GridPoint)>,
}

impl<'a> VoltagePoint<'a> {
    fn new(voltage: f64) -> Self {
        Self {
            voltage,
            last: None,
        }
    }

    fn on(&mut self, table: &'a ThrusterTable) -> GridPoint {
        match self.last {
            Some((t, p)) if std::ptr::eq(t, table) => p,
            _ => {
                let p = table.voltage_point(self.voltage);
                self.last = Some((table, p));
                p
            }
        }
    }
}

/// The integrated state: the body, one state per actuator, and a wheeled robot's joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimState {
    pub body: BodyState,
    pub actuators: PerActuator,
    pub joints: Joints,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimDerivative {
    pub body: BodyDerivative,
    pub actuators: PerActuator,
    pub joints: Joints,
}

impl Default for SimDerivative {
    fn default() -> Self {
        Self {
            body: BodyDerivative::zero(),
            actuators: [0.0; MAX_ACTUATORS],
            joints: [0.0; MAX_JOINTS],
        }
    }
}

impl Integrable for SimState {
    type Derivative = SimDerivative;

    fn advance_into<const N: usize>(
        &self,
        d: [&SimDerivative; N],
        w: [f64; N],
        h: f64,
        out: &mut SimState,
    ) {
        // As the body's: the weighted sum first, then one addition, one element at a time
        // (no arrays of sums to clear and walk again).
        let weighted = |x: f64, part: &dyn Fn(&SimDerivative) -> f64| {
            let mut sum = 0.0;
            for (dk, wk) in d.iter().zip(w) {
                sum += wk * part(dk);
            }
            x + sum * h
        };
        for i in 0..MAX_ACTUATORS {
            out.actuators[i] = weighted(self.actuators[i], &|dk| dk.actuators[i]);
        }
        for i in 0..MAX_JOINTS {
            out.joints[i] = weighted(self.joints[i], &|dk| dk.joints[i]);
        }
        self.body
            .advance_into(d.map(|dk| &dk.body), w, h, &mut out.body);
    }

    fn after_step(&mut self) {
        self.body.renormalize();
    }
}

impl Vehicle {
    /// A wheeled robot's body velocity is its wheels' twist, exactly (no drift between the
    /// two): set so after RK4 has moved the joints, their limits applied. Nothing for a
    /// marine craft.
    pub fn settle_wheels(&self, state: &mut SimState) {
        if let Dynamics::Wheeled(robot) = &self.dynamics {
            robot.clamp_joints(&mut state.joints);
            let twist = robot.twist(&state.joints);
            state.body.velocity_body = Vector3::new(twist.x, twist.y, 0.0);
            state.body.rates_body = Vector3::new(0.0, 0.0, twist.z);
        }
    }

    /// A boat with no `[wind]` section: the wind cannot act on it, and a run with wind
    /// refuses it rather than leave it in calm air.
    pub fn is_surface_craft_without_wind_load(&self) -> bool {
        self.marine().is_some_and(|b| {
            b.wind_load.is_none()
                && matches!(b.restoring, crate::physics::Restoring::Surface { .. })
        })
    }

    /// The marine body, if this is a marine craft.
    pub fn marine(&self) -> Option<&MarineBody> {
        match &self.dynamics {
            Dynamics::Marine(b) => Some(b),
            Dynamics::Wheeled(_) => None,
        }
    }

    /// NED depth of what a downward rangefinder sees: the seafloor, or the ground.
    pub fn floor_z(&self) -> f64 {
        match &self.dynamics {
            Dynamics::Marine(_) => self.environment.seafloor_depth,
            Dynamics::Wheeled(_) => 0.0,
        }
    }

    pub fn actuator_index(&self, name: &str) -> Option<usize> {
        self.actuators.iter().position(|a| a.name == name)
    }

    /// Voltage at the thrusters for these commands, from a fresh battery (sag, if modelled).
    pub fn voltage(&self, commands: &PerActuator) -> f64 {
        self.electrical(commands, 0.0).0
    }

    /// Voltage at the thrusters and the current they draw (A) for these commands, after
    /// `used_ah` has been drawn from the battery. Without a battery: the fixed voltage, and
    /// no current counted.
    pub fn electrical(&self, commands: &PerActuator, used_ah: f64) -> (f64, f64) {
        self.electrical_at(&self.pwm_points(commands), used_ah)
    }

    /// Each table thruster's place on its table's PWM grid under the commands: found once a
    /// step for both its current and its thrust (the lookups were a quarter of a step).
    fn pwm_points(&self, commands: &PerActuator) -> [GridPoint; MAX_ACTUATORS] {
        let mut points = [GridPoint::default(); MAX_ACTUATORS];
        for ((a, c), p) in self.actuators.iter().zip(commands).zip(&mut points) {
            if let ActuatorKind::TableThruster(t) = &a.kind {
                *p = t.table.pwm_point(t.table_pwm.to_pwm(*c));
            }
        }
        points
    }

    fn electrical_at(&self, pwm_points: &[GridPoint; MAX_ACTUATORS], used_ah: f64) -> (f64, f64) {
        match &self.battery {
            None => (self.fixed_voltage, 0.0),
            Some(b) => {
                let ocv = b.open_circuit_voltage_after(used_ah);
                let mut at = VoltagePoint::new(ocv);
                let mut current = 0.0;
                for (a, p) in self.actuators.iter().zip(pwm_points) {
                    if let ActuatorKind::TableThruster(t) = &a.kind {
                        current += t.table.current_at(*p, at.on(&t.table));
                    }
                }
                (b.terminal_voltage(used_ah, current), current)
            }
        }
    }

    /// What the actuators are given for one step under these commands, with nothing wrong:
    /// each force at full gain.
    pub fn drive(&self, commands: &PerActuator, used_ah: f64) -> Drive {
        let pwm_points = self.pwm_points(commands);
        let (voltage, current) = self.electrical_at(&pwm_points, used_ah);
        let mut at = VoltagePoint::new(voltage);
        let (mut targets, mut lag_rates) = ([0.0; MAX_ACTUATORS], [0.0; MAX_ACTUATORS]);
        for (i, a) in self.actuators.iter().enumerate() {
            lag_rates[i] = a.lag_rate();
            targets[i] = match &a.kind {
                ActuatorKind::TableThruster(t) => t.table.thrust_at(pwm_points[i], at.on(&t.table)),
                _ => a.target(commands[i], voltage),
            };
        }
        Drive {
            commands: *commands,
            targets,
            gains: [1.0; MAX_ACTUATORS],
            lag_rates,
            voltage,
            current,
            steer: match &self.dynamics {
                Dynamics::Wheeled(robot) => robot.steer_plan(commands),
                Dynamics::Marine(_) => SteerPlan::default(),
            },
        }
    }

    /// The state at rest with the actuators' initial states.
    pub fn initial_state(&self) -> SimState {
        SimState {
            body: self.initial,
            actuators: [0.0; MAX_ACTUATORS],
            joints: [0.0; MAX_JOINTS],
        }
    }

    /// Sum of the actuators' generalised forces at a state. A submerged vehicle's actuators
    /// lose their force as they leave the water ([`immersion`]); a surface craft's stay at
    /// their draft.
    /// Each actuator's force is scaled by its gain in `drive` (1, or a fault's efficiency).
    pub fn actuator_wrench(&self, body: &MarineBody, s: &SimState, drive: &Drive) -> Vector6<f64> {
        let flow = body.flow(&s.body, &self.environment);
        self.actuator_wrench_in(body, s, &flow, drive, None)
    }

    /// [`Self::actuator_wrench`] with the state's [`Flow`] already at hand, and the step's
    /// [`StepThrust`] if the integrator has one.
    fn actuator_wrench_in(
        &self,
        body: &MarineBody,
        s: &SimState,
        flow: &Flow,
        drive: &Drive,
        step_thrust: Option<&StepThrust>,
    ) -> Vector6<f64> {
        let can_breach = matches!(body.restoring, Restoring::Submerged { .. });
        let (mut tau, summed) = match step_thrust {
            Some(t) if t.applies(s, &self.environment, can_breach) => (t.wrench(s), t.members),
            _ => (Vector6::zeros(), 0),
        };
        self.each_actuator_wrench(body, s, flow, drive, summed, |_, wrench| tau += wrench);
        tau
    }

    /// The table thrusters of a step under `drive` as one matrix (see [`StepThrust`]), into
    /// `t` (the simulation's, kept from step to step: built and returned, its 800 bytes were
    /// cleared and copied at every step, by vehicles without a thruster too).
    pub fn step_thrust_into(&self, drive: &Drive, t: &mut StepThrust) {
        t.clear();
        for (i, a) in self.actuators.iter().enumerate() {
            if let ActuatorKind::TableThruster(thruster) = &a.kind {
                if drive.gains[i] != 0.0 {
                    t.columns[i / HALF]
                        .set_column(i % HALF, &(thruster.wrench(1.0) * drive.gains[i]));
                    t.members |= 1 << i;
                    t.reach = t.reach.max(thruster.reach);
                }
            }
        }
    }

    /// Each actuator's generalised force at a state (at CO, body axes), one by one: the terms
    /// [`Vehicle::actuator_wrench`] sums, for what draws them (its first three rows are the
    /// actuator's force). Actuators past the vehicle's own are zero.
    pub fn actuator_wrenches(
        &self,
        body: &MarineBody,
        s: &SimState,
        drive: &Drive,
    ) -> [Vector6<f64>; MAX_ACTUATORS] {
        let mut out = [Vector6::zeros(); MAX_ACTUATORS];
        let flow = body.flow(&s.body, &self.environment);
        self.each_actuator_wrench(body, s, &flow, drive, 0, |i, wrench| out[i] = wrench);
        out
    }

    // One body of code for the sum the integrator uses and the terms a viewer draws, so the
    // two cannot disagree. The actuators in `summed` (bit i for actuator i) are left out:
    // the caller has their sum.
    fn each_actuator_wrench(
        &self,
        body: &MarineBody,
        s: &SimState,
        flow: &Flow,
        drive: &Drive,
        summed: u32,
        mut each: impl FnMut(usize, Vector6<f64>),
    ) {
        let r = &flow.r;
        let ctx = FlowContext {
            velocity_r: flow.nu_r.fixed_rows::<3>(0).into(),
            rates: s.body.rates_body,
            water_density: self.environment.water_density,
            voltage: drive.voltage,
        };
        let can_breach = matches!(body.restoring, Restoring::Submerged { .. });
        // Only the actuators not summed already, one bit at a time (a ROV's thrusters are all
        // in the step's matrix: nothing is left to visit).
        let n = self.actuators.len().min(MAX_ACTUATORS) as u32;
        let all = 1u32.checked_shl(n).map_or(u32::MAX, |b| b - 1);
        let mut rest = all & !summed;
        while rest != 0 {
            let i = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            let (a, gain) = (&self.actuators[i], drive.gains[i]);
            if gain == 0.0 {
                continue;
            }
            let wrench = a.wrench(s.actuators[i], &ctx) * gain;
            each(
                i,
                match a.position() {
                    Some(p) if can_breach => {
                        let depth =
                            s.body.position_ned.z + (r * p).z + self.environment.surface_elevation;
                        wrench * immersion(depth)
                    }
                    _ => wrench,
                },
            );
        }
    }

    /// The full derivative under what the actuators are given and an external body wrench
    /// (the wrench acts on marine craft only: a wheeled robot moves with its wheels), and the
    /// hull's submerged fraction (0 for a wheeled robot).
    pub fn derivative(
        &self,
        s: &SimState,
        drive: &Drive,
        external: &Vector6<f64>,
    ) -> (SimDerivative, f64) {
        let mut d = SimDerivative::default();
        let fraction = self.derivative_into(s, drive, external, None, &mut d);
        (d, fraction)
    }

    /// [`Self::derivative`] written into `out` (the integrator's stages stay where they
    /// are), at a stage of an RK4 step that began with `step_thrust` if given; returns the
    /// submerged fraction.
    pub fn derivative_into(
        &self,
        s: &SimState,
        drive: &Drive,
        external: &Vector6<f64>,
        step_thrust: Option<&StepThrust>,
        out: &mut SimDerivative,
    ) -> f64 {
        out.actuators = [0.0; MAX_ACTUATORS];
        for (i, a) in self.actuators.iter().enumerate() {
            out.actuators[i] =
                a.state_rate_at(s.actuators[i], drive.targets[i], drive.lag_rates[i]);
        }
        match &self.dynamics {
            Dynamics::Marine(body) => {
                let flow = body.flow(&s.body, &self.environment);
                let tau = external + self.actuator_wrench_in(body, s, &flow, drive, step_thrust);
                let eval = body.evaluate_in(&s.body, &flow, &tau, &self.environment);
                out.body = eval.derivative;
                out.joints = [0.0; MAX_JOINTS];
                eval.submerged_fraction
            }
            Dynamics::Wheeled(robot) => {
                wheeled_derivative(robot, s, drive, out);
                0.0
            }
        }
    }
}

/// Kinematics of a wheeled robot: the body moves with the twist of its wheels; ν̇ is the
/// twist's rate of change along the joints' motion ([`WheeledRobot::twist_and_rate`]).
fn wheeled_derivative(robot: &WheeledRobot, s: &SimState, drive: &Drive, out: &mut SimDerivative) {
    out.joints = robot.joint_rates_planned(&drive.commands, &drive.steer, &s.joints);
    let (twist, twist_dot) = robot.twist_and_rate(&s.joints, &out.joints);
    let r = quat_to_matrix(&s.body.attitude);
    let v_body = Vector3::new(twist.x, twist.y, 0.0);
    let w_body = Vector3::new(0.0, 0.0, twist.z);
    out.body = BodyDerivative {
        position_ned: r * v_body,
        attitude: quat_derivative(&s.body.attitude, &w_body),
        velocity_body: Vector3::new(twist_dot.x, twist_dot.y, 0.0),
        rates_body: Vector3::new(0.0, 0.0, twist_dot.z),
    };
}
