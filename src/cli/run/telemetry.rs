//! `run --gcs ADDR` and `run --tlog FILE`: the simulator as a vehicle on ground stations,
//! and a telemetry log of every MAVLink frame. The view speaks (src/link/gcs.rs), the log
//! formats (src/link/tlog.rs); this moves bytes, paces them on the wall clock and never
//! waits for a ground station.

use super::status::StatusLine;
use super::status::{refused_counter, RefusalNotes};
use crate::cli::error::CliError;
use crate::link::gcs::GcsView;
use crate::link::peer_socket::{PeerAddr, PeerEvent, PeerSocket};
use crate::link::signing::LinkSigning;
use crate::link::tlog::{Stream, Tlog};
use crate::sim::Simulation;
use std::fs::File;
use std::io::BufWriter;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The tlog's streams: the autopilot link, the side channel, the ground stations' view.
pub const AUTOPILOT_STREAM: usize = 0;
pub const SIDE_CHANNEL_STREAM: usize = 1;
const GCS_STREAM: usize = 2;
/// How often the ground-station sockets are looked at (accepts, reads): often enough for a
/// ground station's requests, rarely enough to cost nothing at a 1200 Hz lockstep.
const POLL_PERIOD: Duration = Duration::from_millis(5);

fn utc_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// `--tlog FILE`.
pub struct TlogFile {
    log: Tlog<BufWriter<File>>,
    path: PathBuf,
    last_flush: Instant,
    /// The first write error, reported once.
    pub error: Option<String>,
}

impl TlogFile {
    pub fn create(path: &std::path::Path) -> Result<Self, CliError> {
        let file = File::create(path).map_err(|source| CliError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            log: Tlog::new(BufWriter::new(file)),
            path: path.to_path_buf(),
            last_flush: Instant::now(),
            error: None,
        })
    }

    pub fn sent(&mut self, port: usize, bytes: &[u8]) {
        self.record(Stream::Sent(port), bytes);
    }

    pub fn received(&mut self, port: usize, bytes: &[u8]) {
        self.record(Stream::Received(port), bytes);
    }

    fn record(&mut self, stream: Stream, bytes: &[u8]) {
        if self.error.is_some() || bytes.is_empty() {
            return;
        }
        let mut result = self.log.record(stream, bytes, utc_now_us());
        if result.is_ok() && self.last_flush.elapsed() > Duration::from_secs(1) {
            result = self.log.flush();
            self.last_flush = Instant::now();
        }
        if let Err(e) = result {
            self.error = Some(format!("{}: {e}", self.path.display()));
        }
    }

    pub fn frames(&self) -> u64 {
        self.log.frames
    }

    pub fn finish(&mut self) -> Result<(), CliError> {
        self.log.flush().map_err(|source| CliError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

/// Every `--gcs` socket, fed by one view.
pub struct GroundStations {
    view: GcsView,
    sockets: Vec<(String, PeerSocket)>,
    started: Instant,
    next_poll: Instant,
    incoming: Vec<u8>,
    out: Vec<u8>,
    refusals: RefusalNotes,
}

impl GroundStations {
    /// Opens every `--gcs` socket; with `signing`, the view signs and answers only signed
    /// requests.
    pub fn open(
        addrs: &[String],
        system_id: u8,
        sim: &Simulation,
        signing: Option<Arc<LinkSigning>>,
    ) -> Result<Self, CliError> {
        let mut sockets = Vec::new();
        for text in addrs {
            let addr = PeerAddr::parse(text).map_err(|e| CliError::Usage(format!("--gcs {e}")))?;
            if matches!(addr, PeerAddr::Tcp(_)) {
                return Err(CliError::Usage(format!(
                    "--gcs {text}: a ground station is not a TCP server; use tcpin:HOST:PORT (it connects to us), udpout:HOST:PORT or udpin:HOST:PORT"
                )));
            }
            let socket = PeerSocket::open(&addr).map_err(|source| CliError::Io {
                path: PathBuf::from(text),
                source,
            })?;
            sockets.push((text.clone(), socket));
        }
        let mut view = GcsView::new(sim, system_id);
        view.sign_with(signing);
        Ok(Self {
            view,
            sockets,
            started: Instant::now(),
            next_poll: Instant::now(),
            incoming: Vec::with_capacity(1024),
            out: Vec::with_capacity(2048),
            refusals: RefusalNotes::default(),
        })
    }

    pub fn describe(&self) -> String {
        let where_: Vec<String> = self.sockets.iter().map(|(_, s)| s.describe()).collect();
        format!(
            "ground-station view as system {} on {}{}",
            self.view.system_id(),
            where_.join(", "),
            if self.view.refused().is_some() {
                ", signed"
            } else {
                ""
            }
        )
    }

    /// The sockets bound on this machine (a udpout's local end too: it gets the answers).
    pub fn local_sockets(&self) -> Vec<(&'static str, SocketAddr)> {
        self.sockets
            .iter()
            .filter_map(|(_, s)| s.local_socket())
            .collect()
    }

    /// What the signed view refused (`None` when it is not signed).
    pub fn refused(&self) -> Option<&crate::link::signing::Refusals> {
        self.view.refused()
    }

    /// ` refused: …` for the status line when the signed view refused frames.
    pub fn refused_counter(&self) -> String {
        refused_counter(self.view.refused())
    }

    /// Sends what is due and answers what arrived; returns at once if it is not yet time
    /// to look.
    pub fn tick(
        &mut self,
        sim: &Simulation,
        status: &mut StatusLine,
        mut tlog: Option<&mut TlogFile>,
    ) {
        let now = Instant::now();
        if now < self.next_poll {
            return;
        }
        self.next_poll = now + POLL_PERIOD;
        let wall_us = now.duration_since(self.started).as_micros() as u64;
        // Answers to last round's requests go out with this round's streams.
        self.out.clear();
        self.view.emit(sim, wall_us, &mut self.out);
        // Logged as sent only if some ground station is there to get it.
        if self.sockets.iter().any(|(_, s)| s.connected()) {
            if let Some(t) = tlog.as_deref_mut() {
                t.sent(GCS_STREAM, &self.out);
            }
        }
        for (i, (text, socket)) in self.sockets.iter_mut().enumerate() {
            match socket.exchange(&self.out, &mut self.incoming) {
                PeerEvent::Connected(peer) => {
                    status.event(&format!("ground station {peer} on {text}"))
                }
                PeerEvent::Disconnected => status.event(&format!("a ground station left {text}")),
                PeerEvent::None => {}
            }
            if !self.incoming.is_empty() {
                if let Some(t) = tlog.as_deref_mut() {
                    t.received(GCS_STREAM + 1 + i, &self.incoming);
                }
                self.view.receive(&self.incoming, sim);
                self.incoming.clear();
            }
        }
        self.refusals
            .tell(status, "ground-station view", self.view.refused());
    }
}
