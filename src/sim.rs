//! The simulation: a vehicle, its state, integer simulation time, and the commands it is
//! driven by. Clock policy (lockstep, real time, as fast as possible) belongs to the callers.

use crate::actuators::{ActuatorKind, PerActuator, MAX_ACTUATORS};
use crate::blow_up::{check_state, BlowUp};
use crate::faults::FaultPlan;
use crate::math::quat_to_matrix;
use crate::physics::integrator::{rk4_advance, rk4_stages, Integrable, Rk4Step};
use crate::physics::BodyState;
use crate::sea::{LocalSea, Sea, SeaSpec};
use crate::tether_run::{TetherRun, WinchWindow};
use crate::vehicle::{Drive, Dynamics, SimDerivative, SimState, StepThrust, Vehicle};
use nalgebra::{Vector3, Vector6};

/// Default physics step (µs): 1 kHz.
pub const DEFAULT_DT_US: u64 = 1000;

/// Counters of what the simulation had to correct in its inputs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputStats {
    /// Commands outside −1..1, clamped.
    pub commands_clamped: u64,
    /// NaN or infinite commands, replaced by 0.
    pub commands_not_finite: u64,
}

// Kinematics lives with the body state, below the sensors that read it and the faults that
// shape it, so none of them imports the simulation.
pub use crate::physics::state::Kinematics;

/// What a simulation shares a world with (`crate::world::shared`): one clock and contacts
/// with other vehicles, each of which its own autopilot steps. Asked before each step (a
/// frame's `advance`) for leave to take it — the world holds back a vehicle that is ahead of
/// the others — and for the wrench the others put on it over the step; told after it where
/// the vehicle is.
pub trait Surroundings: Send + Sync + std::fmt::Debug {
    /// Blocks until the step from `from_us` to `to_us` may be taken (or the world is
    /// stopping); the contact wrench on the body over it (body axes, at CO).
    fn before_step(&self, from_us: u64, to_us: u64, body: &BodyState) -> Vector6<f64>;
    /// The vehicle after the step.
    fn after_step(&self, time_us: u64, body: &BodyState);
}

#[derive(Debug, Clone)]
pub struct Simulation {
    pub vehicle: Vehicle,
    pub state: SimState,
    pub time_us: u64,
    pub dt_us: u64,
    commands: PerActuator,
    /// A constant body wrench (N, N·m) applied on top of the actuators.
    pub external_wrench: Vector6<f64>,
    pub input_stats: InputStats,
    pub steps: u64,
    /// A scenario's sea (waves, wind, a varying current); `None`: the vehicle file's calm
    /// environment, untouched.
    sea: Option<Sea>,
    /// What the sea was doing at the vehicle during the last step.
    pub local_sea: LocalSea,
    /// Charge drawn from the battery since the start (Ah), for its voltage to fall.
    pub charge_used_ah: f64,
    /// Faults on the timeline (none unless set): updated at the start of every step.
    faults: FaultPlan,
    /// Set when a step produced a state that is not finite or is exploding: the simulation
    /// then holds its last sane state and refuses to step until it is reset.
    blow_up: Option<Box<BlowUp>>,
    /// The last step: its start, its RK4 stages (written in place at every step) and when
    /// it began (µs). `simulate`'s rows between steps come from them ([`Simulation::state_at`]).
    stages: Rk4Step<SimState>,
    last_step_from_us: Option<u64>,
    /// The step's table thrusters as one matrix, formed in place at every step.
    thrust: StepThrust,
    /// The vehicle's tether, if it has one: its line, stepped with the vehicle
    /// (src/tether_run.rs).
    tether: Option<Box<TetherRun>>,
    /// The world this vehicle shares with others, if any: it gates each step and gives the
    /// contact wrench, held over the step.
    surroundings: Option<std::sync::Arc<dyn Surroundings>>,
    contact_wrench: Vector6<f64>,
}

impl Simulation {
    pub fn new(vehicle: Vehicle, dt_us: u64) -> Self {
        let state = vehicle.initial_state();
        let mut sim = Self {
            vehicle,
            state,
            time_us: 0,
            dt_us: dt_us.max(1),
            commands: [0.0; MAX_ACTUATORS],
            external_wrench: Vector6::zeros(),
            input_stats: InputStats::default(),
            steps: 0,
            sea: None,
            local_sea: LocalSea::default(),
            charge_used_ah: 0.0,
            faults: FaultPlan::default(),
            blow_up: None,
            stages: Rk4Step {
                start: state,
                h: 0.0,
                k: [SimDerivative::default(); 4],
            },
            last_step_from_us: None,
            thrust: StepThrust::empty(),
            tether: None,
            surroundings: None,
            contact_wrench: Vector6::zeros(),
        };
        sim.tether = TetherRun::new(&sim.vehicle, &sim.state.body).map(Box::new);
        sim.settle_instant_actuators();
        sim
    }

    /// Joins a world (`crate::world::shared`): from now on every step waits for its leave and
    /// feels its contacts, and a reset keeps the world's time.
    pub fn join(&mut self, surroundings: std::sync::Arc<dyn Surroundings>) {
        surroundings.after_step(self.time_us, &self.state.body);
        self.surroundings = Some(surroundings);
    }

    /// The wrench of the other vehicles' hulls on this one over the last step (body axes).
    pub fn contact_wrench(&self) -> &Vector6<f64> {
        &self.contact_wrench
    }

    /// The vehicle's tether, if it has one.
    pub fn tether(&self) -> Option<&TetherRun> {
        self.tether.as_deref()
    }

    /// Pay-out and haul-in on the tether's winch over the run (nothing without a tether).
    pub fn set_winch(&mut self, windows: &[WinchWindow]) {
        if let Some(t) = self.tether.as_mut() {
            t.set_winch(windows);
        }
    }

    /// The wrench (body axes) of everything applied from outside at `s`: the constant
    /// external wrench and the tether's pull as it is now.
    fn outside_wrench(&self, s: &SimState) -> Vector6<f64> {
        let outside = self.external_wrench + self.contact_wrench;
        match self.tether.as_deref() {
            Some(t) => outside + t.wrench(&t.end_force(), &s.body),
            None => outside,
        }
    }

    /// Puts the vehicle in a sea (see src/sea/): from now on it sets the environment's water
    /// velocity and acceleration, wave surface and wind at every step. A calm spec leaves the
    /// vehicle file's environment as it is.
    pub fn set_sea(&mut self, spec: SeaSpec) {
        if spec.is_calm() {
            self.sea = None;
            return;
        }
        let (surface_craft, waterplane) = match &self.vehicle.dynamics {
            Dynamics::Marine(b) => (
                matches!(b.restoring, crate::physics::Restoring::Surface { .. }),
                b.waterplane,
            ),
            Dynamics::Wheeled(_) => (false, None),
        };
        self.sea = Some(Sea::new(
            spec,
            &self.vehicle.environment,
            surface_craft,
            waterplane,
        ));
        self.update_sea(self.time_us);
        // The tether at rest again, in the current along its length.
        if let Some(t) = self.tether.as_mut() {
            t.settle_in(self.sea.as_ref(), &self.vehicle, &self.state.body);
        }
    }

    pub fn sea(&self) -> Option<&Sea> {
        self.sea.as_ref()
    }

    /// Back to the initial state at time 0, commands zero, the battery full, the faults'
    /// timeline from its start, the sea from its start; a blow-up is forgotten. In a world
    /// (see [`Simulation::join`]) the time goes on: the world has one clock, which one
    /// vehicle's restarted autopilot does not turn back; the sea and the faults go on with it.
    pub fn reset(&mut self) {
        self.state = self.vehicle.initial_state();
        self.blow_up = None;
        self.last_step_from_us = None;
        self.contact_wrench = Vector6::zeros();
        if self.surroundings.is_none() {
            self.time_us = 0;
            if let Some(sea) = self.sea.as_mut() {
                sea.reset();
            }
            self.faults.restart();
        }
        self.update_sea(self.time_us);
        self.commands = [0.0; MAX_ACTUATORS];
        self.charge_used_ah = 0.0;
        self.update_faults(self.time_us);
        self.settle_instant_actuators();
        if let Some(t) = self.tether.as_mut() {
            t.reset(&self.state.body);
        }
    }

    /// Puts these faults on the timeline; those whose window holds the current time are
    /// active from the next step.
    pub fn set_faults(&mut self, plan: FaultPlan) {
        self.faults = plan;
        self.update_faults(self.time_us);
        self.settle_instant_actuators();
    }

    pub fn faults(&self) -> &FaultPlan {
        &self.faults
    }

    /// The faults' activity at `t_us`, the start of the next step. A stuck actuator captures
    /// its command as the faults until now shaped it.
    fn update_faults(&mut self, t_us: u64) {
        if self.faults.is_empty() {
            return;
        }
        let (mut commands, mut gains) = (self.commands, [1.0; MAX_ACTUATORS]);
        self.faults.shape_commands(&mut commands, &mut gains);
        self.faults.update(t_us, &self.state.actuators, &commands);
    }

    /// What the actuators are given now: the commands through the active faults, the
    /// battery's voltage after the charge drawn, the targets, the gains on their forces.
    pub fn drive(&self) -> Drive {
        if self.faults.is_empty() {
            return self.vehicle.drive(&self.commands, self.charge_used_ah);
        }
        let (mut commands, mut gains) = (self.commands, [1.0; MAX_ACTUATORS]);
        self.faults.shape_commands(&mut commands, &mut gains);
        for (i, a) in self.vehicle.actuators.iter().enumerate() {
            // A command input (a rover's wheel speed) has no force of its own to scale.
            if matches!(a.kind, ActuatorKind::Input) {
                commands[i] *= gains[i];
            }
        }
        let mut drive = self.vehicle.drive(&commands, self.charge_used_ah);
        drive.gains = gains;
        self.faults.hold_targets(&mut drive.targets);
        drive
    }

    /// The actuators' generalised force on the body now (N, N·m at CO, body axes), faults
    /// included; zero for a wheeled robot.
    pub fn actuator_wrench(&self) -> Vector6<f64> {
        match &self.vehicle.dynamics {
            Dynamics::Marine(body) => {
                self.vehicle
                    .actuator_wrench(body, &self.state, &self.drive())
            }
            Dynamics::Wheeled(_) => Vector6::zeros(),
        }
    }

    /// Why the simulation stopped, if a step blew up (see [`BlowUp`]): from then on `step`
    /// and `advance` do nothing and the state is the last finite one.
    pub fn blow_up(&self) -> Option<&BlowUp> {
        self.blow_up.as_deref()
    }

    pub fn commands(&self) -> &PerActuator {
        &self.commands
    }

    /// Sets actuator `index` to a normalised command; NaN becomes 0 and values outside
    /// −1..1 are clamped, each counted.
    pub fn set_command(&mut self, index: usize, value: f64) {
        if index >= self.vehicle.actuators.len() {
            return;
        }
        let v = if !value.is_finite() {
            self.input_stats.commands_not_finite += 1;
            0.0
        } else if !(-1.0..=1.0).contains(&value) {
            self.input_stats.commands_clamped += 1;
            value.clamp(-1.0, 1.0)
        } else {
            value
        };
        self.commands[index] = v;
    }

    /// Actuators without dynamics take their target at once; returns what the actuators are
    /// given, which holds for the whole step (the commands do).
    fn settle_instant_actuators(&mut self) -> Drive {
        let drive = self.drive();
        for (i, a) in self.vehicle.actuators.iter().enumerate() {
            if a.is_instant() {
                self.state.actuators[i] = drive.targets[i];
            }
        }
        drive
    }

    /// The sea at the vehicle at `t_us` into the environment the physics reads; the step's
    /// forces then see it frozen over the step (its fastest waves change by 0.1 % in a 1 ms
    /// step).
    fn update_sea(&mut self, t_us: u64) {
        let Some(sea) = self.sea.as_mut() else {
            return;
        };
        let b = &self.state.body;
        let local = sea.local(&b.position_ned, b.euler().yaw, t_us);
        let env = &mut self.vehicle.environment;
        env.current_ned = local.water_velocity;
        env.water_acceleration_ned = local.water_acceleration;
        env.surface_elevation = local.surface.elevation;
        env.surface_slope_ned = [local.surface.slope_north, local.surface.slope_east];
        env.wind_ned = local.wind;
        self.local_sea = local;
    }

    /// One RK4 step from `t_us`; false (and the state kept) if it blew up.
    fn integrate(&mut self, t_us: u64, h: f64) -> bool {
        self.update_sea(t_us);
        let drive = self.settle_instant_actuators();
        let external = &(self.external_wrench + self.contact_wrench);
        let vehicle = &self.vehicle;
        vehicle.step_thrust_into(&drive, &mut self.thrust);
        let thrust = &self.thrust;
        // The tether's step first: its line sub-stepped with its end on the vehicle, which
        // then feels the line's mean pull over the step (a force at the attachment point,
        // turning with the body from stage to stage).
        let pull = match self.tether.as_deref_mut() {
            None => None,
            Some(t) => {
                // The vehicle's derivative without the line: its acceleration under
                // everything else, which the line's end takes over the step.
                let d0 = &mut self.stages.k[0];
                vehicle.derivative_into(&self.state, &drive, external, Some(thrust), d0);
                let sea = self.sea.as_ref();
                let mean = t.step(vehicle, &self.state.body, d0, sea, t_us, h);
                Some((mean, t.tether().attachment))
            }
        };
        rk4_stages(&self.state, h, &mut self.stages.k, |s, out| match &pull {
            Some((f, arm)) => {
                let outside = external + crate::tether_run::wrench_of(f, arm, &s.body);
                vehicle.derivative_into(s, &drive, &outside, Some(thrust), out);
            }
            None => {
                vehicle.derivative_into(s, &drive, external, Some(thrust), out);
            }
        });
        // The step's start is kept beside its stages (for `state_at`, and to fall back on
        // if the step blows up), and the step's end written over the state: one copy of
        // the state a step.
        self.stages.start = self.state;
        self.stages.h = h;
        rk4_advance(&self.stages.start, &self.stages.k, h, &mut self.state);
        self.vehicle.settle_wheels(&mut self.state);
        // Before renormalising, which would turn a NaN quaternion into the identity.
        let finding = check_state(&self.state).or_else(|| {
            let bad = self.tether.as_deref().is_some_and(|t| !t.is_finite());
            bad.then_some(crate::blow_up::Finding::NotFinite("tether"))
        });
        if let Some(finding) = finding {
            if let Some(t) = self.tether.as_mut() {
                t.abort();
            }
            self.state = self.stages.start;
            self.blow_up = Some(Box::new(BlowUp::new(
                &self.vehicle,
                &self.commands,
                self.steps + 1,
                t_us,
                h,
                finding,
                self.state,
            )));
            // The stages are this failed step's now.
            self.last_step_from_us = None;
            return false;
        }
        self.state.after_step();
        if let Some(t) = self.tether.as_mut() {
            t.finish(&self.state.body);
        }
        self.last_step_from_us = Some(t_us);
        self.charge_used_ah += drive.current * h / 3600.0;
        self.steps += 1;
        true
    }

    /// The state at `t_us` inside the last step (its start excluded, its end included; of an
    /// `advance` in several sub-steps, the last sub-step), from
    /// RK4's continuous extension of that step's own stages (third order; exact at the step's
    /// end); `None` outside it.
    pub fn state_at(&self, t_us: u64) -> Option<SimState> {
        let (from_us, step) = (self.last_step_from_us?, &self.stages);
        if t_us <= from_us || t_us > self.time_us {
            return None;
        }
        if t_us == self.time_us {
            return Some(self.state);
        }
        let theta = ((t_us - from_us) as f64 * 1e-6 / step.h).min(1.0);
        let mut s = step.at(theta);
        self.vehicle.settle_wheels(&mut s);
        Some(s)
    }

    /// One physics step of `dt_us` (nothing once the simulation has blown up).
    pub fn step(&mut self) {
        self.advance(self.dt_us);
    }

    /// Advances by exactly `duration_us`, in equal sub-steps no longer than `dt_us`. Faults
    /// are updated at each sub-step's start, to the whole µs; after a blow-up, the time stays
    /// at the last finite state.
    pub fn advance(&mut self, duration_us: u64) {
        if duration_us == 0 || self.blow_up.is_some() {
            return;
        }
        let n = duration_us.div_ceil(self.dt_us);
        let h = duration_us as f64 * 1e-6 / n as f64;
        let t0 = self.time_us;
        if let Some(s) = &self.surroundings {
            self.contact_wrench = s.before_step(t0, t0 + duration_us, &self.state.body);
        }
        for i in 1..=n {
            let start = (u128::from(i - 1) * u128::from(duration_us) / u128::from(n)) as u64;
            if !self.integrate(t0 + start, h) {
                self.time_us = t0 + start;
                break;
            }
            let elapsed = (u128::from(i) * u128::from(duration_us) / u128::from(n)) as u64;
            self.update_faults(t0 + elapsed);
            if i == n {
                self.time_us += duration_us;
            }
        }
        if let Some(s) = &self.surroundings {
            s.after_step(self.time_us, &self.state.body);
        }
    }

    /// The vehicle as sensors and logs see it now.
    pub fn kinematics(&self) -> Kinematics {
        let (d, submerged_fraction) = self.vehicle.derivative(
            &self.state,
            &self.drive(),
            &self.outside_wrench(&self.state),
        );
        let b = &self.state.body;
        let r = quat_to_matrix(&b.attitude);
        let mut acceleration_body = d.body.velocity_body + b.rates_body.cross(&b.velocity_body);
        if self.blow_up.is_some() && !acceleration_body.iter().all(|a| a.is_finite()) {
            // Held at the last finite state, which may be on the edge of overflowing: what the
            // links send stays finite.
            acceleration_body = Vector3::zeros();
        }
        let gravity_body = r.transpose() * Vector3::new(0.0, 0.0, self.vehicle.environment.gravity);
        Kinematics {
            time_us: self.time_us,
            position_ned: b.position_ned,
            attitude: b.unit_attitude(),
            euler: b.euler(),
            velocity_ned: r * b.velocity_body,
            velocity_body: b.velocity_body,
            rates_body: b.rates_body,
            acceleration_body,
            specific_force_body: acceleration_body - gravity_body,
            submerged_fraction,
        }
    }
}
