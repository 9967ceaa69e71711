//! Many vehicles, one world: one clock (integer µs), one sea — the same waves, wind and
//! current at every vehicle's position, each craft sampling the one field the world file's
//! scenario describes — and contacts between hulls. `file.rs` reads world files; `contact.rs`
//! finds hulls that meet and the forces between them.
//!
//! Each craft is a [`Simulation`]: its vehicle, state, commands, faults and sea probe. The world
//! steps them together, every one by the same step: first the contacts from where the hulls
//! are at the step's start (each craft's contact wrench, held over the step, as the tether's
//! pull is), then every craft's step, on as many threads as it is given. A craft's step reads
//! only its own state and its wrench, so the result is the same bit for bit whatever the
//! number of threads.

pub mod contact;
pub mod file;
pub mod shared;

use crate::config::ConfigError;
use crate::sim::Simulation;
use contact::{Body, ContactModel, Contacts, Touch};
use nalgebra::Vector6;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, Ordering};
use std::sync::Barrier;

/// The mass a wheeled robot's contacts are made stiff for (kg): it has none of its own in
/// the kinematic model, which external forces do not move.
const WHEELED_CONTACT_MASS_KG: f64 = 50.0;

/// One vehicle of the world.
#[derive(Debug, Clone)]
pub struct Craft {
    pub name: String,
    pub sim: Simulation,
    /// Half the hull's length, beam and height (m).
    pub half: nalgebra::Vector3<f64>,
    /// Its open-loop commands (`simulate --set`), by actuator.
    pub windows: Vec<crate::commands::CommandWindow>,
    /// A constant wrench of its own (body axes), under the contacts'.
    pub base_wrench: Vector6<f64>,
    pub link: file::LinkChoice,
}

/// The mass a vehicle's contacts are made stiff for (kg): its own, or for a (kinematic)
/// rover [`WHEELED_CONTACT_MASS_KG`].
pub fn contact_mass(vehicle: &crate::Vehicle) -> f64 {
    match &vehicle.dynamics {
        crate::vehicle::Dynamics::Marine(b) => b.mass,
        // A rover is kinematic: contact forces do not move it; this only sets the contact's
        // stiffness for the vehicle it meets.
        crate::vehicle::Dynamics::Wheeled(_) => WHEELED_CONTACT_MASS_KG,
    }
}

/// Refuses hulls that overlap where they start: they would be flung apart at the first step
/// by a contact force the user never meant. `crafts`: each vehicle's name and its file placed
/// at its start.
pub fn check_starts_apart(
    path: &std::path::Path,
    crafts: &[(&str, &crate::Vehicle)],
) -> Result<(), WorldError> {
    let bodies: Vec<Body> = crafts
        .iter()
        .map(|(_, v)| Body {
            centre: v.initial.position_ned,
            rotation: crate::math::quat_to_matrix(&v.initial.attitude),
            half: crate::hull::Hull::of(v).size / 2.0,
            velocity: nalgebra::Vector3::zeros(),
            rates_body: nalgebra::Vector3::zeros(),
            mass: contact_mass(v),
        })
        .collect();
    // Sorted along north, as the contacts' sweep: a thousand vehicles take a millisecond.
    let mut order: Vec<usize> = (0..bodies.len()).collect();
    order.sort_by(|&a, &b| bodies[a].centre.x.total_cmp(&bodies[b].centre.x));
    for (k, &i) in order.iter().enumerate() {
        let reach_i = bodies[i].half.norm();
        for &j in &order[k + 1..] {
            let reach = reach_i + bodies[j].half.norm();
            if bodies[j].centre.x - bodies[i].centre.x > reach {
                break;
            }
            if (bodies[j].centre - bodies[i].centre).norm() > reach {
                continue;
            }
            if let Some((depth, _, _)) = contact::overlap(&bodies[i], &bodies[j]) {
                let (a, b) = if i < j { (i, j) } else { (j, i) };
                return Err(WorldError::Usage(format!(
                    "{}: {} and {} start {:.0} mm into each other (NED {} at {} m, {} at {} m): start them apart",
                    path.display(),
                    crafts[a].0,
                    crafts[b].0,
                    depth * 1e3,
                    crafts[a].0,
                    ned_text(&bodies[a].centre),
                    crafts[b].0,
                    ned_text(&bodies[b].centre),
                )));
            }
        }
    }
    Ok(())
}

fn ned_text(p: &nalgebra::Vector3<f64>) -> String {
    format!("{:.2},{:.2},{:.2}", p.x, p.y, p.z)
}

impl Craft {
    fn body(&self) -> Body {
        let s = &self.sim.state.body;
        let k = self.sim.kinematics();
        let mass = contact_mass(&self.sim.vehicle);
        Body {
            centre: s.position_ned,
            rotation: crate::math::quat_to_matrix(&s.attitude),
            half: self.half,
            velocity: k.velocity_ned,
            rates_body: s.rates_body,
            mass,
        }
    }
}

/// A contact that started or ended, for the status line, the log and the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactEvent {
    pub time_us: u64,
    pub a: String,
    pub b: String,
    pub started: bool,
    pub depth_m: f64,
    pub force_n: f64,
}

impl ContactEvent {
    /// The columns of `contacts.csv`.
    pub const CSV_HEADER: &'static str = "t,a,b,event,depth_m,force_n";

    /// This event as a row of `contacts.csv`.
    pub fn csv_row(&self) -> String {
        format!(
            "{:.6},{},{},{},{:.4},{:.1}",
            self.time_us as f64 * 1e-6,
            self.a,
            self.b,
            if self.started { "start" } else { "end" },
            self.depth_m,
            self.force_n
        )
    }
}

impl ContactEvent {
    /// As the Foxglove scene's `/contacts` carries it.
    pub fn message(&self) -> crate::view::ContactMsg<'_> {
        crate::view::ContactMsg {
            t: self.time_us as f64 * 1e-6,
            a: &self.a,
            b: &self.b,
            event: if self.started { "start" } else { "end" },
            depth_m: self.depth_m,
            force_n: self.force_n,
        }
    }
}

#[derive(Debug)]
pub struct World {
    pub name: String,
    pub crafts: Vec<Craft>,
    pub time_us: u64,
    pub dt_us: u64,
    pub contact: ContactModel,
    contacts: Contacts,
    bodies: Vec<Body>,
    wrenches: Vec<Vector6<f64>>,
    commands: [f64; crate::actuators::MAX_ACTUATORS],
    /// Every contact start and end so far.
    pub events: Vec<ContactEvent>,
    /// Where any craft's command window starts or ends (µs, sorted): steps end there.
    edges: Vec<u64>,
    next_edge: usize,
}

impl World {
    /// The sea of a world file: its scenario's waves, wind and current (calm without one).
    pub fn sea_of(spec: &file::WorldSpec) -> Result<crate::sea::SeaSpec, WorldError> {
        match &spec.scenario {
            Some(p) => Ok(crate::scenario::load(p)
                .map_err(|e| WorldError::Usage(e.to_string()))?
                .sea),
            None => Ok(crate::sea::SeaSpec::default()),
        }
    }

    /// The world of a world file in `sea` (the one sea: every vehicle file's own current
    /// gives way to it): each vehicle loaded once per file and cloned, placed at its start.
    /// `dt_us`: the common step (none: the smallest every craft's file recommends).
    pub fn from_spec(
        spec: &file::WorldSpec,
        sea: &crate::sea::SeaSpec,
        dt_us: Option<u64>,
    ) -> Result<World, WorldError> {
        let mut loaded: Vec<(std::path::PathBuf, crate::Vehicle)> = Vec::new();
        let mut crafts = Vec::with_capacity(spec.crafts.len());
        let mut recommended = u64::MAX;
        for c in &spec.crafts {
            let vehicle = match loaded.iter().find(|(p, _)| *p == c.file) {
                Some((_, v)) => v.clone(),
                None => {
                    let v = crate::config::load_vehicle(&c.file)?;
                    loaded.push((c.file.clone(), v.clone()));
                    recommended = recommended.min(
                        crate::stability::recommended_dt(&v)
                            .map_or(crate::sim::DEFAULT_DT_US, |a| a.dt_us),
                    );
                    v
                }
            };
            let mut vehicle = vehicle;
            vehicle.environment.current_ned = nalgebra::Vector3::zeros();
            if sea.wind.is_some() && vehicle.is_surface_craft_without_wind_load() {
                return Err(WorldError::Usage(format!(
                    "{}: {}: {}: a wind needs the craft's [wind] section (areas and coefficients)",
                    spec.path.display(),
                    c.name,
                    c.file.display()
                )));
            }
            if let Some(d) = spec.seafloor_depth_m {
                vehicle.environment.seafloor_depth = d;
            }
            if let Some(s) = &c.start {
                vehicle.place(s).map_err(|e| {
                    WorldError::Usage(format!("{}: {}: {e}", spec.path.display(), c.name))
                })?;
            }
            let names: Vec<&str> = vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
            let windows = c
                .set
                .iter()
                .map(|s| crate::commands::parse_set(s, &names))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| {
                    WorldError::Usage(format!("{}: {}: set {e}", spec.path.display(), c.name))
                })?;
            let hull = crate::hull::Hull::of(&vehicle);
            let sim = Simulation::new(vehicle, 1);
            crafts.push(Craft {
                name: c.name.clone(),
                sim,
                half: hull.size / 2.0,
                windows,
                base_wrench: Vector6::zeros(),
                link: c.link.clone(),
            });
        }
        let placed: Vec<(&str, &crate::Vehicle)> = crafts
            .iter()
            .map(|c| (c.name.as_str(), &c.sim.vehicle))
            .collect();
        check_starts_apart(&spec.path, &placed)?;
        let dt_us = dt_us.unwrap_or(recommended).max(1);
        for c in &mut crafts {
            c.sim.dt_us = dt_us;
            c.sim.set_sea(sea.clone());
        }
        let n = crafts.len();
        let mut edges: Vec<u64> = crafts
            .iter()
            .flat_map(|c| crate::commands::window_edges(&c.windows))
            .collect();
        edges.sort_unstable();
        edges.dedup();
        Ok(World {
            name: spec.name.clone(),
            crafts,
            time_us: 0,
            dt_us,
            contact: ContactModel::for_step(dt_us as f64 * 1e-6),
            contacts: Contacts::default(),
            bodies: Vec::with_capacity(n),
            wrenches: vec![Vector6::zeros(); n],
            commands: [0.0; crate::actuators::MAX_ACTUATORS],
            events: Vec::new(),
            edges,
            next_edge: 0,
        })
    }

    /// The next step's length: `dt_us`, or less to end at a command window's edge or at
    /// `until_us`.
    fn step_length(&mut self, until_us: u64) -> u64 {
        while self
            .edges
            .get(self.next_edge)
            .is_some_and(|t| *t <= self.time_us)
        {
            self.next_edge += 1;
        }
        let end = self
            .edges
            .get(self.next_edge)
            .map_or(until_us, |t| (*t).min(until_us))
            .min(self.time_us + self.dt_us);
        end.saturating_sub(self.time_us).max(1)
    }

    /// The first craft whose simulation blew up, if any.
    pub fn blown_up(&self) -> Option<(&str, &crate::blow_up::BlowUp)> {
        self.crafts
            .iter()
            .find_map(|c| c.sim.blow_up().map(|b| (c.name.as_str(), b)))
    }

    /// A digest of every craft's state, bit for bit (FNV-1a over the state's f64s): equal
    /// digests, equal trajectories' ends.
    pub fn digest(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for c in &self.crafts {
            let b = &c.sim.state.body;
            let q = b.attitude.coords;
            for x in b
                .position_ned
                .iter()
                .chain(q.iter())
                .chain(b.velocity_body.iter())
                .chain(b.rates_body.iter())
            {
                for byte in x.to_bits().to_le_bytes() {
                    h ^= u64::from(byte);
                    h = h.wrapping_mul(0x0100_0000_01b3);
                }
            }
        }
        h
    }

    /// Steps of `dt_us` from now on (contacts made stiff for it).
    pub fn set_step(&mut self, dt_us: u64) {
        self.dt_us = dt_us.max(1);
        self.contact = ContactModel::for_step(self.dt_us as f64 * 1e-6);
        for c in &mut self.crafts {
            c.sim.dt_us = self.dt_us;
        }
    }

    /// The pairs in contact after the last step.
    pub fn touching(&self) -> &[Touch] {
        &self.contacts.now
    }

    /// Commands at the step's start from each craft's windows; contacts from the hulls as they
    /// are, into each craft's wrench for the step.
    fn prepare(&mut self) {
        let t = self.time_us as f64 / 1e6;
        for c in &mut self.crafts {
            if c.windows.is_empty() {
                continue;
            }
            let n = c.sim.vehicle.actuators.len();
            crate::commands::commands_at(&c.windows, n, t, &mut self.commands);
            for i in 0..n {
                c.sim.set_command(i, self.commands[i]);
            }
        }
        self.bodies.clear();
        self.bodies.extend(self.crafts.iter().map(Craft::body));
        for w in &mut self.wrenches {
            *w = Vector6::zeros();
        }
        self.contacts
            .update(&self.contact, &self.bodies, &mut self.wrenches);
        for (c, w) in self.crafts.iter_mut().zip(&self.wrenches) {
            c.sim.external_wrench = c.base_wrench + w;
        }
    }

    fn note_events(&mut self) {
        for (started, t) in self
            .contacts
            .started()
            .map(|t| (true, *t))
            .chain(self.contacts.ended().map(|t| (false, *t)))
            .collect::<Vec<_>>()
        {
            self.events.push(ContactEvent {
                time_us: self.time_us,
                a: self.crafts[t.a].name.clone(),
                b: self.crafts[t.b].name.clone(),
                started,
                depth_m: t.depth,
                force_n: t.force,
            });
        }
    }

    /// Every craft one step of `dt_us` (or `until_us`, if sooner), on one thread.
    pub fn step(&mut self, until_us: u64) {
        self.prepare();
        let h = self.step_length(until_us);
        for c in &mut self.crafts {
            c.sim.advance(h);
        }
        self.time_us += h;
        if !self.contacts.now.is_empty() || !self.contacts.before.is_empty() {
            self.note_events();
        }
    }

    /// Runs to `end_us`, or until `after` (called once a step, on this thread) says stop, on
    /// `threads` threads (each its share of the crafts, the same share every step). The same
    /// trajectories whatever `threads`: a craft's step reads only its own state and wrench.
    pub fn run_to(&mut self, end_us: u64, threads: usize, mut after: impl FnMut(&World) -> bool) {
        let threads = threads.clamp(1, self.crafts.len().max(1));
        if threads == 1 {
            while self.time_us < end_us {
                self.step(end_us);
                if !after(self) {
                    return;
                }
            }
            return;
        }
        // Workers live for the whole run and meet this thread at two barriers a step: no
        // thread started, nothing allocated, no craft moved per step.
        let n = self.crafts.len();
        let per = n.div_ceil(threads);
        let start = Barrier::new(threads);
        let done = Barrier::new(threads);
        let base = AtomicPtr::new(std::ptr::null_mut::<Craft>());
        let step_us = AtomicU64::new(0);
        let finished = AtomicBool::new(false);
        std::thread::scope(|scope| {
            for w in 1..threads {
                let (start, done, base, step_us, finished) =
                    (&start, &done, &base, &step_us, &finished);
                scope.spawn(move || loop {
                    start.wait();
                    if finished.load(Ordering::Acquire) {
                        return;
                    }
                    let (from, to) = ((w * per).min(n), ((w + 1) * per).min(n));
                    let h = step_us.load(Ordering::Acquire);
                    let p = base.load(Ordering::Acquire);
                    // SAFETY: `p` is this step's `self.crafts.as_mut_ptr()`, taken just before
                    // the start barrier; until the done barrier no one else touches crafts
                    // `from..to` (this thread's share alone), and the vector is neither grown
                    // nor dropped while the scope lives.
                    let share = unsafe { std::slice::from_raw_parts_mut(p.add(from), to - from) };
                    for c in share {
                        c.sim.advance(h);
                    }
                    done.wait();
                });
            }
            while self.time_us < end_us {
                self.prepare();
                let h = self.step_length(end_us);
                step_us.store(h, Ordering::Release);
                let p = self.crafts.as_mut_ptr();
                base.store(p, Ordering::Release);
                start.wait();
                // SAFETY: this thread's share, crafts 0..per, from the same pointer the workers
                // use for theirs; `self.crafts` is not touched again until the done barrier.
                let share = unsafe { std::slice::from_raw_parts_mut(p, per.min(n)) };
                for c in share {
                    c.sim.advance(h);
                }
                done.wait();
                self.time_us += h;
                if !self.contacts.now.is_empty() || !self.contacts.before.is_empty() {
                    self.note_events();
                }
                if !after(self) {
                    break;
                }
            }
            finished.store(true, Ordering::Release);
            start.wait();
        });
    }
}

/// A step's work (µs on one thread) below which more threads cost more than they save: each
/// step meets them at two barriers, tens of µs of wake-ups on a 2-core VM (`bench --swarm`:
/// 100 Otters in 15 wave components, 130 µs a step, ran slower on two threads; in 101, 300
/// µs a step, 30 % faster).
pub const THREADS_PAY_FROM_US: f64 = 200.0;

/// How many of `cores` threads to step a world on whose step takes `step_us` on one.
pub fn threads_worth(step_us: f64, cores: usize) -> usize {
    if step_us < THREADS_PAY_FROM_US {
        1
    } else {
        cores.max(1)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{0}")]
    Usage(String),
}
