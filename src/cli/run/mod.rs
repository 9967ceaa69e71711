//! `marine-sitl run`: serve an autopilot in lockstep, over ArduPilot's JSON backend
//! (`ardupilot.rs`) or MAVLink HIL (`mavlink.rs`). [`open`] binds the link; [`Server::serve`]
//! answers the autopilot until told to stop, so that `launch` can start the autopilot once the
//! simulator listens.

mod ardupilot;
mod args;
mod listening;
mod mavlink;
mod outputs;
mod side_channel;
mod signing;
mod status;
mod telemetry;

pub use args::{RunArgs, FOXGLOVE_PORT};
pub use signing::EndpointKeys;

use crate::cli::error::CliError;
use std::fs::File;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// A link that is open (its port bound) and not yet serving.
pub struct Server(Link);

enum Link {
    ArduPilot(Box<ardupilot::JsonRun>),
    Mavlink(Box<mavlink::HilRun>),
}

/// Checks the options, loads the vehicle and opens the link.
pub fn open(args: &RunArgs) -> Result<Server, CliError> {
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
        return Ok(Server(Link::Mavlink(Box::new(mavlink::open(args)?))));
    }
    if args.link != "ardupilot" {
        return Err(CliError::Usage(format!(
            "--link {}: unknown link (expected `ardupilot` or `mavlink:…`)",
            args.link
        )));
    }
    Ok(Server(Link::ArduPilot(Box::new(ardupilot::open(args)?))))
}

impl Server {
    /// What the link listens on, for people: `udp 127.0.0.1:9002 (ArduPilot JSON)`.
    pub fn describe(&self) -> String {
        match &self.0 {
            Link::ArduPilot(r) => format!("udp {} (ArduPilot JSON)", r.local_addr()),
            Link::Mavlink(r) => format!("{} (MAVLink HIL)", r.describe()),
        }
    }

    /// What a person connects to on the simulator's side (Foxglove, the truth view).
    pub fn endpoints(&self) -> Vec<(String, String)> {
        match &self.0 {
            Link::ArduPilot(r) => r.out.endpoints(),
            Link::Mavlink(r) => r.out.endpoints(),
        }
    }

    /// Every endpoint's signing key (`launch` sets the default one up on the autopilot).
    pub fn signing(&self) -> &EndpointKeys {
        match &self.0 {
            Link::ArduPilot(r) => &r.out.signing,
            Link::Mavlink(r) => &r.out.signing,
        }
    }

    /// `launch`: the status line is not drawn until `shown` is set (the launcher's own
    /// progress line has the terminal until the vehicle is ready); event lines are printed as
    /// ever, and also appended to `events`.
    pub fn share_terminal(&mut self, shown: Arc<AtomicBool>, events: Option<File>) {
        let status = match &mut self.0 {
            Link::ArduPilot(r) => &mut r.out.status,
            Link::Mavlink(r) => &mut r.out.status,
        };
        status.share_terminal(shown, events);
    }

    /// Serves the autopilot until `stop` is set, then closes the outputs (logs flushed,
    /// recordings finished).
    pub fn serve(self, stop: &AtomicBool) -> Result<(), CliError> {
        match self.0 {
            Link::ArduPilot(r) => r.serve(stop),
            Link::Mavlink(r) => r.serve(stop),
        }
    }
}

/// `marine-sitl run`: open the link, serve until Ctrl-C, SIGTERM or `--exit-after`; then close
/// the outputs (the truth log and telemetry log flushed, a recording finished) and exit 0. A
/// second Ctrl-C ends it at once.
pub fn run(args: RunArgs) -> Result<(), CliError> {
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
    let server = open(&args)?;
    if let Some(limit) = args.exit_after {
        let flag = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(limit.max(0.0)));
            flag.store(true, Ordering::Relaxed);
        });
    }
    server.serve(&stop)
}
