//! The command line: argument parsing (clap) and the commands, each in its own module.

mod bench;
mod campaign;
mod check;
mod error;
mod launch;
mod load;
mod pilot;
mod run;
mod setup;
mod simulate;
mod simulate_world;
mod world;
pub use check::report as check_report;
pub use error::CliError;
pub use load::SeaArgs;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "marine-sitl",
    version,
    about = "Software-in-the-loop simulator for ASVs, AUVs, ROVs and wheeled robots",
    long_about = "Software-in-the-loop simulator for ASVs, AUVs, ROVs and wheeled robots.\n\n\
                  A vehicle is one TOML file, or a catalogue name (bluerov2, otter, …). `launch` \
                  brings up the simulator and the autopilot together; `simulate` runs a vehicle \
                  open loop as fast as possible; `check` validates a file and prints what follows \
                  from it."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Bring up the whole SITL: the simulator, then the autopilot the vehicle file names
    /// (ArduPilot or PX4) with the parameters proven for it; print where to connect once it is
    /// ready; stop everything on Ctrl-C. `launch bluerov2` works from any directory.
    Launch(launch::LaunchArgs),
    /// Find an autopilot build (ArduPilot's or PX4's SITL) and remember it for `launch`.
    Setup(setup::SetupArgs),
    /// Campaigns: a matrix of vehicles, seas, faults and seeds flown with verdicts; `plan`
    /// lists the cases, `run` runs them (in parallel, or a shard under Slurm or Kubernetes),
    /// `report` merges the results.
    Campaign(campaign::CampaignArgs),
    /// Fly a real autopilot as a pilot and ground station would: arm, stick phases, a mission;
    /// each event in the autopilot's clock.
    Pilot(pilot::PilotArgs),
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
        /// A scenario whose start and tether (docs/tether.md) to check the vehicle with.
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
    },
}

pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        // A world's commands stand on the one-vehicle ones (its flags, its runs), never
        // the other way: the choice is made here.
        Command::Simulate(args) => match args.world.clone() {
            Some(world) => simulate_world::run(&args, &world),
            None => simulate::run(args),
        },
        Command::Check { vehicle, scenario } => match scenario {
            None => check::run(&vehicle),
            Some(s) => check::run_in(&vehicle, &s),
        },
        Command::Run(args) if args.world_file.is_some() => world::run(args),
        Command::Run(args) => run::run(args),
        Command::Launch(args) if args.world_file.is_some() => world::launch(args),
        Command::Launch(args) => launch::run(args),
        Command::Setup(args) => setup::run(args),
        Command::Pilot(args) => pilot::run(args),
        Command::Campaign(args) => campaign::run(args),
        Command::Bench(args) => bench::run(args),
    }
}
