//! `run --ardupilot-mavlink ADDR`: the MAVLink side channel's socket, beside the JSON link in
//! the same loop. The channel speaks (src/link/ardupilot_mavlink.rs); this only moves bytes
//! and says on the status line what happened.

use super::listening::{Listening, SIDE_CHANNEL_EXPOSES};
use super::signing::{signed_text, EndpointKey};
use super::status::{refused_counter, RefusalNotes, StatusLine};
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
    refusals: RefusalNotes,
    signed: String,
    /// Where the acoustic array is, for people: its file's fixed topside, or a vehicle.
    array: Option<String>,
}

impl Companion {
    pub fn open(
        text: &str,
        vehicle_path: &std::path::Path,
        sim: &Simulation,
        seed: Option<u64>,
        key: &Option<EndpointKey>,
        topside: Option<crate::sensors::MovingTopside>,
    ) -> Result<Self, CliError> {
        let usage = |e: String| CliError::Usage(format!("--ardupilot-mavlink {e}"));
        let addr = PeerAddr::parse(text).map_err(usage)?;
        let file = |e: String| CliError::Usage(format!("{}: {e}", vehicle_path.display()));
        let mut sensors = SensorSuite::for_vehicle(&sim.vehicle, seed).map_err(file)?;
        let array = match (sensors.acoustic.as_mut(), topside) {
            (Some(a), Some(t)) => {
                let text = format!(
                    "acoustic array on {} at [{:.2}, {:.2}, {:.2}] m (its GNSS, heading and attitude)",
                    t.vehicle, t.lever_arm_m.x, t.lever_arm_m.y, t.lever_arm_m.z
                );
                a.mount_on(t);
                Some(text)
            }
            (Some(_), None) => sim.vehicle.sensors.acoustic.as_ref().map(|c| {
                let p = c.topside_ned_m;
                format!(
                    "acoustic array fixed at [{:.1}, {:.1}, {:.1}] m NED",
                    p[0], p[1], p[2]
                )
            }),
            _ => None,
        };
        let utc_us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        let mut channel = SideChannel::new(sensors, utc_us).map_err(file)?;
        channel.sign_with(super::signing::signing_of(key));
        let socket = PeerSocket::open(&addr).map_err(|source| CliError::Io {
            path: PathBuf::from(text),
            source,
        })?;
        Ok(Self {
            channel,
            socket,
            incoming: Vec::with_capacity(4096),
            reported_malformed: 0,
            refusals: RefusalNotes::default(),
            signed: signed_text(key),
            array,
        })
    }

    pub fn describe(&self) -> String {
        match &self.array {
            Some(a) => format!("{}, {}; {a}", self.socket.describe(), self.signed),
            None => format!("{}, {}", self.socket.describe(), self.signed),
        }
    }

    /// Its socket, if it binds one (udpin, udpout; a TCP client does not).
    pub fn listening(&self) -> Option<Listening> {
        self.socket.local_socket().map(|(kind, addr)| Listening {
            kind,
            addr,
            what: "ArduSub side channel".into(),
            exposes: SIDE_CHANNEL_EXPOSES,
            signed: self.signed.clone(),
        })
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
        self.refusals
            .tell(status, "side channel", self.channel.refused());
    }

    /// At the end: what the signed channel refused in all.
    pub fn tell_refused(&self, status: &mut StatusLine) {
        super::status::tell_refused_total(status, "side channel", self.channel.refused());
    }

    /// For the status line.
    pub fn summary(&self) -> String {
        if self.socket.connected() {
            format!(
                "{}{}",
                self.channel.summary(),
                refused_counter(self.channel.refused())
            )
        } else {
            "side channel waiting".to_string()
        }
    }
}
