//! `marine-sitl run`: serve an autopilot in lockstep.

use super::status::{LinkCounters, StatusLine};
use super::CliError;
use crate::config::load_vehicle;
use crate::link::ardupilot::{port_for_instance, ArduPilotServer, FrameKind};
use crate::output::TrajectoryWriter;
use crate::sim::Simulation;
use clap::Args;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The vehicle file (TOML).
    pub vehicle: PathBuf,
    /// Which autopilot protocol: `ardupilot` (JSON SITL backend over UDP).
    #[arg(long, default_value = "ardupilot")]
    pub link: String,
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
}

pub fn run(args: RunArgs) -> Result<(), CliError> {
    if args.link != "ardupilot" {
        return Err(CliError::Usage(format!(
            "--link {}: unknown link (expected `ardupilot`)",
            args.link
        )));
    }
    if !(args.dt.is_finite() && args.dt >= 1e-6 && args.dt <= 0.1) {
        return Err(CliError::Usage(format!(
            "--dt {}: must be between 1e-6 and 0.1 s",
            args.dt
        )));
    }
    let vehicle = load_vehicle(&args.vehicle)?;
    if vehicle.ardupilot_channels.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: has no [ardupilot] channel map, so ArduPilot's outputs would drive nothing",
            args.vehicle.display()
        )));
    }
    let mut sim = Simulation::new(vehicle, (args.dt * 1e6).round() as u64);
    let port = args
        .port
        .unwrap_or_else(|| port_for_instance(args.instance));
    let addr = format!("{}:{}", args.bind, port);
    let io_err = |path: &str, source| CliError::Io {
        path: PathBuf::from(path),
        source,
    };
    let mut server = ArduPilotServer::bind(&addr).map_err(|e| io_err(&addr, e))?;
    let local = server.local_addr().map_err(|e| io_err(&addr, e))?;

    let mut log = match &args.log {
        None => None,
        Some(path) => {
            let file = File::create(path).map_err(|source| CliError::Io {
                path: path.clone(),
                source,
            })?;
            let names: Vec<&str> = sim
                .vehicle
                .actuators
                .iter()
                .map(|a| a.name.as_str())
                .collect();
            let mut w = TrajectoryWriter::new(BufWriter::new(file), &names).map_err(|source| {
                CliError::Io {
                    path: path.clone(),
                    source,
                }
            })?;
            w.flush().map_err(|source| CliError::Io {
                path: path.clone(),
                source,
            })?;
            Some(w)
        }
    };
    let log_every_us = ((args.log_every.max(1e-6)) * 1e6).round() as u64;
    let mut next_log_us = 0;
    let mut last_flush = Instant::now();

    let mut status = StatusLine::new(args.quiet);
    status.link_state = format!("waiting for ArduPilot on :{}", local.port());
    status.event(&format!(
        "marine-sitl: {} — waiting for ArduPilot on {local} (JSON backend; start it with --model JSON)",
        sim.vehicle.name
    ));
    let started = Instant::now();
    let mut reported_errors = 0;
    let mut peer = None;
    loop {
        if let Some(limit) = args.exit_after {
            if started.elapsed().as_secs_f64() >= limit {
                break;
            }
        }
        let kind = server
            .poll(&mut sim, Duration::from_millis(50))
            .map_err(|e| io_err(&addr, e))?;
        let stats = &server.link.stats;
        if stats.peer != peer {
            peer = stats.peer;
            if let Some(p) = peer {
                status.link_state = format!("connected from {p}");
                status.event(&format!("connected from {p} at {} Hz", stats.frame_rate));
            }
        }
        if kind == Some(FrameKind::Restart) {
            status.event(&format!(
                "ArduPilot restarted (frame count went back); vehicle reset to its initial state (restart {})",
                stats.restarts
            ));
            next_log_us = 0;
        }
        if stats.malformed > reported_errors {
            if reported_errors == 0 {
                if let Some(e) = &stats.last_error {
                    status.event(&format!(
                        "dropped a malformed {e} (further ones are only counted)"
                    ));
                }
            }
            reported_errors = stats.malformed;
        }
        if let Some(w) = log.as_mut() {
            if kind.is_some() && sim.time_us >= next_log_us {
                w.write_row(&sim).map_err(|e| io_err("log", e))?;
                next_log_us = sim.time_us + log_every_us;
            }
            if last_flush.elapsed() > Duration::from_secs(1) {
                w.flush().map_err(|e| io_err("log", e))?;
                last_flush = Instant::now();
            }
        }
        let c = LinkCounters {
            frames: stats.frames,
            duplicates: stats.duplicates,
            missed: stats.missed,
            malformed: stats.malformed,
        };
        status.update(&sim, &c);
    }
    if let Some(mut w) = log {
        w.flush().map_err(|e| io_err("log", e))?;
    }
    status.event("");
    Ok(())
}
