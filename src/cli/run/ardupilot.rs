//! `marine-sitl run` (the default link): ArduPilot's JSON SITL backend on UDP, in lockstep, and
//! the ArduSub side channel beside it in the same loop.

use super::args::RunArgs;
use super::listening::{Listening, JSON_EXPOSES};
use super::outputs::{prepare, RunOutputs};
use super::side_channel::Companion;
use crate::cli::error::CliError;
use crate::link::ardupilot::{port_for_instance, ArduPilotServer, FrameKind};
use crate::sim::Simulation;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The JSON link, bound and ready to serve.
pub(super) struct JsonRun {
    sim: Simulation,
    pub out: RunOutputs,
    server: ArduPilotServer,
    companion: Option<Companion>,
    local: SocketAddr,
}

/// Loads the vehicle and binds the UDP port (and opens the side channel's socket).
pub(super) fn open(args: &RunArgs) -> Result<JsonRun, CliError> {
    let (sim, mut out) = prepare(args)?;
    if sim.vehicle.ardupilot_channels.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: has no [ardupilot] channel map, so ArduPilot's outputs would drive nothing",
            args.vehicle().display()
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
    let companion = match &args.ardupilot_mavlink {
        None => None,
        Some(text) => Some(Companion::open(
            text,
            args.vehicle(),
            &sim,
            (!args.no_noise).then_some(args.seed),
            &out.signing.side_channel,
            args.world.as_ref().and_then(|w| w.acoustic_topside.clone()),
        )?),
    };
    let server = ArduPilotServer::bind(&addr).map_err(io_err)?;
    let local = server.local_addr().map_err(io_err)?;

    out.listening.insert(
        0,
        Listening {
            kind: "udp",
            addr: local,
            what: "ArduPilot JSON".into(),
            exposes: JSON_EXPOSES,
            signed: "not signed: the JSON protocol has no signing".into(),
        },
    );
    if let Some(l) = companion.as_ref().and_then(Companion::listening) {
        out.listening.push(l);
    }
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
    out.announce_listening();
    out.announce_faults(&sim);
    Ok(JsonRun {
        sim,
        out,
        server,
        companion,
        local,
    })
}

impl JsonRun {
    /// Where ArduPilot sends its servo packets.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Answers ArduPilot's frames until `stop` is set.
    pub fn serve(self, stop: &AtomicBool) -> Result<(), CliError> {
        let JsonRun {
            mut sim,
            mut out,
            mut server,
            mut companion,
            local,
        } = self;
        let io_err = |source| CliError::Io {
            path: PathBuf::from(local.to_string()),
            source,
        };
        let mut reported_errors = 0;
        let mut peer = None;
        // Lockstep: without ArduPilot's frames the simulation waits; after 2 s of that, say so.
        let mut last_frame: Option<Instant> = None;
        let mut said_waiting = false;
        while !stop.load(Ordering::Relaxed) {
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
            ) + &out.gcs_refused();
            out.status.update(&sim, stats.frames, &counters);
        }
        if let Some(c) = &companion {
            c.tell_refused(&mut out.status);
        }
        out.finish()
    }
}
