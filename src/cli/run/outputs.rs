//! What every link's loop reports to (the status line, the truth log, the ground-station
//! view, the telemetry log, Foxglove), and the simulation they all start from.

use super::args::{RunArgs, FOXGLOVE_PORT};
use super::listening::{self, Listening, FOXGLOVE_EXPOSES, GCS_EXPOSES};
use super::signing::{signed_text, EndpointKeys};
use super::status::{tell_refused_total, StatusLine};
use super::telemetry::{GroundStations, TlogFile};
use crate::cli::error::CliError;
use crate::cli::load::{fault_plan, load_placed};
use crate::output::TrajectoryWriter;
use crate::sim::Simulation;
use crate::view::FoxgloveView;
use std::fs::File;
use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What every link's loop reports to: the status line and the truth log.
pub(super) struct RunOutputs {
    log: Option<(TrajectoryWriter<BufWriter<File>>, PathBuf)>,
    log_every_us: u64,
    next_log_us: u64,
    last_flush: Instant,
    pub status: StatusLine,
    gcs: Option<GroundStations>,
    pub tlog: Option<TlogFile>,
    /// `--foxglove` and `--record`: the run, live and recorded.
    pub foxglove: Option<FoxgloveView>,
    blow_up_told: bool,
    /// Every endpoint's MAVLink signing key (none: unsigned).
    pub signing: EndpointKeys,
    /// The sockets bound so far, told once by [`RunOutputs::announce_listening`].
    pub listening: Vec<Listening>,
}

impl RunOutputs {
    fn new(args: &RunArgs, sim: &Simulation, signing: EndpointKeys) -> Result<Self, CliError> {
        let log = match &args.log {
            None => None,
            Some(path) => {
                let io = |source| CliError::Io {
                    path: path.clone(),
                    source,
                };
                let file = File::create(path).map_err(io)?;
                let mut w = TrajectoryWriter::for_run(BufWriter::new(file), sim).map_err(io)?;
                w.flush().map_err(io)?;
                Some((w, path.clone()))
            }
        };
        if args.gcs_sysid == 0 {
            return Err(CliError::Usage(
                "--gcs-sysid 0: ground stations ignore system 0; give 1–255".into(),
            ));
        }
        let gcs = if args.gcs.is_empty() {
            None
        } else {
            Some(GroundStations::open(
                &args.gcs,
                args.gcs_sysid,
                sim,
                signing.gcs.as_ref().map(|k| k.signing.clone()),
            )?)
        };
        let tlog = args.tlog.as_deref().map(TlogFile::create).transpose()?;
        // Without HOST:PORT, each instance its own port, as the autopilot links do.
        let live = args.foxglove.map(|addr| {
            addr.unwrap_or_else(|| {
                SocketAddr::from(([127, 0, 0, 1], FOXGLOVE_PORT + 10 * args.instance))
            })
        });
        let foxglove = match (
            args.world.as_ref().and_then(|w| w.view.clone()),
            live,
            &args.record,
        ) {
            // In a world that is shown: the fleet's scene, under the vehicle's name.
            (Some(seat), _, _) => Some(FoxgloveView::in_fleet(seat, sim, Default::default())?),
            (None, None, None) => None,
            (None, live, record) => Some(FoxgloveView::open(live, record.as_deref(), sim)?),
        };
        let mut listening = Vec::new();
        if let Some(addr) = foxglove.as_ref().and_then(FoxgloveView::live_addr) {
            listening.push(Listening {
                kind: "tcp",
                addr,
                what: "Foxglove, no authentication".into(),
                exposes: FOXGLOVE_EXPOSES,
                signed: "not signed: Foxglove's protocol has no signing".into(),
            });
        }
        for (kind, addr) in gcs.iter().flat_map(GroundStations::local_sockets) {
            listening.push(Listening {
                kind,
                addr,
                what: "ground-station view".into(),
                exposes: GCS_EXPOSES,
                signed: signed_text(&signing.gcs),
            });
        }
        let mut status = StatusLine::new(args.quiet);
        if let Some(seat) = &args.world {
            status.in_world(&seat.name);
        }
        if let Some(addr) = foxglove.as_ref().and_then(FoxgloveView::live_addr) {
            status.event(&format!(
                "Foxglove: ws://{addr} (Open connection → Foxglove WebSocket)"
            ));
        }
        if let Some(g) = &gcs {
            status.event(&g.describe());
        }
        Ok(Self {
            log,
            log_every_us: (args.log_every.max(1e-6) * 1e6).round() as u64,
            next_log_us: 0,
            last_flush: Instant::now(),
            status,
            gcs,
            tlog,
            foxglove,
            blow_up_told: false,
            signing,
            listening,
        })
    }

    /// ` gcs refused: …` when the signed ground-station view refused frames.
    pub fn gcs_refused(&self) -> String {
        match self.gcs.as_ref().map(GroundStations::refused_counter) {
            Some(text) if !text.is_empty() => format!(" gcs{text}"),
            _ => String::new(),
        }
    }

    /// The listening line, once the link's own socket is in [`RunOutputs::listening`].
    pub fn announce_listening(&mut self) {
        if let Some(line) = listening::line(&self.listening) {
            self.status.event(&line);
        }
    }

    /// What a person connects to on the simulator's side: (what, where).
    pub fn endpoints(&self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        if let Some(addr) = self.foxglove.as_ref().and_then(FoxgloveView::live_addr) {
            out.push((
                "Foxglove".to_string(),
                format!("ws://{addr}  (Open connection → Foxglove WebSocket)"),
            ));
        }
        if let Some(g) = &self.gcs {
            out.push(("truth view".to_string(), g.describe()));
        }
        out
    }

    /// One line per fault on the timeline, after the link has said where it listens (scripts
    /// read the address from the first line).
    pub fn announce_faults(&mut self, sim: &Simulation) {
        for f in sim.faults().faults() {
            self.status.event(&format!("fault planned: {f}"));
        }
    }

    /// Whatever the simulation does: the ground stations' view, on the wall clock (it
    /// returns at once when nothing is due). Links call it from their loops, waiting or not.
    pub fn tick(&mut self, sim: &Simulation) {
        // Once per blow-up (a reset forgets it, and the next one is told again).
        match (sim.blow_up(), self.blow_up_told) {
            (Some(b), false) => {
                self.status.event(&format!("marine-sitl: {b}"));
                self.blow_up_told = true;
            }
            (None, true) => self.blow_up_told = false,
            _ => {}
        }
        if let Some(g) = self.gcs.as_mut() {
            g.tick(sim, &mut self.status, self.tlog.as_mut());
        }
        if let Some(e) = self.tlog.as_mut().and_then(|t| t.error.take()) {
            self.status
                .event(&format!("telemetry log: {e}; no more frames are logged"));
        }
    }

    /// After the simulation advanced: a log row if one is due, a flush every second.
    pub fn after_step(&mut self, sim: &Simulation) -> Result<(), CliError> {
        self.tick(sim);
        self.status.fault_events(sim);
        if let Some(view) = self.foxglove.as_mut() {
            view.publish(sim);
        }
        if let Some((w, path)) = self.log.as_mut() {
            let io = |source| CliError::Io {
                path: path.clone(),
                source,
            };
            if sim.time_us < self.next_log_us.saturating_sub(self.log_every_us) {
                // The vehicle was reset (a new session): log from its new start.
                self.next_log_us = 0;
            }
            if sim.time_us >= self.next_log_us {
                w.write_row(sim).map_err(io)?;
                self.next_log_us = sim.time_us + self.log_every_us;
            }
            if self.last_flush.elapsed() > Duration::from_secs(1) {
                w.flush().map_err(io)?;
                self.last_flush = Instant::now();
            }
        }
        Ok(())
    }

    pub fn finish(mut self) -> Result<(), CliError> {
        if let Some(g) = &self.gcs {
            tell_refused_total(&mut self.status, "ground-station view", g.refused());
        }
        if let Some((w, path)) = self.log.as_mut() {
            w.flush().map_err(|source| CliError::Io {
                path: path.clone(),
                source,
            })?;
        }
        if let Some(view) = self.foxglove.take() {
            view.finish()?;
        }
        if let Some(t) = self.tlog.as_mut() {
            t.finish()?;
            self.status
                .event(&format!("telemetry log: {} frames", t.frames()));
        }
        self.status.event("");
        Ok(())
    }
}

/// Loads the vehicle and prepares the simulation and outputs every link uses.
pub(super) fn prepare(args: &RunArgs) -> Result<(Simulation, RunOutputs), CliError> {
    let (mut vehicle, sea, mut scenario_faults) = load_placed(
        args.vehicle(),
        args.start.as_deref(),
        args.current.as_deref(),
        &args.sea,
    )?;
    if let Some(seat) = &args.world {
        // One sea: the world's scenario's current, not each vehicle file's own.
        if args.current.is_none() {
            vehicle.environment.current_ned = nalgebra::Vector3::zeros();
        }
        if let Some(d) = seat.seafloor_depth_m {
            vehicle.environment.seafloor_depth = d;
        }
        vehicle.home = seat.home;
    }
    let signing = EndpointKeys::load(args, &std::mem::take(&mut scenario_faults.signing))?;
    let mavlink = args.link.starts_with("mavlink:");
    let plan = fault_plan(&args.fault, scenario_faults, &vehicle, args.seed, |f| {
        (f.is_sensor() && !mavlink).then_some(
            "sensor faults act on the MAVLink HIL link's sensors (--link mavlink:…); over the \
             JSON link ArduPilot makes its own GPS, compass and barometer from the pose (its \
             SIM_ parameters fault those)",
        )
    })?;
    let mut sim = Simulation::new(vehicle, (args.dt * 1e6).round() as u64);
    sim.set_faults(plan);
    let calm = sea.is_calm();
    let described = sea.describe();
    sim.set_sea(sea);
    let mut outputs = RunOutputs::new(args, &sim, signing)?;
    if let Some(seat) = &args.world {
        sim.join(seat.place.clone());
    }
    if !calm {
        outputs.status.event(&format!("sea: {described}"));
    }
    if let Some(t) = sim.tether() {
        outputs.status.event(&t.summary());
    }
    Ok((sim, outputs))
}
