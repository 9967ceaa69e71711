//! `marine-sitl run`: serve an autopilot in lockstep.

use super::side_channel::Companion;
use super::status::StatusLine;
use super::telemetry::{GroundStations, TlogFile};
use super::CliError;
use crate::link::ardupilot::{port_for_instance, ArduPilotServer, FrameKind};
use crate::output::TrajectoryWriter;
use crate::sim::Simulation;
use crate::view::FoxgloveView;
use clap::Args;
use std::fs::File;
use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The vehicle file (TOML).
    pub vehicle: PathBuf,
    /// The autopilot link: `ardupilot` (JSON SITL backend on UDP 9002), or MAVLink HIL:
    /// `mavlink:tcpin:HOST:PORT` (PX4 SITL connects to 4560), `mavlink:udpin:HOST:PORT`,
    /// `mavlink:udpout:HOST:PORT`, `mavlink:serial:DEVICE:BAUD` (HITL).
    #[arg(long, default_value = "ardupilot")]
    pub link: String,
    /// Start the vehicle at N,E,D metres from home (NED), heading YAW_DEG (default the
    /// file's), at rest: a boat at its draft and trim (D = 0), a submerged body at the
    /// attitude its weight and buoyancy give it, a rover on the ground (D = 0).
    #[arg(long, value_name = "N,E,D[,YAW_DEG]", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// A constant current instead of the file's: SPEED (m/s), flowing toward DIR_DEG
    /// (0 north, 90 east).
    #[arg(long, value_name = "SPEED,DIR_DEG")]
    pub current: Option<String>,
    #[command(flatten)]
    pub sea: super::SeaArgs,
    /// ArduPilot link: also connect to one of the same ArduPilot's MAVLink ports and send it
    /// what the vehicle file's DVL and acoustic positioning measure (VISION_POSITION_DELTA,
    /// DISTANCE_SENSOR, GPS_INPUT): `tcp:HOST:PORT` (SITL's SERIAL1 is tcp:127.0.0.1:5762),
    /// `udpin:HOST:PORT` (ArduPilot `--serial1 udpclient:HOST:PORT`) or `udpout:HOST:PORT`.
    #[arg(long, value_name = "ADDR")]
    pub ardupilot_mavlink: Option<String>,
    /// UDP port to bind (default 9002 + 10·instance).
    #[arg(long)]
    pub port: Option<u16>,
    /// Instance number, as ArduPilot's -I N: port 9002 + 10·N.
    #[arg(long, default_value_t = 0)]
    pub instance: u16,
    /// Address to bind. Loopback by default; 0.0.0.0 serves other machines.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// Physics step (s); each autopilot frame is sub-stepped at most this long.
    #[arg(long, default_value_t = 0.001)]
    pub dt: f64,
    /// No status line or event messages.
    #[arg(long)]
    pub quiet: bool,
    /// Write the truth and the commands received to this CSV (columns as `simulate`).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Interval between log rows (s of simulated time).
    #[arg(long, default_value_t = 0.02)]
    pub log_every: f64,
    /// Stop after this much wall-clock time (s); default: run until interrupted.
    #[arg(long)]
    pub exit_after: Option<f64>,
    /// MAVLink: run in real time × X instead of lockstep.
    #[arg(long)]
    pub speedup: Option<f64>,
    /// MAVLink: wall time without an actuator message (s) after which the actuators go
    /// neutral (thrusters 0, fins centred, wheels stopped), until messages come back. The
    /// ArduPilot JSON link is always lockstep: without ArduPilot the simulation waits.
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    pub autopilot_timeout: f64,
    /// MAVLink: longest wait for an actuator reply in lockstep (ms).
    #[arg(long, default_value_t = 10.0)]
    pub lockstep_timeout_ms: f64,
    /// MAVLink and the side channel: seed of the sensor noise (the same seed gives the same run).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// MAVLink and the side channel: exact sensor readings, no noise or bias.
    #[arg(long)]
    pub no_noise: bool,
    /// Show the simulator's truth as a vehicle of its own on ground stations (QGroundControl,
    /// MAVProxy), beside the autopilot: `udpout:127.0.0.1:14550` (QGroundControl listens
    /// there), `udpin:HOST:PORT` (the ground station sends first) or `tcpin:HOST:PORT` (it
    /// connects). Repeat for several.
    #[arg(long, value_name = "ADDR")]
    pub gcs: Vec<String>,
    /// The ground-station view's MAVLink system id.
    #[arg(long, default_value_t = crate::link::gcs::DEFAULT_SYSTEM_ID, value_name = "N")]
    pub gcs_sysid: u8,
    /// Write every MAVLink frame the simulator sends and receives (autopilot link, side
    /// channel, ground-station view) to this telemetry log (.tlog, as pymavlink reads it).
    #[arg(long, value_name = "FILE")]
    pub tlog: Option<PathBuf>,
    /// A fault on the timeline, in seconds of simulated time (no TO: to the end). TARGET is an
    /// actuator's name (fail, efficiency=F, stuck, reversed, offset=X), `gps` (loss,
    /// jump=METRES, noise=METRES), `compass` (bias=DEG), `baro` (drift=PA_PER_S, freeze),
    /// `imu` (bias=M_S2, bias_x/_y/_z=M_S2), `rangefinder` (off) — sensors on the MAVLink
    /// link only — or `link` (drop=FRACTION, latency=SECONDS). Repeat for several.
    #[arg(long, value_name = "TARGET:KIND[=VALUE]@FROM[:TO]")]
    pub fault: Vec<String>,
    /// Serve the run live to Foxglove (its WebSocket protocol) on HOST:PORT, by default
    /// 127.0.0.1:8765 + 10·instance: Foxglove → Open connection → Foxglove WebSocket.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, value_parser = super::parse_listen)]
    pub foxglove: Option<Option<SocketAddr>>,
    /// Record what Foxglove is shown to this MCAP file (created or overwritten).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

/// Foxglove's own default port, for instance 0 (`--foxglove` without HOST:PORT).
const FOXGLOVE_PORT: u16 = 8765;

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
}

impl RunOutputs {
    fn new(args: &RunArgs, sim: &Simulation) -> Result<Self, CliError> {
        let log = match &args.log {
            None => None,
            Some(path) => {
                let io = |source| CliError::Io {
                    path: path.clone(),
                    source,
                };
                let file = File::create(path).map_err(io)?;
                let names: Vec<&str> = sim
                    .vehicle
                    .actuators
                    .iter()
                    .map(|a| a.name.as_str())
                    .collect();
                let mut w = TrajectoryWriter::new(BufWriter::new(file), &names).map_err(io)?;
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
            Some(GroundStations::open(&args.gcs, args.gcs_sysid, sim)?)
        };
        let tlog = args.tlog.as_deref().map(TlogFile::create).transpose()?;
        // Without HOST:PORT, each instance its own port, as the autopilot links do.
        let live = args.foxglove.map(|addr| {
            addr.unwrap_or_else(|| {
                SocketAddr::from(([127, 0, 0, 1], FOXGLOVE_PORT + 10 * args.instance))
            })
        });
        let foxglove = match (live, &args.record) {
            (None, None) => None,
            (live, record) => Some(FoxgloveView::open(live, record.as_deref(), sim)?),
        };
        let mut status = StatusLine::new(args.quiet);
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
        })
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
    let (vehicle, sea, scenario_faults) = super::load_placed(
        &args.vehicle,
        args.start.as_deref(),
        args.current.as_deref(),
        &args.sea,
    )?;
    let mavlink = args.link.starts_with("mavlink:");
    let plan = super::fault_plan(&args.fault, scenario_faults, &vehicle, args.seed, |f| {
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
    let mut outputs = RunOutputs::new(args, &sim)?;
    if !calm {
        outputs.status.event(&format!("sea: {described}"));
    }
    Ok((sim, outputs))
}

pub fn run(args: RunArgs) -> Result<(), CliError> {
    if !(args.dt.is_finite() && args.dt >= 1e-6 && args.dt <= 0.1) {
        return Err(CliError::Usage(format!(
            "--dt {}: must be between 1e-6 and 0.1 s",
            args.dt
        )));
    }
    if args.link.starts_with("mavlink:") {
        if args.ardupilot_mavlink.is_some() {
            return Err(CliError::Usage(
                "--ardupilot-mavlink goes with the ArduPilot JSON link; on the MAVLink HIL link the DVL travels in ODOMETRY".into(),
            ));
        }
        return super::run_mavlink::run(args);
    }
    if args.link != "ardupilot" {
        return Err(CliError::Usage(format!(
            "--link {}: unknown link (expected `ardupilot` or `mavlink:…`)",
            args.link
        )));
    }
    let (mut sim, mut out) = prepare(&args)?;
    if sim.vehicle.ardupilot_channels.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: has no [ardupilot] channel map, so ArduPilot's outputs would drive nothing",
            args.vehicle.display()
        )));
    }
    let port = args
        .port
        .unwrap_or_else(|| port_for_instance(args.instance));
    let addr = format!("{}:{}", args.bind, port);
    let io_err = |source| CliError::Io {
        path: PathBuf::from(&addr),
        source,
    };
    let mut companion = match &args.ardupilot_mavlink {
        None => None,
        Some(text) => Some(Companion::open(
            text,
            &args.vehicle,
            &sim,
            (!args.no_noise).then_some(args.seed),
        )?),
    };
    let mut server = ArduPilotServer::bind(&addr).map_err(io_err)?;
    let local = server.local_addr().map_err(io_err)?;

    out.status.link_state = format!("waiting for ArduPilot on :{}", local.port());
    out.status.event(&format!(
        "marine-sitl: {} — waiting for ArduPilot on {local} (JSON backend; start it with --model JSON)",
        sim.vehicle.name
    ));
    if let Some(c) = &companion {
        out.status.event(&format!(
            "side channel: DVL and positioning over MAVLink, {}",
            c.describe()
        ));
    }
    out.announce_faults(&sim);
    let started = Instant::now();
    let mut reported_errors = 0;
    let mut peer = None;
    // Lockstep: without ArduPilot's frames the simulation waits; after 2 s of that, say so.
    let mut last_frame: Option<Instant> = None;
    let mut said_waiting = false;
    while args
        .exit_after
        .is_none_or(|limit| started.elapsed().as_secs_f64() < limit)
    {
        let kind = server
            .poll(&mut sim, Duration::from_millis(50))
            .map_err(io_err)?;
        let stats = &server.link.stats;
        if stats.peer != peer {
            peer = stats.peer;
            if let Some(p) = peer {
                out.status.link_state = format!("connected from {p}");
                out.status
                    .event(&format!("connected from {p} at {} Hz", stats.frame_rate));
            }
        }
        if let Some(notice) = server.link.notice.take() {
            out.status.event(&notice);
        }
        if kind == Some(FrameKind::Restart) {
            out.status.event(&format!(
                "ArduPilot restarted (frame count went back); vehicle reset to its initial state (restart {})",
                stats.restarts
            ));
        }
        if stats.malformed > reported_errors {
            if reported_errors == 0 {
                if let Some(e) = &stats.last_error {
                    out.status.event(&format!(
                        "dropped a malformed {e} (further ones are only counted)"
                    ));
                }
            }
            reported_errors = stats.malformed;
        }
        if kind.is_some() {
            if said_waiting {
                said_waiting = false;
                out.status.event("ArduPilot is back: lockstep again");
            }
            last_frame = Some(Instant::now());
            out.after_step(&sim)?;
        } else {
            if let Some(at) = last_frame {
                if !said_waiting && at.elapsed() > Duration::from_secs(2) {
                    said_waiting = true;
                    out.status.event(&format!(
                        "waiting for ArduPilot: no servo packet for 2 s at t = {:.3} s (lockstep: the vehicle holds still until it comes back)",
                        sim.time_us as f64 * 1e-6
                    ));
                }
            }
            out.tick(&sim);
        }
        if let Some(c) = companion.as_mut() {
            c.tick(&sim, kind.is_some(), &mut out.status, out.tlog.as_mut());
        }
        if !out.status.due() {
            continue;
        }
        let stats = &server.link.stats;
        let counters = format!(
            "frames {} dup {} miss {}{}{}{}",
            stats.frames,
            stats.duplicates,
            stats.missed,
            if stats.malformed > 0 {
                format!(" bad {}", stats.malformed)
            } else {
                String::new()
            },
            if stats.dropped > 0 {
                format!(" dropped {}", stats.dropped)
            } else {
                String::new()
            },
            companion
                .as_ref()
                .map_or(String::new(), |c| format!("  {}", c.summary()))
        );
        out.status.update(&sim, stats.frames, &counters);
    }
    out.finish()
}
