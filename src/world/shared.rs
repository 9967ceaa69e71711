//! A world whose vehicles are each stepped by their own autopilot (`run --world`): every
//! vehicle's link runs on a thread of its own, as it would alone, and its simulation asks the
//! shared world before each frame's step ([`crate::sim::Surroundings`]).
//!
//! **One clock.** A vehicle may step from `t` only when no other live vehicle is behind `t`:
//! so after its step it is ahead of the slowest by at most its own frame. The slowest always
//! may step, so there is no deadlock; the fastest autopilot waits for its reply (lockstep
//! holds it back). A vehicle joins the clock at its first step (its autopilot's first frame)
//! and stops holding the others once it has not stepped for [`SILENT_AFTER`]: an autopilot
//! that stopped sending freezes its own vehicle and no one else's.
//!
//! **The start.** Autopilots boot at their own pace (ArduSub's first frame comes in a second,
//! PX4's in several), and one that came late would join a world already ahead of it. So from
//! the first vehicle's first step, every linked vehicle not yet there counts as live at t = 0
//! for up to [`START_WAIT`]: the clock starts when all are there. One that comes later still
//! joins behind, and the others wait while it catches up.
//!
//! **Contact.** Each vehicle, before its step, meets the others where they last were (at most
//! a frame apart in time): its own side of each pair's force, held over the step. The events
//! of a pair are kept by its lower-numbered vehicle.

use super::contact::{self, Body, ContactModel};
use super::ContactEvent;
use crate::physics::BodyState;
use nalgebra::{Vector3, Vector6};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// A vehicle that has not stepped for this long holds no one back.
pub const SILENT_AFTER: Duration = Duration::from_secs(2);

/// How long the world holds its clock at the start for a linked vehicle's first frame.
pub const START_WAIT: Duration = Duration::from_secs(30);

/// How often a waiting vehicle looks again at who is silent.
const RECHECK: Duration = Duration::from_millis(100);

#[derive(Debug)]
struct Member {
    name: String,
    half: Vector3<f64>,
    mass: f64,
    time_us: u64,
    body: BodyState,
    /// Its simulation has said where it is (it joined the world).
    placed: bool,
    /// Stepped at least once (its autopilot is there).
    joined: bool,
    /// Inside `before_step`, waiting for leave: not silent.
    waiting: bool,
    last_step: Instant,
    /// When it last came on the clock (joined, or stepped again after a silence).
    live_from: Instant,
    /// When its current step began (it left the wait).
    step_began: Instant,
    /// Open loop: it follows the clock, stepping only while some vehicle with an autopilot
    /// is live (else it would run ahead of a world whose autopilots are still booting).
    follower: bool,
    /// Its last step's length (µs): the frame its autopilot asks for.
    frame_us: u64,
    /// The pairs (with higher-numbered vehicles) it touched at its last step.
    touching: Vec<usize>,
    /// The same at the step before: the two swap each step, so nothing is allocated.
    touched: Vec<usize>,
}

impl Member {
    /// Holds the others back: stepping, or (not yet there) awaited at the start.
    fn live(&self, now: Instant, started: Start) -> bool {
        if self.joined {
            self.waiting || now.duration_since(self.last_step) < SILENT_AFTER
        } else {
            self.awaited(now, started)
        }
    }

    /// A linked vehicle whose autopilot has not come yet, inside the start's wait.
    fn awaited(&self, now: Instant, started: Start) -> bool {
        !self.joined
            && !self.follower
            && started
                .at
                .is_some_and(|t| now.duration_since(t) < started.wait)
    }

    fn contact_body(&self) -> Body {
        let rotation = crate::math::quat_to_matrix(&self.body.attitude);
        Body {
            centre: self.body.position_ned,
            rotation,
            half: self.half,
            velocity: rotation * self.body.velocity_body,
            rates_body: self.body.rates_body,
            mass: self.mass,
        }
    }
}

/// The clock's record: the largest lead of one live vehicle over another seen after a step,
/// and that lead less the leader's own frame (≤ 0 while the clock holds).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Skew {
    pub max_lead_us: u64,
    pub max_over_frame_us: i64,
    /// Steps taken while two or more vehicles were live.
    pub steps_together: u64,
}

/// The start's wait: from the first vehicle's first step, for so long.
#[derive(Debug, Clone, Copy)]
struct Start {
    at: Option<Instant>,
    wait: Duration,
}

#[derive(Debug)]
struct State {
    members: Vec<Member>,
    started: Start,
    events: Vec<ContactEvent>,
    skew: Skew,
}

/// The world the vehicles' threads share.
#[derive(Debug)]
pub struct SharedWorld {
    state: Mutex<State>,
    moved: Condvar,
    stopping: AtomicBool,
    contact: ContactModel,
}

/// One vehicle's place in the shared world: what its simulation joins.
#[derive(Debug, Clone)]
pub struct Place {
    world: Arc<SharedWorld>,
    index: usize,
}

/// What a vehicle brings to the shared world.
pub struct Entrant {
    pub name: String,
    /// Half the hull's length, beam and height (m).
    pub half: Vector3<f64>,
    /// The mass its contacts are made stiff for (kg).
    pub mass: f64,
    /// Open loop (no autopilot): it follows the others' clock.
    pub follower: bool,
}

/// What a vehicle's run needs to take its place in the shared world.
#[derive(Debug, Clone)]
pub struct Seat {
    pub name: String,
    pub place: Arc<Place>,
    /// The world's seafloor, over the vehicle file's.
    pub seafloor_depth_m: Option<f64>,
    /// The world's home (its first vehicle's), over the vehicle file's: positions are NED
    /// from one origin, and every autopilot is told the same.
    pub home: crate::math::geodesy::GeoPoint,
    /// Its acoustic positioning's array on another vehicle of the world, if so.
    pub acoustic_topside: Option<crate::sensors::MovingTopside>,
    /// Its place in the fleet's Foxglove scene, if the world is shown or recorded.
    pub view: Option<crate::view::FleetSeat>,
}

/// A vehicle of the world as a moving topside: its latest pose (at most a frame from the
/// time of the vehicle asking).
#[derive(Debug)]
struct TopsideOf {
    world: Arc<SharedWorld>,
    index: usize,
}

impl crate::sensors::TopsideSource for TopsideOf {
    fn pose(&self) -> Option<crate::sensors::TopsidePose> {
        let s = self.world.lock();
        let m = &s.members[self.index];
        m.placed.then_some(crate::sensors::TopsidePose {
            position_ned: m.body.position_ned,
            attitude: nalgebra::UnitQuaternion::new_normalize(m.body.attitude),
            rates_body: m.body.rates_body,
        })
    }
}

/// One vehicle as the world's status line shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct MemberStatus {
    pub name: String,
    pub time_us: u64,
    pub joined: bool,
    pub live: bool,
    /// Not there yet, and the world holds its clock for it.
    pub awaited: bool,
    pub position_ned: Vector3<f64>,
}

impl SharedWorld {
    /// `dt_s`: the shortest step any vehicle takes, which the contact's period must resolve.
    pub fn new(entrants: Vec<Entrant>, dt_s: f64) -> Arc<SharedWorld> {
        let now = Instant::now();
        let members = entrants
            .into_iter()
            .map(|e| Member {
                name: e.name,
                half: e.half,
                mass: e.mass,
                time_us: 0,
                body: BodyState::default(),
                placed: false,
                follower: e.follower,
                joined: false,
                waiting: false,
                last_step: now,
                live_from: now,
                step_began: now,
                frame_us: 0,
                touching: Vec::new(),
                touched: Vec::new(),
            })
            .collect();
        Arc::new(SharedWorld {
            state: Mutex::new(State {
                members,
                started: Start {
                    at: None,
                    wait: START_WAIT,
                },
                events: Vec::new(),
                skew: Skew::default(),
            }),
            moved: Condvar::new(),
            stopping: AtomicBool::new(false),
            contact: ContactModel::for_step(dt_s),
        })
    }

    /// Vehicle `index`'s place (the order of the entrants).
    pub fn place(self: &Arc<Self>, index: usize) -> Arc<Place> {
        Arc::new(Place {
            world: self.clone(),
            index,
        })
    }

    /// Vehicle `index` as a topside for another's acoustic positioning.
    pub fn topside(self: &Arc<Self>, index: usize) -> Arc<dyn crate::sensors::TopsideSource> {
        Arc::new(TopsideOf {
            world: self.clone(),
            index,
        })
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A vehicle's thread that panicked leaves the state as consistent as after any step.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// How long the start waits for the linked vehicles not yet there ([`START_WAIT`]).
    pub fn set_start_wait(&self, wait: Duration) {
        self.lock().started.wait = wait;
    }

    /// No one waits any more: the run is ending.
    pub fn stop(&self) {
        self.stopping.store(true, Ordering::Release);
        self.moved.notify_all();
    }

    /// The contact events from the `from`-th on.
    pub fn events_since(&self, from: usize) -> Vec<ContactEvent> {
        self.lock()
            .events
            .get(from..)
            .map(<[_]>::to_vec)
            .unwrap_or_default()
    }

    pub fn skew(&self) -> Skew {
        self.lock().skew
    }

    pub fn status(&self) -> Vec<MemberStatus> {
        let now = Instant::now();
        let s = self.lock();
        s.members
            .iter()
            .map(|m| MemberStatus {
                name: m.name.clone(),
                time_us: m.time_us,
                joined: m.joined,
                live: m.live(now, s.started),
                awaited: m.awaited(now, s.started),
                position_ned: m.body.position_ned,
            })
            .collect()
    }

    /// Where vehicle `name` is and when (its last step's end): a moving topside's pose.
    pub fn pose_of(&self, name: &str) -> Option<(u64, BodyState)> {
        self.lock()
            .members
            .iter()
            .find(|m| m.name == name)
            .map(|m| (m.time_us, m.body))
    }
}

impl crate::sim::Surroundings for Place {
    fn before_step(&self, from_us: u64, to_us: u64, body: &BodyState) -> Vector6<f64> {
        let w = &self.world;
        let i = self.index;
        let mut s = w.lock();
        let now = Instant::now();
        s.started.at.get_or_insert(now);
        if !s.members[i].live(now, s.started) || !s.members[i].joined {
            s.members[i].live_from = now;
        }
        s.members[i].joined = true;
        s.members[i].waiting = true;
        s.members[i].body = *body;
        loop {
            if w.stopping.load(Ordering::Acquire) {
                break;
            }
            let now = Instant::now();
            let started = s.started;
            let behind = s
                .members
                .iter()
                .enumerate()
                .any(|(j, m)| j != i && m.live(now, started) && m.time_us < from_us);
            let led = !s.members[i].follower
                || s.members
                    .iter()
                    .any(|m| !m.follower && m.live(now, started));
            if !behind && led {
                break;
            }
            s = w
                .moved
                .wait_timeout(s, RECHECK)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
        let State {
            members, events, ..
        } = &mut *s;
        // Live through its step, however long the machine takes over it.
        let now = Instant::now();
        members[i].waiting = false;
        members[i].last_step = now;
        members[i].step_began = now;
        members[i].frame_us = to_us - from_us;
        let me = members[i].contact_body();
        let mut wrench = Vector6::zeros();
        let before = std::mem::take(&mut members[i].touching);
        let mut touching = std::mem::take(&mut members[i].touched);
        touching.clear();
        for (j, other) in members.iter().enumerate() {
            if j == i || !other.placed {
                continue;
            }
            let them = other.contact_body();
            if (me.centre - them.centre).norm() > me.half.norm() + them.half.norm() {
                continue;
            }
            let Some((depth, n, p)) = contact::overlap(&them, &me) else {
                continue;
            };
            let f = contact::force(&w.contact, &them, &me, depth, &n, &p);
            wrench += contact::wrench_on(&me, &f, &p);
            if i < j {
                touching.push(j);
                if !before.contains(&j) {
                    events.push(ContactEvent {
                        time_us: from_us,
                        a: members[i].name.clone(),
                        b: other.name.clone(),
                        started: true,
                        depth_m: depth,
                        force_n: f.norm(),
                    });
                }
            }
        }
        for j in before.iter().filter(|j| !touching.contains(j)) {
            events.push(ContactEvent {
                time_us: from_us,
                a: members[i].name.clone(),
                b: members[*j].name.clone(),
                started: false,
                depth_m: 0.0,
                force_n: 0.0,
            });
        }
        members[i].touching = touching;
        members[i].touched = before;
        wrench
    }

    fn after_step(&self, time_us: u64, body: &BodyState) {
        let w = &self.world;
        let i = self.index;
        let mut s = w.lock();
        let now = Instant::now();
        let State {
            members,
            skew,
            started,
            ..
        } = &mut *s;
        let started = *started;
        let m = &mut members[i];
        m.time_us = time_us;
        m.body = *body;
        m.placed = true;
        m.last_step = now;
        // The clock's record is of the run, not of its end (the stop lets everyone go), and of
        // the vehicles live through this whole step: one that joined late or came back from a
        // silence meanwhile is behind by its absence, not by the clock, and the others wait
        // for it from their next step.
        if m.joined && !w.stopping.load(Ordering::Acquire) {
            let (frame, began) = (m.frame_us, m.step_began);
            let mut together = 0;
            let mut slowest = time_us;
            for m in members
                .iter()
                .filter(|m| m.live(now, started) && m.live_from <= began)
            {
                together += 1;
                slowest = slowest.min(m.time_us);
            }
            if together >= 2 {
                let lead = time_us.saturating_sub(slowest);
                skew.steps_together += 1;
                skew.max_lead_us = skew.max_lead_us.max(lead);
                let over = lead as i64 - frame as i64;
                if skew.steps_together == 1 || over > skew.max_over_frame_us {
                    skew.max_over_frame_us = over;
                }
            }
        }
        drop(s);
        w.moved.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Surroundings;

    fn entrant(name: &str) -> Entrant {
        Entrant {
            name: name.into(),
            half: Vector3::new(1.0, 0.5, 0.3),
            mass: 50.0,
            follower: false,
        }
    }

    fn at(north: f64) -> BodyState {
        BodyState {
            position_ned: Vector3::new(north, 0.0, 0.0),
            ..Default::default()
        }
    }

    #[test]
    fn a_vehicle_ahead_waits_for_the_one_behind_and_a_silent_one_holds_no_one() {
        let w = SharedWorld::new(vec![entrant("a"), entrant("b")], 0.01);
        let (a, b) = (w.place(0), w.place(1));
        // Both join at 0; a steps to 10 ms.
        a.before_step(0, 10_000, &at(0.0));
        a.after_step(10_000, &at(0.0));
        b.before_step(0, 4_000, &at(50.0));
        b.after_step(4_000, &at(50.0));
        // a, at 10 ms, must wait until b reaches 10 ms.
        let waiter = {
            let a = a.clone();
            std::thread::spawn(move || {
                let t = Instant::now();
                a.before_step(10_000, 20_000, &at(0.0));
                t.elapsed()
            })
        };
        std::thread::sleep(Duration::from_millis(300));
        assert!(!waiter.is_finished(), "a stepped while b was behind it");
        b.before_step(4_000, 8_000, &at(50.0));
        b.after_step(8_000, &at(50.0));
        std::thread::sleep(Duration::from_millis(100));
        assert!(!waiter.is_finished(), "b is still behind a");
        b.before_step(8_000, 12_000, &at(50.0));
        b.after_step(12_000, &at(50.0));
        let waited = waiter.join().unwrap();
        assert!(waited >= Duration::from_millis(350), "{waited:?}");
        a.after_step(20_000, &at(0.0));
        let skew = w.skew();
        assert!(skew.max_over_frame_us <= 0, "{skew:?}");
        // b goes silent: after SILENT_AFTER, a steps on alone.
        let t = Instant::now();
        a.before_step(20_000, 30_000, &at(0.0));
        let waited = t.elapsed();
        assert!(
            waited >= Duration::from_millis(1500) && waited < SILENT_AFTER + Duration::from_secs(1),
            "{waited:?}"
        );
        assert!(!w.status()[1].live);
        a.after_step(30_000, &at(0.0));
        // b comes back while a is inside a step: it is behind by its silence, not by the
        // clock (the record leaves it out), and a waits for it from its next step on.
        a.before_step(30_000, 40_000, &at(0.0));
        b.before_step(12_000, 16_000, &at(50.0));
        b.after_step(16_000, &at(50.0));
        a.after_step(40_000, &at(0.0));
        assert!(w.skew().max_over_frame_us <= 0, "{:?}", w.skew());
        let waiter = {
            let a = a.clone();
            std::thread::spawn(move || a.before_step(40_000, 50_000, &at(0.0)))
        };
        std::thread::sleep(Duration::from_millis(200));
        assert!(!waiter.is_finished(), "a stepped past b, who is back");
        for k in 0..6 {
            b.before_step(16_000 + k * 4_000, 20_000 + k * 4_000, &at(50.0));
            b.after_step(20_000 + k * 4_000, &at(50.0));
        }
        waiter.join().unwrap();
    }

    #[test]
    fn the_clock_starts_when_every_linked_vehicle_is_there_or_the_wait_is_over() {
        let w = SharedWorld::new(
            vec![entrant("early"), entrant("late"), entrant("absent")],
            0.01,
        );
        w.set_start_wait(Duration::from_millis(600));
        let (early, late) = (w.place(0), w.place(1));
        // The early one takes its first frame, then is held at it for the others.
        early.before_step(0, 10_000, &at(0.0));
        early.after_step(10_000, &at(0.0));
        let waiter = {
            let early = early.clone();
            std::thread::spawn(move || {
                let t = Instant::now();
                early.before_step(10_000, 20_000, &at(0.0));
                t.elapsed()
            })
        };
        std::thread::sleep(Duration::from_millis(200));
        assert!(!waiter.is_finished(), "it stepped before the others came");
        assert!(w.status()[1].awaited && w.status()[2].awaited);
        // The late one comes and catches up; the absent one never does: after the wait,
        // the clock goes on without it.
        late.before_step(0, 10_000, &at(50.0));
        late.after_step(10_000, &at(50.0));
        let waited = waiter.join().unwrap();
        assert!(
            waited >= Duration::from_millis(300) && waited < Duration::from_secs(2),
            "{waited:?}"
        );
        early.after_step(20_000, &at(0.0));
        let status = w.status();
        assert!(!status[2].awaited && !status[2].live && !status[2].joined);
        let skew = w.skew();
        assert!(skew.max_over_frame_us <= 0, "{skew:?}");
    }

    #[test]
    fn hulls_that_meet_push_each_other_apart_and_the_meeting_is_an_event() {
        let w = SharedWorld::new(vec![entrant("a"), entrant("b")], 0.01);
        let (a, b) = (w.place(0), w.place(1));
        a.after_step(0, &at(0.0));
        b.after_step(0, &at(1.9));
        let fa = a.before_step(0, 10_000, &at(0.0));
        let fb = b.before_step(0, 10_000, &at(1.9));
        assert!(fa[0] < 0.0 && fb[0] > 0.0, "{fa} {fb}");
        assert!((fa[0] + fb[0]).abs() < 1e-9);
        let events = w.events_since(0);
        assert_eq!(events.len(), 1);
        assert_eq!(
            (
                events[0].a.as_str(),
                events[0].b.as_str(),
                events[0].started
            ),
            ("a", "b", true)
        );
        a.after_step(10_000, &at(0.0));
        b.after_step(10_000, &at(5.0));
        a.before_step(10_000, 20_000, &at(0.0));
        let events = w.events_since(1);
        assert_eq!(events.len(), 1);
        assert!(!events[0].started);
    }
}
