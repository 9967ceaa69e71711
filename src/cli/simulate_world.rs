//! `marine-sitl simulate --world FILE`: a world of vehicles open loop, as fast as possible, on
//! one thread or one per core, whichever a step's work is worth (`crate::world` steps them;
//! this reads the flags, writes the files and says how it went).

use super::error::CliError;
use super::simulate::{divide_step, SimulateArgs};
use crate::output::TrajectoryWriter;
use crate::world::{file, World};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Steps timed on one thread to choose how many to run on, when `--threads` is not given.
const PROBE_STEPS: u64 = 8;

/// `--set NAME.ACTUATOR=VALUE[@T0:T1]` onto the named vehicle's (or, for `*`, every
/// vehicle's) commands.
fn add_sets(spec: &mut file::WorldSpec, sets: &[String]) -> Result<(), CliError> {
    for text in sets {
        let Some((name, set)) = text.split_once('.') else {
            return Err(CliError::Usage(format!(
                "--set {text}: with --world, NAME.ACTUATOR=VALUE[@T0:T1] (NAME a vehicle of the world, or *)"
            )));
        };
        let mut any = false;
        for c in spec
            .crafts
            .iter_mut()
            .filter(|c| name == "*" || c.name == name)
        {
            c.set.push(set.to_string());
            any = true;
        }
        if !any {
            let names: Vec<&str> = spec
                .crafts
                .iter()
                .take(8)
                .map(|c| c.name.as_str())
                .collect();
            return Err(CliError::Usage(format!(
                "--set {text}: {} has no vehicle named `{name}` (it has {}{})",
                spec.path.display(),
                names.join(", "),
                if spec.crafts.len() > 8 { ", …" } else { "" }
            )));
        }
    }
    Ok(())
}

/// This process's resident memory (MB), from /proc (none elsewhere).
fn resident_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// What `--out DIR` writes: a trajectory per vehicle (its own columns: vehicles differ in
/// actuators) and the contacts.
struct Files {
    dir: PathBuf,
    trajectories: Vec<TrajectoryWriter<BufWriter<File>>>,
    contacts: BufWriter<File>,
    next_row_us: u64,
    row_us: u64,
    events_written: usize,
}

impl Files {
    fn create(dir: &Path, world: &World, row_us: u64) -> Result<Files, CliError> {
        let io = |path: PathBuf| move |source| CliError::Io { path, source };
        std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
        let mut trajectories = Vec::with_capacity(world.crafts.len());
        for c in &world.crafts {
            let path = dir.join(format!("{}.csv", c.name));
            let f = File::create(&path).map_err(io(path.clone()))?;
            trajectories
                .push(TrajectoryWriter::for_run(BufWriter::new(f), &c.sim).map_err(io(path))?);
        }
        let path = dir.join("contacts.csv");
        let mut contacts = BufWriter::new(File::create(&path).map_err(io(path.clone()))?);
        writeln!(contacts, "{}", crate::world::ContactEvent::CSV_HEADER).map_err(io(path))?;
        Ok(Files {
            dir: dir.to_path_buf(),
            trajectories,
            contacts,
            next_row_us: 0,
            row_us,
            events_written: 0,
        })
    }

    /// The rows due by the world's time, and the contact events since the last call.
    fn write(&mut self, world: &World) -> std::io::Result<()> {
        while self.next_row_us <= world.time_us {
            for (w, c) in self.trajectories.iter_mut().zip(&world.crafts) {
                if self.next_row_us == c.sim.time_us {
                    w.write_row(&c.sim)?;
                } else {
                    // Inside the last step (a step cut short at a command's edge).
                    let inside = c.sim.state_at(self.next_row_us).unwrap_or(c.sim.state);
                    w.write_row_at(&c.sim, self.next_row_us, &inside.body)?;
                }
            }
            self.next_row_us += self.row_us;
        }
        for e in &world.events[self.events_written..] {
            writeln!(self.contacts, "{}", e.csv_row())?;
        }
        self.events_written = world.events.len();
        Ok(())
    }

    fn finish(mut self) -> Result<(), CliError> {
        let dir = self.dir.clone();
        let io = |source| CliError::Io {
            path: dir.clone(),
            source,
        };
        for w in &mut self.trajectories {
            w.flush().map_err(io)?;
        }
        self.contacts.flush().map_err(io)
    }
}

pub fn run(args: &SimulateArgs, world_arg: &Path) -> Result<(), CliError> {
    super::simulate::check_times(args)?;
    let path = crate::catalogue::world(world_arg);
    let mut spec = file::read(&path).map_err(|e| match (&e, world_arg.components().count()) {
        (crate::config::ConfigError::Io { .. }, 1) if !world_arg.is_file() => {
            CliError::Usage(format!(
                "`{}` is neither a file nor a world of the catalogue ({})",
                world_arg.display(),
                crate::catalogue::worlds().join(", ")
            ))
        }
        _ => e.into(),
    })?;
    add_sets(&mut spec, &args.set)?;
    let mut sea = match &args.sea.scenario {
        Some(p) => crate::scenario::load(&crate::catalogue::scenario(p))?.sea,
        None => World::sea_of(&spec)?,
    };
    args.sea.apply(&mut sea)?;
    let every_us = ((args.every * 1e6).round() as u64).max(1);
    let dt_us = args.dt.map(|dt| ((dt * 1e6).round() as u64).max(1));
    let mut world = World::from_spec(&spec, &sea, dt_us)?;
    if dt_us.is_none() && (args.out.is_some() || args.record.is_some()) {
        // Rows fall on steps' ends.
        world.set_step(divide_step(world.dt_us, every_us));
    }
    let files_used = {
        let mut f: Vec<&Path> = spec.crafts.iter().map(|c| c.file.as_path()).collect();
        f.sort();
        f.dedup();
        f.len()
    };
    let mut files = match &args.out {
        Some(dir) => Some(Files::create(dir, &world, every_us)?),
        None => None,
    };
    let mut fleet = match &args.record {
        None => None,
        Some(path) => {
            let vehicles: Vec<(String, String)> = spec
                .crafts
                .iter()
                .map(|c| (c.name.clone(), c.file.display().to_string()))
                .collect();
            Some(crate::view::FleetView::open(
                None,
                Some(path),
                &spec.name,
                &vehicles,
            )?)
        }
    };
    let options = crate::view::ViewOptions {
        pose_period_us: every_us,
        scene_period_us: every_us.max(crate::view::ViewOptions::default().scene_period_us),
    };
    let mut views = Vec::new();
    if let Some(f) = fleet.as_mut() {
        for c in &world.crafts {
            views.push(crate::view::FoxgloveView::in_fleet(
                f.seat(&c.name),
                &c.sim,
                options,
            )?);
        }
    }
    for (v, c) in views.iter_mut().zip(&world.crafts) {
        v.publish(&c.sim);
    }
    let end_us = (args.duration * 1e6).round() as u64;
    let rss_before = resident_mb();
    let mut io_error = None;
    let mut said = 0;
    if let Some(f) = files.as_mut() {
        if let Err(e) = f.write(&world) {
            io_error = Some(e);
        }
    }
    let started = Instant::now();
    let mut steps = 0u64;
    let stopped = std::cell::Cell::new(false);
    let mut on_step = |w: &World| {
        steps += 1;
        for e in &w.events[said..] {
            if let Some(f) = fleet.as_mut() {
                f.contact(&e.message());
            }
            eprintln!(
                "contact {:.3} s: {} and {} {}{}",
                e.time_us as f64 * 1e-6,
                e.a,
                e.b,
                if e.started { "meet" } else { "part" },
                if e.started {
                    format!(" ({:.0} mm in, {:.0} N)", e.depth_m * 1e3, e.force_n)
                } else {
                    String::new()
                }
            );
        }
        said = w.events.len();
        if let Some(f) = files.as_mut() {
            if let Err(e) = f.write(w) {
                io_error = Some(e);
                stopped.set(true);
                return false;
            }
        }
        for (v, c) in views.iter_mut().zip(&w.crafts) {
            v.publish(&c.sim);
        }
        stopped.set(w.blown_up().is_some());
        !stopped.get()
    };
    let threads = match args.threads {
        Some(t) => t.max(1),
        None => {
            // Worth more threads only if a step's work pays for their two barriers a step:
            // time a few steps on one (the bits are the same on any number).
            let probe = PROBE_STEPS.min(end_us.div_ceil(world.dt_us.max(1)));
            let t = Instant::now();
            let from = world.time_us;
            world.run_to(from + probe * world.dt_us, 1, &mut on_step);
            let per_step_us = t.elapsed().as_secs_f64() * 1e6 / probe.max(1) as f64;
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            crate::world::threads_worth(per_step_us, cores)
        }
    };
    eprintln!(
        "simulate: world {} ({}): {} vehicles from {} file{}, {}, step {} on {} thread{}",
        world.name,
        path.display(),
        world.crafts.len(),
        files_used,
        if files_used == 1 { "" } else { "s" },
        if sea.is_calm() {
            "calm".to_string()
        } else {
            sea.describe()
        },
        crate::stability::step_text(world.dt_us),
        threads.min(world.crafts.len()),
        if threads.min(world.crafts.len()) == 1 {
            ""
        } else {
            "s"
        }
    );
    if !stopped.get() {
        world.run_to(end_us, threads, &mut on_step);
    }
    let elapsed = started.elapsed().as_secs_f64();
    let rss_after = resident_mb();
    if let Some(source) = io_error {
        return Err(CliError::Io {
            path: args.out.clone().unwrap_or_default(),
            source,
        });
    }
    if let Some(f) = files {
        f.finish()?;
    }
    for v in views {
        v.finish()?;
    }
    if let Some(f) = fleet {
        f.finish()?;
    }
    if let Some((name, b)) = world.blown_up() {
        return Err(CliError::Usage(format!("{name}: {b}")));
    }

    let n = world.crafts.len();
    let vehicle_steps = steps as f64 * n as f64;
    let simulated = world.time_us as f64 * 1e-6;
    let mut out = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(out, "world        {} ({} vehicles)", world.name, n);
    let _ = writeln!(
        out,
        "time         {simulated:.3} s in {steps} steps of {} µs, {} thread{}",
        world.dt_us,
        threads.min(n),
        if threads.min(n) == 1 { "" } else { "s" }
    );
    let _ = writeln!(
        out,
        "speed        {:.0} vehicle-steps/s, {:.2} µs per vehicle-step, {:.1}× real time ({:.2} s wall)",
        vehicle_steps / elapsed.max(1e-9),
        elapsed * 1e6 / vehicle_steps.max(1.0),
        simulated / elapsed.max(1e-9),
        elapsed
    );
    if let (Some(a), Some(b)) = (rss_before, rss_after) {
        let _ = writeln!(
            out,
            "memory       {a:.1} MB resident before the run, {b:.1} MB after"
        );
    }
    let started_contacts = world.events.iter().filter(|e| e.started).count();
    let _ = writeln!(
        out,
        "contacts     {} met, {} parted, {} touching at the end",
        started_contacts,
        world.events.len() - started_contacts,
        world.touching().len()
    );
    for c in world.crafts.iter().take(12) {
        let k = c.sim.kinematics();
        let _ = writeln!(
            out,
            "vehicle      {:<12} x {:9.3}  y {:9.3}  z {:7.3} m  yaw {:7.2}°  {:.3} m/s",
            c.name,
            k.position_ned.x,
            k.position_ned.y,
            k.position_ned.z,
            k.euler.yaw.to_degrees(),
            k.velocity_ned.norm()
        );
    }
    if n > 12 {
        let _ = writeln!(out, "vehicle      … and {} more", n - 12);
    }
    let _ = writeln!(
        out,
        "digest       {:016x} (every vehicle's final state, bit for bit)",
        world.digest()
    );
    super::error::print_out(&out)
}
