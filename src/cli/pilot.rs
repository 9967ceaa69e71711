//! `marine-sitl pilot`: fly a real autopilot as a pilot and a ground station would (the Rust
//! pilot of `src/pilot/`; `tools/pilot.py` is the same in pymavlink). Prints each event as a
//! line (times are the autopilot's boot time in ms) and, with `--json`, the whole flight.

use super::error::CliError;
use crate::pilot::{self, Flavour, Phase};
use clap::Args;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Args)]
pub struct PilotArgs {
    /// `ardusub`, `rover` or `px4` (`px4-uuv` for PX4's UUV airframes: it arms with the
    /// throttle low and has no roll stick).
    #[arg(long, value_parser = Flavour::parse)]
    pub autopilot: Flavour,
    /// Where the autopilot is: `tcp:127.0.0.1:5760` (ArduPilot's SERIAL0, 5760 + 10·N) or
    /// `udpout:127.0.0.1:18570` (PX4's ground-station port, 18570 + N).
    #[arg(long)]
    pub connect: String,
    /// The mode to arm in and fly the phases in.
    #[arg(long)]
    pub mode: String,
    /// NAME:SECONDS:FORWARD,LATERAL,VERTICAL,YAW, sticks in −1..1 held for SECONDS of the
    /// autopilot's time; a NAME of `mode=X` switches to mode X first. Repeat for several.
    #[arg(long, value_parser = Phase::parse, value_name = "NAME:SECONDS:F,L,V,Y", allow_hyphen_values = true)]
    pub phase: Vec<Phase>,
    /// A mission flown in AUTO (PX4: MISSION) after the phases: LAT,LON;LAT,LON;…
    #[arg(long, value_name = "LAT,LON;…", allow_hyphen_values = true)]
    pub mission: Option<String>,
    /// The mission from a QGroundControl `.plan` or a WPL 110 `.waypoints` file.
    #[arg(long, value_name = "FILE", conflicts_with = "mission")]
    pub mission_file: Option<PathBuf>,
    /// Autopilot seconds the mission may take.
    #[arg(long, default_value_t = 300.0)]
    pub mission_timeout: f64,
    /// Fly the mission before the phases (from home).
    #[arg(long)]
    pub mission_first: bool,
    /// Start the mission at this autopilot time (s), not sooner.
    #[arg(long, value_name = "S")]
    pub mission_at: Option<f64>,
    /// PX4: fly the phases in OFFBOARD (attitude and body thrust setpoints).
    #[arg(long)]
    pub offboard: bool,
    /// Wall-clock seconds for everything.
    #[arg(long, default_value_t = 180.0)]
    pub timeout: f64,
    /// Write the flight (phases, mission, waypoints reached, the autopilot's texts) as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

pub fn run(args: PilotArgs) -> Result<(), CliError> {
    let mission = match (&args.mission, &args.mission_file) {
        (Some(text), _) => Some(pilot::plan::parse_waypoints(text).map_err(CliError::Usage)?),
        (None, Some(path)) => Some(pilot::plan::read_mission(path).map_err(CliError::Usage)?),
        (None, None) => None,
    };
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        return Err(CliError::Usage(format!(
            "--timeout {}: must be positive",
            args.timeout
        )));
    }
    let opts = pilot::Options {
        flavour: args.autopilot,
        connect: args.connect,
        mode: args.mode,
        phases: args.phase,
        mission,
        mission_first: args.mission_first,
        mission_at_s: args.mission_at,
        mission_timeout_s: args.mission_timeout,
        offboard: args.offboard,
        timeout: Duration::from_secs_f64(args.timeout),
    };
    let flight = pilot::fly(&opts, &mut |line| println!("{line}"));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&flight).map_err(|e| CliError::Io {
            path: path.clone(),
            source: std::io::Error::other(e),
        })?;
        std::fs::write(path, text + "\n").map_err(|source| CliError::Io {
            path: path.clone(),
            source,
        })?;
    }
    match flight.failure {
        None => Ok(()),
        Some(why) => Err(CliError::Launch(format!("pilot: {why}"))),
    }
}
