//! `run --ardupilot-mavlink ADDR`: the MAVLink side channel's socket, beside the JSON link in
//! the same loop. The channel speaks (src/link/ardupilot_mavlink.rs); this only moves bytes
//! and says on the status line what happened.

use super::status::StatusLine;
use super::telemetry::{TlogFile, SIDE_CHANNEL_STREAM};
use crate::cli::error::CliError;
use crate::link::ardupilot_mavlink::SideChannel;
use crate::link::peer_socket::{PeerAddr, PeerEvent, PeerSocket};
use crate::sensors::SensorSuite;
use crate::sim::Simulation;
use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

pub(super) struct Companion {
    channel: SideChannel,
    socket: PeerSocket,
    incoming: Vec<u8>,
    reported_malformed: u64,
}

impl Companion {
    pub fn open(
        text: &str,
        vehicle_path: &std::path::Path,
        sim: &Simulation,
        seed: Option<u64>,
    ) -> Result<Self, CliError> {
        let usage = |e: String| CliError::Usage(format!("--ardupilot-mavlink {e}"));
        let addr = PeerAddr::parse(text).map_err(usage)?;
        let file = |e: String| CliError::Usage(format!("{}: {e}", vehicle_path.display()));
        let sensors = SensorSuite::for_vehicle(&sim.vehicle, seed).map_err(file)?;
        let utc_us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        let channel = SideChannel::new(sensors, utc_us).map_err(file)?;
        let socket = PeerSocket::open(&addr).map_err(|source| CliError::Io {
            path: PathBuf::from(text),
            source,
        })?;
        Ok(Self {
            channel,
            socket,
            incoming: Vec::with_capacity(4096),
            reported_malformed: 0,
        })
    }

    pub fn describe(&self) -> String {
        self.socket.describe()
    }

    /// After a JSON exchange: what is due if the simulation advanced, then the socket's
    /// reads and writes (it also connects while idle).
    pub fn tick(
        &mut self,
        sim: &Simulation,
        advanced: bool,
        status: &mut StatusLine,
        mut tlog: Option<&mut TlogFile>,
    ) {
        let out: &[u8] = if advanced {
            self.channel.emit(sim)
        } else {
            &[]
        };
        let connected = self.socket.connected();
        let event = self.socket.exchange(out, &mut self.incoming);
        if connected {
            if let Some(t) = tlog.as_deref_mut() {
                t.sent(SIDE_CHANNEL_STREAM, out);
            }
        }
        self.channel.sent();
        match event {
            PeerEvent::Connected(peer) => {
                self.channel.on_connect();
                status.event(&format!("side channel: connected to {peer}"));
            }
            PeerEvent::Disconnected => {
                status.event("side channel: ArduPilot went away; reconnecting every second")
            }
            PeerEvent::None => {}
        }
        if !self.incoming.is_empty() {
            if let Some(t) = tlog {
                t.received(SIDE_CHANNEL_STREAM, &self.incoming);
            }
            self.channel.receive(&self.incoming);
            self.incoming.clear();
        }
        let stats = &self.channel.stats;
        if stats.malformed > self.reported_malformed {
            if self.reported_malformed == 0 {
                if let Some(e) = &stats.last_error {
                    status.event(&format!(
                        "side channel: dropped a malformed {e} (further ones are only counted)"
                    ));
                }
            }
            self.reported_malformed = stats.malformed;
        }
    }

    /// For the status line.
    pub fn summary(&self) -> String {
        if self.socket.connected() {
            self.channel.summary()
        } else {
            "side channel waiting".to_string()
        }
    }
}
