//! Faults on a timeline: a thruster that dies half way, a GPS that drops out, a link that
//! loses packets — to tune station keeping and path following against them.
//!
//! A [`Fault`] is one effect on one target over a window of simulated time; a [`FaultPlan`]
//! is the timeline the [`Simulation`](crate::sim::Simulation) carries. The simulation
//! updates which faults are active at the start of every physics step (active exactly for
//! `from_us <= t < to_us`, `t` the step's start in integer µs, whatever the step size) and
//! asks the plan how the actuators are affected; the links ask it, at the time of each
//! reply, for the sensor faults ([`SensorFaults`]) and link faults ([`LinkFaults`]) in force.
//! The physics never sees a fault: only the commands, targets and force gains it is given.
//!
//! Actuator faults act where commands become actuator targets and forces, so they work the
//! same for every link and for `simulate`:
//!
//! | kind | what it does |
//! |---|---|
//! | `fail` | no force and no current; the state relaxes to zero (a thruster spins down) |
//! | `efficiency=F` | the actuator's force and moment × F (0..1); a command input's command × F |
//! | `stuck` | holds the state (thrust, shaft speed, deflection) and command it had when the fault began |
//! | `reversed` | the command negated |
//! | `offset=X` | X added to the normalised command, then clamped to −1..1 |
//!
//! Where several act on one actuator: `reversed`, `offset` and `efficiency` in the order
//! given, then `stuck` (it holds what it captured), then `fail` (it wins).

mod link;
mod parse;

pub use link::LinkImpairment;
pub use parse::{fault_from_table, faults_from_toml, line_of, parse_fault, FaultTable, TARGETS};

use crate::actuators::PerActuator;
use crate::sensors::SensorFaults;
use nalgebra::Vector3;
use std::fmt;

/// `to_us` of a fault given without an end: it lasts to the end of the run.
pub const FOREVER_US: u64 = u64::MAX;

/// What a fault does to an actuator (see the module's table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActuatorFault {
    Fail,
    Efficiency(f64),
    Stuck,
    Reversed,
    Offset(f64),
}

/// What a fault does to a sensor of the MAVLink HIL link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFault {
    /// `gps:loss`: no fix (HIL_GPS fix_type 1, as under water).
    GpsLoss,
    /// `gps:jump=M`: the position M metres further north.
    GpsJump { north_m: f64 },
    /// `gps:noise=M`: white noise of σ = M metres on each axis of the position.
    GpsNoise { sigma_m: f64 },
    /// `compass:bias=DEG`: the heading from the magnetometer reads DEG more.
    CompassBias { deg: f64 },
    /// `baro:drift=PA_PER_S`: the pressure ramps by this much per second from the start.
    BaroDrift { pa_per_s: f64 },
    /// `baro:freeze`: the barometer repeats its last reading.
    BaroFreeze,
    /// `imu:bias=M_S2` on every accelerometer axis, or `imu:bias_x=…` (`_y`, `_z`) on one.
    ImuBias { axis: Option<usize>, m_s2: f64 },
    /// `rangefinder:off`: no range (DISTANCE_SENSOR reports max + 1, out of range).
    RangefinderOff,
}

/// What a fault does to the autopilot link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkFault {
    /// `link:drop=F`: each reply (JSON) or sensor set (HIL) is lost with probability F.
    Drop { fraction: f64 },
    /// `link:latency=S`: replies carry the vehicle as it was S seconds of simulated time ago.
    Latency { seconds: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultEffect {
    /// On the vehicle's actuator `index` (file order).
    Actuator {
        index: usize,
        fault: ActuatorFault,
    },
    Sensor(SensorFault),
    Link(LinkFault),
}

/// One fault on the timeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// What it acts on, as written: an actuator's name, or `gps`, `compass`, `baro`, `imu`,
    /// `rangefinder`, `link`.
    pub target: String,
    pub effect: FaultEffect,
    /// Active for `from_us <= t < to_us` (µs of simulated time); [`FOREVER_US`]: no end.
    pub from_us: u64,
    pub to_us: u64,
}

/// [`Fault::kind_text`]: the kind as `--fault` writes it.
pub struct KindText<'a>(&'a Fault);

impl std::fmt::Display for KindText<'_> {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The kind's word, and its value if it has one.
        let (word, value) = match self.0.effect {
            FaultEffect::Actuator { fault, .. } => match fault {
                ActuatorFault::Fail => ("fail", None),
                ActuatorFault::Efficiency(f) => ("efficiency", Some(f)),
                ActuatorFault::Stuck => ("stuck", None),
                ActuatorFault::Reversed => ("reversed", None),
                ActuatorFault::Offset(x) => ("offset", Some(x)),
            },
            FaultEffect::Sensor(s) => match s {
                SensorFault::GpsLoss => ("loss", None),
                SensorFault::GpsJump { north_m } => ("jump", Some(north_m)),
                SensorFault::GpsNoise { sigma_m } => ("noise", Some(sigma_m)),
                SensorFault::CompassBias { deg } => ("bias", Some(deg)),
                SensorFault::BaroDrift { pa_per_s } => ("drift", Some(pa_per_s)),
                SensorFault::BaroFreeze => ("freeze", None),
                SensorFault::ImuBias { axis, m_s2 } => match axis {
                    None => ("bias", Some(m_s2)),
                    Some(a) => (["bias_x", "bias_y", "bias_z"][a.min(2)], Some(m_s2)),
                },
                SensorFault::RangefinderOff => ("off", None),
            },
            FaultEffect::Link(l) => match l {
                LinkFault::Drop { fraction } => ("drop", Some(fraction)),
                LinkFault::Latency { seconds } => ("latency", Some(seconds)),
            },
        };
        match value {
            None => out.write_str(word),
            Some(v) => write!(out, "{word}={v}"),
        }
    }
}

impl Fault {
    pub fn is_active_at(&self, t_us: u64) -> bool {
        self.from_us <= t_us && t_us < self.to_us
    }

    /// The kind as written after the target: `fail`, `efficiency=0.5`, `loss`, `drop=0.1`.
    /// Text to format, not a `String`: the CSV writes it on every row a fault is active, and
    /// the step loop allocates nothing.
    pub fn kind_text(&self) -> KindText<'_> {
        KindText(self)
    }

    /// `motor3 fail`: how the status line names it.
    pub fn label(&self) -> String {
        format!("{} {}", self.target, self.kind_text())
    }

    /// `motor3:fail`: how the CSV's `faults` column names it (the `--fault` syntax without
    /// its times).
    pub fn spec(&self) -> String {
        format!("{}:{}", self.target, self.kind_text())
    }

    pub fn is_sensor(&self) -> bool {
        matches!(self.effect, FaultEffect::Sensor(_))
    }

    pub fn is_link(&self) -> bool {
        matches!(self.effect, FaultEffect::Link(_))
    }
}

impl fmt::Display for Fault {
    /// `motor3 fail 20–40 s`, `gps loss from 30 s`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = |us: u64| us as f64 * 1e-6;
        if self.to_us == FOREVER_US {
            write!(f, "{} from {} s", self.label(), s(self.from_us))
        } else {
            write!(
                f,
                "{} {}–{} s",
                self.label(),
                s(self.from_us),
                s(self.to_us)
            )
        }
    }
}

/// A fault starting or ending, for the status line's event lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultEvent {
    /// Index into [`FaultPlan::faults`].
    pub fault: usize,
    pub started: bool,
    /// The start of the first step it was (or was no longer) active in (µs).
    pub time_us: u64,
}

/// The link faults in force at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkFaults {
    /// Probability that one reply is lost (several drop faults combine as independent losses).
    pub drop_fraction: f64,
    /// How old the vehicle state in a reply is (µs; the largest of several).
    pub latency_us: u64,
}

/// The timeline and what it holds now: which faults are active, what a stuck actuator
/// captured, the start and end events so far in this session.
#[derive(Debug, Clone, Default)]
pub struct FaultPlan {
    faults: Vec<Fault>,
    active: Vec<bool>,
    /// Per fault: the (state, command) a `stuck` actuator holds, captured when it began.
    held: Vec<(f64, f64)>,
    now_us: u64,
    events: Vec<FaultEvent>,
    session: u64,
    seed: u64,
}

impl FaultPlan {
    /// A timeline of these faults, none active yet. The seed (see [`FaultPlan::with_seed`])
    /// makes link drops reproducible.
    pub fn new(faults: Vec<Fault>) -> Self {
        let n = faults.len();
        Self {
            active: vec![false; n],
            held: vec![(0.0, 0.0); n],
            // Each fault starts and ends at most once a session: events never reallocate.
            events: Vec::with_capacity(2 * n),
            faults,
            now_us: 0,
            session: 0,
            seed: 1,
        }
    }

    /// The seed of the link's drop draws (`--seed`): the same seed drops the same replies.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    pub fn is_active(&self, index: usize) -> bool {
        self.active.get(index).copied().unwrap_or(false)
    }

    /// The faults active now, in the order given.
    pub fn active(&self) -> impl Iterator<Item = &Fault> {
        self.faults
            .iter()
            .zip(&self.active)
            .filter_map(|(f, on)| on.then_some(f))
    }

    /// The time the activity was last updated to (µs).
    pub fn time_us(&self) -> u64 {
        self.now_us
    }

    /// The starts and ends so far in this session, in order.
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    /// Counts resets ([`FaultPlan::restart`]): events of an earlier session are gone.
    pub fn session(&self) -> u64 {
        self.session
    }

    /// Back to before time 0 of a new session: nothing active, no events.
    pub fn restart(&mut self) {
        self.active.iter_mut().for_each(|a| *a = false);
        self.events.clear();
        self.session += 1;
        self.now_us = 0;
    }

    /// Makes active exactly the faults whose window holds `t_us`, recording each start and
    /// end. A `stuck` fault that starts captures its actuator's `states` and `commands`
    /// (the commands as shaped by the faults active until now).
    pub fn update(&mut self, t_us: u64, states: &PerActuator, commands: &PerActuator) {
        self.now_us = t_us;
        for (i, f) in self.faults.iter().enumerate() {
            let on = f.is_active_at(t_us);
            if on == self.active[i] {
                continue;
            }
            if let (
                true,
                FaultEffect::Actuator {
                    index,
                    fault: ActuatorFault::Stuck,
                },
            ) = (on, f.effect)
            {
                self.held[i] = (states[index], commands[index]);
            }
            self.active[i] = on;
            self.events.push(FaultEvent {
                fault: i,
                started: on,
                time_us: t_us,
            });
        }
    }

    fn active_actuator_faults(&self) -> impl Iterator<Item = (usize, usize, ActuatorFault)> + '_ {
        self.faults
            .iter()
            .enumerate()
            .filter(|(i, _)| self.active[*i])
            .filter_map(|(i, f)| match f.effect {
                FaultEffect::Actuator { index, fault } => Some((i, index, fault)),
                _ => None,
            })
    }

    fn failed(&self, actuator: usize) -> bool {
        self.active_actuator_faults()
            .any(|(_, index, fault)| index == actuator && fault == ActuatorFault::Fail)
    }

    /// The commands the actuators act on and the gains on their forces, from the commands
    /// received (see the module's table for the order).
    pub fn shape_commands(&self, commands: &mut PerActuator, gains: &mut PerActuator) {
        for (_, index, fault) in self.active_actuator_faults() {
            match fault {
                ActuatorFault::Reversed => commands[index] = -commands[index],
                ActuatorFault::Offset(x) => {
                    commands[index] = (commands[index] + x).clamp(-1.0, 1.0)
                }
                ActuatorFault::Efficiency(e) => gains[index] *= e,
                ActuatorFault::Stuck | ActuatorFault::Fail => {}
            }
        }
        for (i, index, fault) in self.active_actuator_faults() {
            if fault == ActuatorFault::Stuck {
                commands[index] = self.held[i].1;
            }
        }
        for (_, index, fault) in self.active_actuator_faults() {
            if fault == ActuatorFault::Fail {
                commands[index] = 0.0;
                gains[index] = 0.0;
            }
        }
    }

    /// A stuck actuator's target is the state it had when it stuck, so the state stays there
    /// (unless it also failed: then it relaxes to zero).
    pub fn hold_targets(&self, targets: &mut PerActuator) {
        for (i, index, fault) in self.active_actuator_faults() {
            if fault == ActuatorFault::Stuck && !self.failed(index) {
                targets[index] = self.held[i].0;
            }
        }
    }

    /// The sensor faults in force now, summed where several act on one reading.
    pub fn sensors(&self) -> SensorFaults {
        let mut s = SensorFaults::default();
        let mut noise_var = 0.0;
        for f in self.active() {
            let FaultEffect::Sensor(fault) = f.effect else {
                continue;
            };
            match fault {
                SensorFault::GpsLoss => s.gps_loss = true,
                SensorFault::GpsJump { north_m } => s.gps_offset_ned.x += north_m,
                SensorFault::GpsNoise { sigma_m } => noise_var += sigma_m * sigma_m,
                SensorFault::CompassBias { deg } => s.compass_bias_rad += deg.to_radians(),
                SensorFault::BaroDrift { pa_per_s } => {
                    s.baro_offset_pa += pa_per_s * (self.now_us - f.from_us) as f64 * 1e-6
                }
                SensorFault::BaroFreeze => s.baro_frozen = true,
                SensorFault::ImuBias { axis, m_s2 } => match axis {
                    None => s.accel_bias += Vector3::repeat(m_s2),
                    Some(a) => s.accel_bias[a.min(2)] += m_s2,
                },
                SensorFault::RangefinderOff => s.rangefinder_off = true,
            }
        }
        s.gps_noise_m = noise_var.sqrt();
        s
    }

    /// The link faults in force now.
    pub fn link(&self) -> LinkFaults {
        let mut kept = 1.0;
        let mut latency_us = 0;
        for f in self.active() {
            match f.effect {
                FaultEffect::Link(LinkFault::Drop { fraction }) => kept *= 1.0 - fraction,
                FaultEffect::Link(LinkFault::Latency { seconds }) => {
                    latency_us = latency_us.max(seconds_to_us(seconds))
                }
                _ => {}
            }
        }
        LinkFaults {
            drop_fraction: 1.0 - kept,
            latency_us,
        }
    }

    /// The longest latency anywhere on the timeline (µs): how much history a link keeps.
    pub fn max_latency_us(&self) -> u64 {
        self.faults
            .iter()
            .filter_map(|f| match f.effect {
                FaultEffect::Link(LinkFault::Latency { seconds }) => Some(seconds_to_us(seconds)),
                _ => None,
            })
            .max()
            .unwrap_or(0)
    }
}

/// Seconds of simulated time to integer µs (rounded; negative and NaN give 0).
pub fn seconds_to_us(s: f64) -> u64 {
    (s * 1e6).round().max(0.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actuators::MAX_ACTUATORS;

    fn fault(effect: FaultEffect, from_us: u64, to_us: u64) -> Fault {
        Fault {
            target: "m".into(),
            effect,
            from_us,
            to_us,
        }
    }

    fn act(index: usize, fault: ActuatorFault) -> FaultEffect {
        FaultEffect::Actuator { index, fault }
    }

    #[test]
    fn active_exactly_from_the_start_to_before_the_end() {
        let mut plan = FaultPlan::new(vec![fault(act(0, ActuatorFault::Fail), 20, 40)]);
        let zero = [0.0; MAX_ACTUATORS];
        let mut on = Vec::new();
        for t in 0..60 {
            plan.update(t, &zero, &zero);
            on.push(plan.is_active(0));
        }
        assert!(on[..20].iter().all(|a| !a) && on[20..40].iter().all(|a| *a));
        assert!(on[40..].iter().all(|a| !a));
        assert_eq!(
            plan.events(),
            [
                FaultEvent {
                    fault: 0,
                    started: true,
                    time_us: 20
                },
                FaultEvent {
                    fault: 0,
                    started: false,
                    time_us: 40
                }
            ]
        );
        plan.restart();
        assert!(plan.events().is_empty() && !plan.is_active(0) && plan.session() == 1);
    }

    #[test]
    fn commands_and_gains_compose_in_order_and_fail_wins() {
        let mut plan = FaultPlan::new(vec![
            fault(act(0, ActuatorFault::Reversed), 0, FOREVER_US),
            fault(act(0, ActuatorFault::Offset(0.3)), 0, FOREVER_US),
            fault(act(1, ActuatorFault::Efficiency(0.5)), 0, FOREVER_US),
            fault(act(1, ActuatorFault::Efficiency(0.5)), 0, FOREVER_US),
            fault(act(2, ActuatorFault::Offset(0.5)), 0, FOREVER_US),
            fault(act(3, ActuatorFault::Offset(0.5)), 0, FOREVER_US),
            fault(act(3, ActuatorFault::Fail), 0, FOREVER_US),
        ]);
        let zero = [0.0; MAX_ACTUATORS];
        plan.update(0, &zero, &zero);
        let mut c = [0.0; MAX_ACTUATORS];
        c[..4].copy_from_slice(&[0.5, 0.8, 0.9, 0.7]);
        let mut g = [1.0; MAX_ACTUATORS];
        plan.shape_commands(&mut c, &mut g);
        assert!((c[0] - (-0.5 + 0.3)).abs() < 1e-12, "{}", c[0]);
        assert_eq!((c[1], g[1]), (0.8, 0.25));
        assert_eq!(c[2], 1.0, "offset then clamped");
        assert_eq!((c[3], g[3]), (0.0, 0.0));
        assert_eq!(g[0], 1.0);
    }

    #[test]
    fn stuck_holds_what_it_had_when_it_began() {
        let mut plan = FaultPlan::new(vec![fault(act(1, ActuatorFault::Stuck), 10, 20)]);
        let mut states = [0.0; MAX_ACTUATORS];
        let mut commands = [0.0; MAX_ACTUATORS];
        states[1] = 12.5;
        commands[1] = 0.4;
        plan.update(10, &states, &commands);
        states[1] = -3.0;
        commands[1] = -1.0;
        plan.update(15, &states, &commands);
        let (mut c, mut g, mut t) = (commands, [1.0; MAX_ACTUATORS], [0.0; MAX_ACTUATORS]);
        plan.shape_commands(&mut c, &mut g);
        plan.hold_targets(&mut t);
        assert_eq!((c[1], t[1], g[1]), (0.4, 12.5, 1.0));
        plan.update(20, &states, &commands);
        let mut c = commands;
        plan.shape_commands(&mut c, &mut g);
        assert_eq!(c[1], -1.0, "free again");
    }

    #[test]
    fn sensor_and_link_faults_sum_where_they_meet() {
        let s = |f| FaultEffect::Sensor(f);
        let mut plan = FaultPlan::new(vec![
            fault(
                s(SensorFault::BaroDrift { pa_per_s: 10.0 }),
                2_000_000,
                FOREVER_US,
            ),
            fault(s(SensorFault::GpsNoise { sigma_m: 3.0 }), 0, FOREVER_US),
            fault(s(SensorFault::GpsNoise { sigma_m: 4.0 }), 0, FOREVER_US),
            fault(
                s(SensorFault::ImuBias {
                    axis: Some(2),
                    m_s2: 0.5,
                }),
                0,
                FOREVER_US,
            ),
            fault(
                FaultEffect::Link(LinkFault::Drop { fraction: 0.5 }),
                0,
                FOREVER_US,
            ),
            fault(
                FaultEffect::Link(LinkFault::Drop { fraction: 0.5 }),
                0,
                FOREVER_US,
            ),
            fault(
                FaultEffect::Link(LinkFault::Latency { seconds: 0.25 }),
                0,
                1,
            ),
        ]);
        let zero = [0.0; MAX_ACTUATORS];
        plan.update(5_000_000, &zero, &zero);
        let f = plan.sensors();
        assert!((f.baro_offset_pa - 30.0).abs() < 1e-9, "ramped for 3 s");
        assert!((f.gps_noise_m - 5.0).abs() < 1e-12);
        assert_eq!(f.accel_bias, Vector3::new(0.0, 0.0, 0.5));
        let l = plan.link();
        assert!((l.drop_fraction - 0.75).abs() < 1e-12);
        assert_eq!(l.latency_us, 0, "the latency fault is over");
        assert_eq!(plan.max_latency_us(), 250_000);
    }

    #[test]
    fn labels_read_as_written() {
        let f = Fault {
            target: "motor1".into(),
            effect: act(0, ActuatorFault::Efficiency(0.5)),
            from_us: 10_000_000,
            to_us: FOREVER_US,
        };
        assert_eq!(f.label(), "motor1 efficiency=0.5");
        assert_eq!(f.spec(), "motor1:efficiency=0.5");
        assert_eq!(f.to_string(), "motor1 efficiency=0.5 from 10 s");
    }
}
