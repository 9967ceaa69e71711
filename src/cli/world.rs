//! `run --world FILE` and `launch --world FILE`: every vehicle of a world served on its own
//! link, on a thread of its own, as `run VEHICLE` would serve it alone — the same command line,
//! made here — with its simulation seated in one shared world (`crate::world::shared`: one
//! clock, contacts). The world's scenario is every vehicle's sea (so one field: waves are a
//! function of place and time, the gusts and current on the world's tick). Vehicles without a
//! link follow the clock on a thread of their own. This thread draws the world's status line
//! and writes its contacts.

use super::error::CliError;
use super::run::RunArgs;
use crate::world::file::{self, LinkChoice, WorldSpec};
use crate::world::shared::{Entrant, Seat, SharedWorld, Skew};
use crate::world::ContactEvent;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The ground-station view's system id of the world's first vehicle; the others count up.
pub const FIRST_SYSTEM_ID: u8 = 250;

/// How far an open-loop vehicle steps at a time (µs): it leads the slowest by at most this.
const FOLLOWER_FRAME_US: u64 = 10_000;

/// A world file read, and the shared world its vehicles will sit in.
pub(crate) struct WorldPlan {
    pub spec: WorldSpec,
    pub world: Arc<SharedWorld>,
    pub home: crate::math::geodesy::GeoPoint,
}

/// A world argument read: a file, or a catalogue name.
pub(crate) fn read_world(arg: &Path) -> Result<WorldSpec, CliError> {
    let path = crate::catalogue::world(arg);
    file::read(&path).map_err(|e| match &e {
        crate::config::ConfigError::Io { .. }
            if arg.components().count() == 1 && !arg.is_file() =>
        {
            CliError::Usage(format!(
                "`{}` is neither a file nor a world of the catalogue ({})",
                arg.display(),
                crate::catalogue::worlds().join(", ")
            ))
        }
        _ => e.into(),
    })
}

impl WorldPlan {
    /// Reads the world and loads each vehicle's file (for its hull, mass and home).
    /// `dt_s`: the shortest physics step of the run, which the contacts must resolve.
    pub fn new(arg: &Path, dt_s: f64) -> Result<WorldPlan, CliError> {
        let spec = read_world(arg)?;
        let mut vehicles = Vec::with_capacity(spec.crafts.len());
        for c in &spec.crafts {
            let v = super::load::load_vehicle(&c.file)?;
            if c.acoustic_topside.is_some() && v.sensors.acoustic.is_none() {
                return Err(CliError::Usage(format!(
                    "{}: {}: acoustic_topside, but {} has no [sensors.acoustic]",
                    spec.path.display(),
                    c.name,
                    c.file.display()
                )));
            }
            vehicles.push(v);
        }
        let mut placed = vehicles.clone();
        for (v, c) in placed.iter_mut().zip(&spec.crafts) {
            if let Some(s) = &c.start {
                v.place(s).map_err(|e| {
                    CliError::Usage(format!("{}: {}: {e}", spec.path.display(), c.name))
                })?;
            }
        }
        let named: Vec<(&str, &crate::Vehicle)> = spec
            .crafts
            .iter()
            .zip(&placed)
            .map(|(c, v)| (c.name.as_str(), v))
            .collect();
        crate::world::check_starts_apart(&spec.path, &named)
            .map_err(|e| CliError::Usage(e.to_string()))?;
        let entrants = spec
            .crafts
            .iter()
            .zip(&vehicles)
            .map(|(c, v)| Entrant {
                name: c.name.clone(),
                half: crate::hull::Hull::of(v).size / 2.0,
                mass: crate::world::contact_mass(v),
                follower: c.link == LinkChoice::None,
            })
            .collect();
        let home = vehicles[0].home;
        Ok(WorldPlan {
            world: SharedWorld::new(entrants, dt_s),
            home,
            spec,
        })
    }

    /// The vehicles with an autopilot's link, by index.
    pub fn linked(&self) -> Vec<usize> {
        (0..self.spec.crafts.len())
            .filter(|&i| self.spec.crafts[i].link != LinkChoice::None)
            .collect()
    }

    pub fn seat(&self, i: usize, view: Option<&mut crate::view::FleetView>) -> Seat {
        Seat {
            view: view.map(|v| v.seat(&self.spec.crafts[i].name)),
            name: self.spec.crafts[i].name.clone(),
            place: self.world.place(i),
            seafloor_depth_m: self.spec.seafloor_depth_m,
            home: self.home,
            acoustic_topside: self.spec.crafts[i]
                .acoustic_topside
                .as_ref()
                .map(|(on, t)| crate::sensors::MovingTopside {
                    vehicle: self.spec.crafts[*on].name.clone(),
                    lever_arm_m: t.lever_arm_m.into(),
                    gnss_noise_m: t.gnss_noise_m,
                    gnss_correlation_s: t.gnss_correlation_s,
                    heading_noise_deg: t.heading_noise_deg,
                    attitude_noise_deg: t.attitude_noise_deg,
                    motion_lag_s: t.motion_lag_s,
                    bearing_noise_deg: t.bearing_noise_deg,
                    source: self.world.topside(*on),
                }),
        }
    }

    /// Vehicle `i`'s `run` command line: its file, link and instance, start, the world's
    /// sea, its ground-station system id, then `common` (flags for every vehicle).
    pub fn run_line(&self, i: usize, common: &[String]) -> Vec<String> {
        let c = &self.spec.crafts[i];
        let mut line = vec!["run".to_string(), c.file.display().to_string()];
        match &c.link {
            LinkChoice::ArduPilot { instance } => {
                line.extend(["--instance".into(), instance.to_string()]);
                if c.dvl {
                    line.extend([
                        "--ardupilot-mavlink".into(),
                        format!(
                            "tcp:127.0.0.1:{}",
                            crate::launch::autopilot::Ports {
                                instance: *instance
                            }
                            .ardupilot_serial(2)
                        ),
                    ]);
                }
            }
            LinkChoice::Px4 { instance } => line.extend([
                "--instance".into(),
                instance.to_string(),
                "--link".into(),
                format!(
                    "mavlink:tcpin:127.0.0.1:{}",
                    crate::launch::autopilot::Ports {
                        instance: *instance
                    }
                    .px4_simulator()
                ),
            ]),
            LinkChoice::Mavlink(link) => line.extend(["--link".into(), link.clone()]),
            LinkChoice::None => {}
        }
        if let Some(s) = &c.start {
            line.push(format!("--start={s}"));
        }
        if let Some(s) = &self.spec.scenario {
            line.extend(["--scenario".into(), s.display().to_string()]);
        }
        line.extend([
            "--gcs-sysid".into(),
            (FIRST_SYSTEM_ID as usize + i).min(255).to_string(),
        ]);
        line.extend(common.iter().cloned());
        line
    }

    /// The open-loop vehicles, stepped on a thread of their own as the clock allows, until
    /// `stop`; each one's truth log in `out` (NAME.csv) if given.
    pub fn spawn_followers(
        &self,
        sea: &super::load::SeaArgs,
        dt_s: f64,
        out: Option<&Path>,
        mut view: Option<&mut crate::view::FleetView>,
        stop: Arc<AtomicBool>,
    ) -> Result<Option<std::thread::JoinHandle<Result<(), CliError>>>, CliError> {
        let mut followers = Vec::new();
        for (i, c) in self.spec.crafts.iter().enumerate() {
            if c.link != LinkChoice::None {
                continue;
            }
            let start = c.start.as_ref().map(ToString::to_string);
            let mut sea_args = sea.clone();
            if sea_args.scenario.is_none() {
                sea_args.scenario = self.spec.scenario.clone();
            }
            let (mut vehicle, sea, _) =
                super::load::load_placed(&c.file, start.as_deref(), None, &sea_args)?;
            vehicle.environment.current_ned = nalgebra::Vector3::zeros();
            if let Some(d) = self.spec.seafloor_depth_m {
                vehicle.environment.seafloor_depth = d;
            }
            vehicle.home = self.home;
            let names: Vec<&str> = vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
            let windows = c
                .set
                .iter()
                .map(|s| crate::commands::parse_set(s, &names))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| {
                    CliError::Usage(format!("{}: {}: set {e}", self.spec.path.display(), c.name))
                })?;
            let mut sim =
                crate::sim::Simulation::new(vehicle, ((dt_s * 1e6).round() as u64).max(1));
            sim.set_sea(sea);
            sim.join(self.world.place(i));
            let view = match view.as_deref_mut() {
                Some(v) => Some(
                    crate::view::FoxgloveView::in_fleet(v.seat(&c.name), &sim, Default::default())
                        .map_err(CliError::from)?,
                ),
                None => None,
            };
            let log = match out {
                None => None,
                Some(dir) => {
                    let path = dir.join(format!("{}.csv", c.name));
                    let io = |source| CliError::Io {
                        path: path.clone(),
                        source,
                    };
                    let f = std::fs::File::create(&path).map_err(io)?;
                    Some((
                        crate::output::TrajectoryWriter::for_run(std::io::BufWriter::new(f), &sim)
                            .map_err(io)?,
                        path,
                    ))
                }
            };
            followers.push((sim, windows, log, view));
        }
        if followers.is_empty() {
            return Ok(None);
        }
        Ok(Some(std::thread::spawn(move || {
            let mut commands = [0.0; crate::actuators::MAX_ACTUATORS];
            while !stop.load(Ordering::Relaxed) {
                for (sim, windows, log, view) in &mut followers {
                    let n = sim.vehicle.actuators.len();
                    crate::commands::commands_at(
                        windows,
                        n,
                        sim.time_us as f64 / 1e6,
                        &mut commands,
                    );
                    for (k, c) in commands.iter().enumerate().take(n) {
                        sim.set_command(k, *c);
                    }
                    if let Some((w, path)) = log.as_mut() {
                        w.write_row(sim).map_err(|source| CliError::Io {
                            path: path.clone(),
                            source,
                        })?;
                    }
                    // Waits here while the others are behind, or while no autopilot is live.
                    sim.advance(FOLLOWER_FRAME_US);
                    if let Some(v) = view.as_mut() {
                        v.publish(sim);
                    }
                }
            }
            for (_, _, log, _) in &mut followers {
                if let Some((w, path)) = log.as_mut() {
                    w.flush().map_err(|source| CliError::Io {
                        path: path.clone(),
                        source,
                    })?;
                }
            }
            Ok(())
        })))
    }
}

/// The world's own line on stderr: every vehicle's time, who is frozen, the clock's lead,
/// the contacts; event lines for contacts and for vehicles that freeze or come back.
pub(crate) struct WorldStatus {
    quiet: bool,
    tty: bool,
    interval: Duration,
    last: Instant,
    events_told: usize,
    live: Vec<bool>,
    joined: Vec<bool>,
    awaited: Vec<bool>,
    contacts: Option<(std::io::BufWriter<std::fs::File>, PathBuf)>,
}

impl WorldStatus {
    pub fn new(quiet: bool, contacts: Option<&Path>) -> Result<WorldStatus, CliError> {
        let tty = std::io::stderr().is_terminal();
        let contacts = match contacts {
            None => None,
            Some(path) => {
                let io = |source| CliError::Io {
                    path: path.to_path_buf(),
                    source,
                };
                let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
                writeln!(f, "{}", crate::world::ContactEvent::CSV_HEADER).map_err(io)?;
                Some((f, path.to_path_buf()))
            }
        };
        Ok(WorldStatus {
            quiet,
            tty,
            interval: if tty {
                Duration::from_millis(250)
            } else {
                Duration::from_secs(10)
            },
            last: Instant::now(),
            events_told: 0,
            live: Vec::new(),
            joined: Vec::new(),
            awaited: Vec::new(),
            contacts,
        })
    }

    fn line(&self, text: &str) {
        if self.quiet {
            return;
        }
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[K");
        }
        let _ = writeln!(err, "{text}");
    }

    /// Event lines for what happened since the last call, and the status line when due.
    pub fn tick(
        &mut self,
        world: &SharedWorld,
        mut view: Option<&mut crate::view::FleetView>,
    ) -> Result<(), CliError> {
        for e in world.events_since(self.events_told) {
            self.events_told += 1;
            self.line(&contact_text(&e));
            if let Some(v) = view.as_deref_mut() {
                v.contact(&e.message());
            }
            if let Some((f, path)) = self.contacts.as_mut() {
                writeln!(f, "{}", e.csv_row()).map_err(|source| CliError::Io {
                    path: path.clone(),
                    source,
                })?;
            }
        }
        let members = world.status();
        if self.live.len() != members.len() {
            self.live = vec![false; members.len()];
            self.joined = vec![false; members.len()];
            self.awaited = vec![false; members.len()];
        }
        for (k, m) in members.iter().enumerate() {
            if m.awaited != self.awaited[k] {
                self.awaited[k] = m.awaited;
                if m.awaited {
                    self.line(&format!(
                        "{}: the world's clock waits at t = 0 for its autopilot's first frame (up to {} s)",
                        m.name,
                        crate::world::shared::START_WAIT.as_secs()
                    ));
                } else if !m.joined {
                    self.line(&format!(
                        "{}: no autopilot within {} s: the world goes on without it (if it comes, the others wait while it catches up)",
                        m.name,
                        crate::world::shared::START_WAIT.as_secs()
                    ));
                }
            }
            if m.joined && !self.joined[k] {
                self.joined[k] = true;
                self.live[k] = m.live;
                self.line(&format!(
                    "{}: on the world's clock from t = {:.3} s",
                    m.name,
                    m.time_us as f64 * 1e-6
                ));
                continue;
            }
            if m.joined && m.live != self.live[k] {
                self.live[k] = m.live;
                if m.live {
                    self.line(&format!(
                        "{}: stepping again at t = {:.3} s",
                        m.name,
                        m.time_us as f64 * 1e-6
                    ));
                } else {
                    self.line(&format!(
                        "{}: nothing from its autopilot for {} s: frozen at t = {:.3} s, holding no one back",
                        m.name,
                        crate::world::shared::SILENT_AFTER.as_secs(),
                        m.time_us as f64 * 1e-6
                    ));
                }
            }
        }
        if self.quiet || self.last.elapsed() < self.interval {
            return Ok(());
        }
        self.last = Instant::now();
        let skew = world.skew();
        let mut text = String::new();
        for m in &members {
            let state = if !m.joined {
                " (waiting)"
            } else if !m.live {
                " (frozen)"
            } else {
                ""
            };
            text.push_str(&format!(
                "{} {:.3} s{state}  ",
                m.name,
                m.time_us as f64 * 1e-6
            ));
        }
        text.push_str(&format!(
            "lead ≤ {:.1} ms  contacts {}",
            skew.max_lead_us as f64 * 1e-3,
            self.events_told
        ));
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[K{text}");
        } else {
            let _ = writeln!(err, "{text}");
        }
        let _ = err.flush();
        Ok(())
    }

    /// The closing lines: the clock's record and the contacts.
    pub fn finish(
        mut self,
        world: &SharedWorld,
        view: Option<&mut crate::view::FleetView>,
    ) -> Result<(), CliError> {
        self.tick(world, view)?;
        let skew = world.skew();
        self.line(&skew_text(&skew));
        if let Some((mut f, path)) = self.contacts.take() {
            f.flush().map_err(|source| CliError::Io { path, source })?;
        }
        Ok(())
    }
}

pub(crate) fn contact_text(e: &ContactEvent) -> String {
    if e.started {
        format!(
            "contact at t = {:.3} s: {} and {} meet ({:.0} mm in, {:.0} N)",
            e.time_us as f64 * 1e-6,
            e.a,
            e.b,
            e.depth_m * 1e3,
            e.force_n
        )
    } else {
        format!(
            "contact at t = {:.3} s: {} and {} part",
            e.time_us as f64 * 1e-6,
            e.a,
            e.b
        )
    }
}

pub(crate) fn skew_text(s: &Skew) -> String {
    format!(
        "world clock: the largest lead of one vehicle over the slowest was {:.3} ms ({} than its own frame) over {} steps taken together",
        s.max_lead_us as f64 * 1e-3,
        if s.max_over_frame_us <= 0 {
            format!("{:.3} ms less", -s.max_over_frame_us as f64 * 1e-3)
        } else {
            format!("{:.3} ms MORE", s.max_over_frame_us as f64 * 1e-3)
        },
        s.steps_together
    )
}

/// The flags both `run --world` and `launch --world` hand every vehicle: the sea, the
/// ground-station views, the noise, the signing key.
fn every_vehicle_flags(
    sea: &super::load::SeaArgs,
    gcs: &[String],
    no_noise: bool,
    signing_key: Option<&Path>,
    signing_passphrase_file: Option<&Path>,
) -> Vec<String> {
    let mut f = Vec::new();
    if let Some(w) = &sea.waves {
        f.push(format!("--waves={w}"));
    }
    if let Some(w) = &sea.wind {
        f.push(format!("--wind={w}"));
    }
    for g in gcs {
        f.push(format!("--gcs={g}"));
    }
    if no_noise {
        f.push("--no-noise".into());
    }
    if let Some(k) = signing_key {
        f.push(format!("--signing-key={}", k.display()));
    }
    if let Some(k) = signing_passphrase_file {
        f.push(format!("--signing-passphrase-file={}", k.display()));
    }
    f
}

/// The flags of `run --world` that every vehicle's run gets.
fn common_run_flags(args: &RunArgs) -> Vec<String> {
    let mut f = vec![
        format!("--dt={}", args.dt),
        format!("--seed={}", args.seed),
        format!("--autopilot-timeout={}", args.autopilot_timeout),
        format!("--lockstep-timeout-ms={}", args.lockstep_timeout_ms),
        format!("--log-every={}", args.log_every),
        format!("--bind={}", args.bind),
    ];
    if let Some(s) = args.speedup {
        f.push(format!("--speedup={s}"));
    }
    if args.quiet {
        f.push("--quiet".into());
    }
    f.extend(every_vehicle_flags(
        &args.sea,
        &args.gcs,
        args.no_noise,
        args.signing_key.as_deref(),
        args.signing_passphrase_file.as_deref(),
    ));
    f
}

/// `run --world FILE`.
pub fn run(args: RunArgs) -> Result<(), CliError> {
    let arg = args.world_file.clone().expect("called with --world");
    if !args.fault.is_empty() {
        return Err(CliError::Usage(
            "--fault with --world: put the faults in the world's scenario".into(),
        ));
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let registered = signal_hook::flag::register_conditional_shutdown(sig, 1, stop.clone())
            .and_then(|_| signal_hook::flag::register(sig, stop.clone()));
        if let Err(source) = registered {
            return Err(CliError::Io {
                path: "signal handler".into(),
                source,
            });
        }
    }
    let plan = WorldPlan::new(&arg, args.dt)?;
    let linked = plan.linked();
    if linked.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no vehicle has a link (ardupilot:N, px4:N, mavlink:…): an open-loop world is `simulate --world`",
            plan.spec.path.display()
        )));
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).map_err(|source| CliError::Io {
            path: dir.clone(),
            source,
        })?;
    }
    let common = common_run_flags(&args);
    let mut view = fleet_view(&plan, args.foxglove, args.record.as_deref(), args.instance)?;
    // Every link is open before any is served: a port taken is refused before anything runs.
    let mut servers = Vec::new();
    for &i in &linked {
        let mut line = plan.run_line(i, &common);
        if let Some(dir) = &args.out {
            let name = &plan.spec.crafts[i].name;
            line.push(format!(
                "--log={}",
                dir.join(format!("{name}.csv")).display()
            ));
            line.push(format!(
                "--tlog={}",
                dir.join(format!("{name}.tlog")).display()
            ));
        }
        let mut run_args = RunArgs::parse_line(&line).map_err(|e| {
            CliError::Usage(format!(
                "{}: {}: {e}",
                plan.spec.path.display(),
                plan.spec.crafts[i].name
            ))
        })?;
        run_args.world = Some(plan.seat(i, view.as_mut()));
        servers.push((
            plan.spec.crafts[i].name.clone(),
            super::run::open(&run_args)?,
        ));
    }
    eprintln!(
        "marine-sitl: world {} — {} vehicles, {} on autopilot links:",
        plan.spec.name,
        plan.spec.crafts.len(),
        servers.len()
    );
    for (name, s) in &servers {
        eprintln!("  {name}: {}", s.describe());
    }
    let followers = plan.spawn_followers(
        &args.sea,
        args.dt,
        args.out.as_deref(),
        view.as_mut(),
        stop.clone(),
    )?;
    let mut threads = Vec::new();
    for (name, server) in servers {
        let stop = stop.clone();
        threads.push((name, std::thread::spawn(move || server.serve(&stop))));
    }
    if let Some(limit) = args.exit_after {
        let flag = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(limit.max(0.0)));
            flag.store(true, Ordering::Relaxed);
        });
    }
    let mut status = WorldStatus::new(
        args.quiet,
        args.out.as_ref().map(|d| d.join("contacts.csv")).as_deref(),
    )?;
    let mut result = Ok(());
    while !stop.load(Ordering::Relaxed) {
        status.tick(&plan.world, view.as_mut())?;
        if let Some((name, _)) = threads.iter().find(|(_, t)| t.is_finished()) {
            result = Err(CliError::Launch(format!("{name}'s link stopped serving")));
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    stop.store(true, Ordering::Relaxed);
    if let Some(e) = stop_and_join(&plan.world, threads, followers) {
        if result.is_ok() {
            result = Err(e);
        }
    }
    status.finish(&plan.world, view.as_mut())?;
    if let Some(v) = view {
        v.finish()?;
    }
    result
}

/// The fleet's Foxglove scene, if it is to be shown (`--foxglove`, on 8765 + 10·instance by
/// default) or recorded.
fn fleet_view(
    plan: &WorldPlan,
    live: Option<Option<std::net::SocketAddr>>,
    record: Option<&Path>,
    instance: u16,
) -> Result<Option<crate::view::FleetView>, CliError> {
    if live.is_none() && record.is_none() {
        return Ok(None);
    }
    let live = live.map(|a| {
        a.unwrap_or_else(|| {
            std::net::SocketAddr::from(([127, 0, 0, 1], super::run::FOXGLOVE_PORT + 10 * instance))
        })
    });
    let vehicles: Vec<(String, String)> = plan
        .spec
        .crafts
        .iter()
        .map(|c| (c.name.clone(), c.file.display().to_string()))
        .collect();
    let view = crate::view::FleetView::open(live, record, &plan.spec.name, &vehicles)?;
    if let Some(a) = view.live_addr() {
        eprintln!("Foxglove: ws://{a} (Open connection → Foxglove WebSocket): every vehicle of the world in one scene");
    }
    Ok(Some(view))
}

/// The flags of `launch --world` that every vehicle's launch gets.
fn common_launch_flags(args: &super::launch::LaunchArgs) -> Vec<String> {
    let mut f = vec![
        format!("--speedup={}", args.speedup),
        format!("--seed={}", args.seed),
    ];
    if let Some(t) = args.ready_timeout {
        f.push(format!("--ready-timeout={t}"));
    }
    if let Some(d) = &args.ardupilot {
        f.push(format!("--ardupilot={}", d.display()));
    }
    if let Some(d) = &args.px4 {
        f.push(format!("--px4={}", d.display()));
    }
    for a in &args.autopilot_args {
        f.push(format!("--autopilot-arg={a}"));
    }
    for p in &args.params {
        f.push(format!("--param={p}"));
    }
    if let Some(g) = &args.gcs_out {
        f.push(format!("--gcs-out={g}"));
    }
    f.extend(every_vehicle_flags(
        &args.sea,
        &args.gcs,
        args.no_noise,
        args.signing_key.as_deref(),
        args.signing_passphrase_file.as_deref(),
    ));
    f
}

/// `launch --world FILE`: each linked vehicle's launch on a thread of its own (its autopilot,
/// its simulator's link, its run sub-directory), the open-loop ones following the clock, the
/// world's status line and contacts here; everything stops together.
pub fn launch(args: super::launch::LaunchArgs) -> Result<(), CliError> {
    use super::launch::{launch_with, LaunchArgs, LaunchSeat, Signals};
    // First, so that no way out leaves an autopilot behind.
    let signals = Signals::register()?;
    let arg = args.world_file.clone().expect("called with --world");
    if !(args.speedup.is_finite() && args.speedup > 0.0) {
        return Err(CliError::Usage(format!(
            "--speedup {}: must be positive",
            args.speedup
        )));
    }
    // The simulator's step on every link (`run`'s default).
    let plan = WorldPlan::new(&arg, 0.001)?;
    let linked = plan.linked();
    if linked.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no vehicle has a link (ardupilot:N, px4:N): nothing to launch; an open-loop world is `simulate --world`",
            plan.spec.path.display()
        )));
    }
    let started_at = std::time::SystemTime::now();
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| crate::launch::run_record::default_run_dir(&plan.spec.name, started_at));
    std::fs::create_dir_all(&run_dir).map_err(|source| CliError::Io {
        path: run_dir.clone(),
        source,
    })?;
    let run_dir = run_dir.canonicalize().map_err(|source| CliError::Io {
        path: run_dir.clone(),
        source,
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    let reason = Arc::new(std::sync::Mutex::new(String::new()));
    let common = common_launch_flags(&args);
    let record = args
        .record
        .as_ref()
        .map(|r| r.clone().unwrap_or_else(|| run_dir.join("world.mcap")));
    let mut view = fleet_view(&plan, args.foxglove, record.as_deref(), 0)?;
    let mut sessions = Vec::new();
    for &i in &linked {
        let c = &plan.spec.crafts[i];
        let mut line = vec!["launch".to_string(), c.file.display().to_string()];
        match &c.link {
            LinkChoice::ArduPilot { instance } => {
                line.extend([
                    "--autopilot=ardupilot".into(),
                    format!("--instance={instance}"),
                ]);
                // Each its own MAVLink system, so that a ground station tells them apart.
                line.push(format!("--param=SYSID_THISMAV={}", i + 1));
            }
            LinkChoice::Px4 { instance } => {
                // PX4 -i N is MAVLink system N + 1 by itself.
                line.extend(["--autopilot=px4".into(), format!("--instance={instance}")]);
            }
            LinkChoice::Mavlink(link) => {
                line.extend(["--autopilot=none".into(), format!("--link={link}")]);
            }
            LinkChoice::None => unreachable!("linked vehicles only"),
        }
        if let Some(s) = &c.start {
            line.push(format!("--start={s}"));
        }
        if let Some(s) = &plan.spec.scenario {
            line.push(format!("--scenario={}", s.display()));
        }
        if c.dvl {
            line.push("--dvl".into());
        }
        for p in &c.params {
            line.push(format!("--param={p}"));
        }
        line.push(format!("--run-dir={}", run_dir.join(&c.name).display()));
        if args.quiet {
            line.push("--quiet".into());
        }
        line.extend(common.iter().cloned());
        let mut one = <LaunchArgs as clap::FromArgMatches>::from_arg_matches(
            &<LaunchArgs as clap::Args>::augment_args(clap::Command::new("launch"))
                .no_binary_name(false)
                .try_get_matches_from(&line)
                .map_err(|e| {
                    CliError::Usage(format!("{}: {}: {e}", plan.spec.path.display(), c.name))
                })?,
        )
        .map_err(|e| CliError::Usage(format!("{}: {}: {e}", plan.spec.path.display(), c.name)))?;
        one.world = Some(LaunchSeat {
            seat: plan.seat(i, view.as_mut()),
            system_id: (FIRST_SYSTEM_ID as usize + i).min(255) as u8,
            stop: stop.clone(),
            reason: reason.clone(),
        });
        sessions.push((c.name.clone(), one));
    }
    eprintln!(
        "marine-sitl launch: world {} — {} vehicles, {} autopilots, in {}",
        plan.spec.name,
        plan.spec.crafts.len(),
        sessions.len(),
        run_dir.display()
    );
    let followers = plan.spawn_followers(
        &args.sea,
        0.001,
        Some(&run_dir),
        view.as_mut(),
        stop.clone(),
    )?;
    let mut threads = Vec::new();
    for (name, one) in sessions {
        let signals = signals.clone();
        threads.push((name, std::thread::spawn(move || launch_with(one, signals))));
    }
    let started = Instant::now();
    let mut status = WorldStatus::new(args.quiet, Some(&run_dir.join("contacts.csv")))?;
    let mut failed: Option<CliError> = None;
    loop {
        status.tick(&plan.world, view.as_mut())?;
        if let Some(sig) = signals.received() {
            set_reason(&reason, sig);
            break;
        }
        if let Some(limit) = args.exit_after {
            if started.elapsed().as_secs_f64() >= limit {
                set_reason(&reason, &format!("--exit-after {limit}"));
                break;
            }
        }
        if let Some(k) = threads.iter().position(|(_, t)| t.is_finished()) {
            let (name, t) = threads.remove(k);
            let r = t
                .join()
                .unwrap_or_else(|_| Err(CliError::Launch(format!("{name}'s launch panicked"))));
            let why = match &r {
                Ok(()) => format!("{name} stopped"),
                Err(e) => format!("{name}: {e}"),
            };
            set_reason(&reason, &why);
            if let Err(e) = r {
                failed = Some(CliError::Launch(format!("{name}: {e}")));
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    stop.store(true, Ordering::Relaxed);
    if let Some(e) = stop_and_join(&plan.world, threads, followers) {
        failed.get_or_insert(e);
    }
    let skew = plan.world.skew();
    status.finish(&plan.world, view.as_mut())?;
    if let Some(v) = view {
        v.finish()?;
    }
    let record = serde_json::json!({
        "world": plan.spec.name,
        "file": plan.spec.path.display().to_string(),
        "file_sha256": crate::catalogue::read(&plan.spec.path)
            .map(|t| crate::launch::run_record::sha256_hex(&t))
            .unwrap_or_default(),
        "started": crate::launch::run_record::iso8601(started_at),
        "ended": crate::launch::run_record::iso8601(std::time::SystemTime::now()),
        "exit_reason": reason.lock().map(|r| r.clone()).unwrap_or_default(),
        "vehicles": plan.spec.crafts.iter().map(|c| serde_json::json!({
            "name": c.name,
            "file": c.file.display().to_string(),
            "link": format!("{:?}", c.link),
            "directory": if c.link == LinkChoice::None { format!("{}.csv", c.name) } else { format!("{}/", c.name) },
        })).collect::<Vec<_>>(),
        "clock": {
            "max_lead_ms": skew.max_lead_us as f64 * 1e-3,
            "max_lead_over_own_frame_ms": skew.max_over_frame_us as f64 * 1e-3,
            "steps_together": skew.steps_together,
        },
        "contacts": "contacts.csv",
    });
    let path = run_dir.join("world.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&record).unwrap_or_default() + "\n",
    )
    .map_err(|source| CliError::Io { path, source })?;
    eprintln!(
        "marine-sitl launch: the world's run is in {}",
        run_dir.display()
    );
    match failed {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Ends a world's run, once its stop flag is set: no one waits at the clock any more, every
/// vehicle's thread and the open-loop followers' are joined; the first error among them.
fn stop_and_join(
    world: &SharedWorld,
    threads: Vec<(String, std::thread::JoinHandle<Result<(), CliError>>)>,
    followers: Option<std::thread::JoinHandle<Result<(), CliError>>>,
) -> Option<CliError> {
    world.stop();
    let mut first = None;
    for (name, t) in threads {
        let r = t
            .join()
            .unwrap_or_else(|_| Err(CliError::Launch(format!("{name}'s thread panicked"))));
        if let Err(e) = r {
            first.get_or_insert(CliError::Launch(format!("{name}: {e}")));
        }
    }
    if let Some(f) = followers {
        let r = f.join().unwrap_or_else(|_| {
            Err(CliError::Launch(
                "the open-loop vehicles' thread panicked".into(),
            ))
        });
        if let Err(e) = r {
            first.get_or_insert(e);
        }
    }
    first
}

fn set_reason(reason: &std::sync::Mutex<String>, why: &str) {
    if let Ok(mut r) = reason.lock() {
        if r.is_empty() {
            *r = why.to_string();
        }
    }
}
