//! The command line: argument parsing (clap) and the commands, each in its own module.

mod bench;
mod check;
mod run;
mod run_mavlink;
mod side_channel;
mod status;
pub use check::report as check_report;
mod simulate;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "marine-sitl",
    version,
    about = "Software-in-the-loop simulator for ASVs, AUVs, ROVs and wheeled robots",
    long_about = "Software-in-the-loop simulator for ASVs, AUVs, ROVs and wheeled robots.\n\n\
                  A vehicle is one TOML file (see params/vehicles/). `simulate` runs it open loop \
                  as fast as possible; `check` validates a file and prints what follows from it."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a vehicle open loop, as fast as possible, and write or summarise its trajectory.
    Simulate(simulate::SimulateArgs),
    /// Serve an autopilot in lockstep: ArduPilot's JSON SITL backend on UDP 9002, or PX4 /
    /// MAVLink HIL over TCP, UDP or serial (--link mavlink:…).
    Run(run::RunArgs),
    /// Time the physics step of each vehicle and the ArduPilot lockstep round trip.
    Bench(bench::BenchArgs),
    /// Validate a vehicle file and print derived quantities (weights, mass matrix, natural
    /// periods, allocation matrix, channel maps).
    Check {
        /// The vehicle file (TOML).
        vehicle: PathBuf,
    },
}

/// An error for the user: already says what went wrong and where.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    View(#[from] crate::view::ViewError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Loads a vehicle file and, with `--start N,E,D[,YAW_DEG]`, places the vehicle there; with
/// `--current SPEED,DIR_DEG`, replaces the file's current.
fn load_placed(
    path: &std::path::Path,
    start: Option<&str>,
    current: Option<&str>,
) -> Result<crate::Vehicle, CliError> {
    let mut vehicle = crate::config::load_vehicle(path)?;
    if let Some(text) = start {
        let start: crate::start::Start = text.parse().map_err(CliError::Usage)?;
        vehicle
            .place(&start)
            .map_err(|e| CliError::Usage(format!("--start {text}: {e}")))?;
    }
    if let Some(text) = current {
        vehicle.environment.current_ned = parse_current(text).map_err(CliError::Usage)?;
    }
    Ok(vehicle)
}

/// `SPEED,DIR_DEG`: m/s (zero or more) and the compass direction the water flows toward.
fn parse_current(text: &str) -> Result<nalgebra::Vector3<f64>, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [speed, direction] = parts.as_slice() else {
        return Err(format!(
            "--current {text}: expected SPEED,DIR_DEG (m/s, and the direction it flows toward)"
        ));
    };
    let number = |s: &str, what: &str| {
        s.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("--current {text}: {what} `{s}` is not a number"))
    };
    let speed = number(speed, "speed")?;
    let direction = number(direction, "direction")?;
    if speed < 0.0 {
        return Err(format!(
            "--current {text}: the speed must not be negative (give the direction it flows toward)"
        ));
    }
    Ok(crate::physics::Environment::current_toward(
        speed, direction,
    ))
}

/// `HOST:PORT` to listen on (`--foxglove`): an address or a name that resolves to one.
fn parse_listen(text: &str) -> Result<std::net::SocketAddr, String> {
    use std::net::ToSocketAddrs;
    if text.ends_with(".toml") {
        // `--foxglove` takes an optional value, so it swallows a vehicle file after it.
        return Err(format!(
            "`{text}` is a vehicle file, not HOST:PORT: put the vehicle before --foxglove, or write --foxglove=HOST:PORT"
        ));
    }
    let mut addrs = text
        .to_socket_addrs()
        .map_err(|e| format!("`{text}` is not HOST:PORT ({e})"))?;
    addrs
        .next()
        .ok_or_else(|| format!("`{text}` resolves to no address"))
}

pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::Check { vehicle } => check::run(&vehicle),
        Command::Run(args) => run::run(args),
        Command::Bench(args) => bench::run(args),
    }
}
