//! What a link does under `link:drop` and `link:latency`, the same for the ArduPilot JSON
//! link and the MAVLink HIL link.
//!
//! Both links are in lockstep: the autopilot's clock is the simulator's, and it waits for
//! each reply before it sends the next frame (JSON) or steps its own time (HIL). Holding a
//! reply back would stop both clocks — a deadlock in lockstep, a stall in free-run. So a
//! latency delays what a reply *says*, not when it is sent: each reply carries the vehicle
//! (pose, velocities, IMU, everything the sensors are made from) as it was `latency` seconds
//! of simulated time ago, under the current time stamp. The autopilot sees exactly a
//! transport delay of that length on its sensors, the lockstep never waits, and the run
//! stays reproducible. A drop does withhold the reply: ArduPilot resends the same frame after
//! about 1.1 s of wall time without one (answered or dropped again as any reply); PX4's
//! lockstep waits its bounded timeout and the simulator steps on.

use super::FaultPlan;
use crate::physics::state::Kinematics;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::collections::VecDeque;

/// Mixed into the plan's seed so that the drops are not the sensor noise's draws.
const DROP_SALT: u64 = 0xD209_5EED;

/// One link's drop draws and its history of the vehicle for latency.
#[derive(Debug, Clone, Default)]
pub struct LinkImpairment {
    /// Seeded from the plan on the first draw, so the same `--seed` drops the same replies.
    rng: Option<Pcg64Mcg>,
    /// The vehicle at each reply, oldest first, as far back as the longest latency of the
    /// plan. It grows to that length once and then stays (no allocation per step after).
    history: VecDeque<Kinematics>,
}

impl LinkImpairment {
    /// The vehicle a reply at `now.time_us` should describe: `now` itself, or under a latency
    /// fault the newest state at least that old (the oldest one kept while the run is younger
    /// than the latency), stamped with the current time. Records `now` whenever the plan has
    /// a latency anywhere, so that the history is full when the fault begins.
    pub fn delayed(&mut self, now: Kinematics, plan: &FaultPlan) -> Kinematics {
        let keep_us = plan.max_latency_us();
        if keep_us == 0 {
            return now;
        }
        if self
            .history
            .back()
            .is_some_and(|last| last.time_us > now.time_us)
        {
            // Time went back: a new session (ArduPilot restarted), its past is not ours.
            self.history.clear();
        }
        self.history.push_back(now);
        let horizon = now.time_us.saturating_sub(keep_us);
        while self.history.len() >= 2 && self.history[1].time_us <= horizon {
            self.history.pop_front();
        }
        let latency_us = plan.link().latency_us;
        if latency_us == 0 {
            return now;
        }
        let when = now.time_us.saturating_sub(latency_us);
        let newer = self.history.partition_point(|k| k.time_us <= when);
        let old = self.history[newer.saturating_sub(1)];
        Kinematics {
            time_us: now.time_us,
            ..old
        }
    }

    /// Whether to drop this reply: a seeded draw against the plan's drop fraction now (no
    /// draw at all while none is in force). The link counts what it drops.
    pub fn drop_now(&mut self, plan: &FaultPlan) -> bool {
        let p = plan.link().drop_fraction;
        if p <= 0.0 {
            return false;
        }
        let rng = self
            .rng
            .get_or_insert_with(|| Pcg64Mcg::seed_from_u64(plan.seed() ^ DROP_SALT));
        rng.random::<f64>() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actuators::MAX_ACTUATORS;
    use crate::faults::{Fault, FaultEffect, LinkFault, FOREVER_US};
    use nalgebra::{UnitQuaternion, Vector3};

    fn at(t_us: u64) -> Kinematics {
        Kinematics {
            time_us: t_us,
            position_ned: Vector3::new(t_us as f64, 0.0, 0.0),
            attitude: UnitQuaternion::identity(),
            euler: crate::math::Euler {
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
            },
            velocity_ned: Vector3::zeros(),
            velocity_body: Vector3::zeros(),
            rates_body: Vector3::zeros(),
            acceleration_body: Vector3::zeros(),
            specific_force_body: Vector3::zeros(),
            submerged_fraction: 1.0,
        }
    }

    fn plan(effect: LinkFault, from_us: u64) -> FaultPlan {
        FaultPlan::new(vec![Fault {
            target: "link".into(),
            effect: FaultEffect::Link(effect),
            from_us,
            to_us: FOREVER_US,
        }])
    }

    #[test]
    fn latency_gives_the_state_that_old_under_the_current_time() {
        let mut p = plan(LinkFault::Latency { seconds: 0.01 }, 20_000);
        let mut link = LinkImpairment::default();
        let zero = [0.0; MAX_ACTUATORS];
        for t in (0..=40_000).step_by(4000) {
            p.update(t, &zero, &zero);
            let k = link.delayed(at(t), &p);
            assert_eq!(k.time_us, t);
            // From 20 ms the newest state at least 10 ms old: 4 ms steps → t − 12 ms.
            let expected = if t < 20_000 { t } else { t - 12_000 };
            assert_eq!(k.position_ned.x, expected as f64, "at {t}");
        }
        assert!(link.history.len() <= 5, "kept only as far back as needed");
    }

    #[test]
    fn drops_are_seeded_and_near_their_fraction() {
        let mut p = plan(LinkFault::Drop { fraction: 0.2 }, 0);
        p.update(0, &[0.0; MAX_ACTUATORS], &[0.0; MAX_ACTUATORS]);
        let draws = |p: &FaultPlan| {
            let mut link = LinkImpairment::default();
            (0..10_000).map(|_| link.drop_now(p)).collect::<Vec<_>>()
        };
        let a = draws(&p);
        assert_eq!(a, draws(&p));
        let n = a.iter().filter(|d| **d).count();
        // σ = √(10 000 · 0.2 · 0.8) = 40: within 4σ.
        assert!((1840..=2160).contains(&n), "{n}");
        let other = draws(&p.clone().with_seed(7));
        assert_ne!(a, other, "another seed, other drops");
    }
}
