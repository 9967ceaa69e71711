//! `marine-sitl setup ardupilot|px4 [--dir DIR]`: finds an autopilot build, checks that it
//! holds what `launch` starts, and remembers it (in the user's config directory) so that
//! `launch` finds it from then on. It does not build the autopilot: the docs say how
//! (docs/ardupilot.md, docs/px4.md), with the autopilots' own tools.

use super::error::CliError;
use crate::config::schema::ArduPilotBinary;
use crate::launch::autopilot::{find_ardupilot, find_px4, remembered_file, Remembered, Search};
use clap::{Args, ValueEnum};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
    Ardupilot,
    Px4,
}

#[derive(Debug, Args)]
pub struct SetupArgs {
    /// The autopilot whose build to remember.
    pub autopilot: Which,
    /// The ArduPilot tree (with build/sitl/bin/), or PX4's build/px4_sitl_default (or its
    /// tree); default $ARDUPILOT_DIR / $PX4_BUILD_DIR, then ~/ardupilot, ~/PX4-Autopilot.
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
}

pub fn run(args: SetupArgs) -> Result<(), CliError> {
    let home = std::env::var_os("HOME").map(PathBuf::from);
    let (env, usual) = match args.autopilot {
        Which::Ardupilot => ("ARDUPILOT_DIR", "ardupilot"),
        Which::Px4 => ("PX4_BUILD_DIR", "PX4-Autopilot"),
    };
    // The first place that holds a build: the flag, the variable, the usual checkout.
    let candidates: Vec<PathBuf> = args
        .dir
        .iter()
        .cloned()
        .chain(std::env::var_os(env).map(PathBuf::from))
        .chain(home.map(|h| h.join(usual)))
        .collect();
    let file = remembered_file();
    let mut remembered = Remembered::load(&file).map_err(CliError::Usage)?;
    let mut last_error = String::new();
    for dir in &candidates {
        let search = Search {
            flag: Some(dir.clone()),
            ..Search::default()
        };
        match args.autopilot {
            Which::Ardupilot => {
                let mut found = Vec::new();
                for b in [ArduPilotBinary::Ardusub, ArduPilotBinary::Ardurover] {
                    match find_ardupilot(b, &search) {
                        Ok(build) => found.push(build.binary.display().to_string()),
                        Err(e) => last_error = e,
                    }
                }
                let defaults = dir.join("Tools/autotest/default_params");
                if found.is_empty() || !defaults.is_dir() {
                    if !defaults.is_dir() && !found.is_empty() {
                        last_error =
                            format!("{}: no Tools/autotest/default_params/", dir.display());
                    }
                    continue;
                }
                let tree = dir.canonicalize().unwrap_or_else(|_| dir.clone());
                remembered.ardupilot = Some(tree.clone());
                remembered.save(&file).map_err(CliError::Usage)?;
                println!("ArduPilot SITL in {}:", tree.display());
                for f in found {
                    println!("  {f}");
                }
                println!(
                    "remembered in {}; `marine-sitl launch` finds it now.",
                    file.display()
                );
                return Ok(());
            }
            Which::Px4 => match find_px4(&search) {
                Ok(build) => {
                    let dir = build.build.canonicalize().unwrap_or(build.build);
                    remembered.px4 = Some(dir.clone());
                    remembered.save(&file).map_err(CliError::Usage)?;
                    println!("PX4 SITL in {}:", dir.display());
                    println!("  {}", build.binary.display());
                    println!(
                        "remembered in {}; `marine-sitl launch` finds it now.",
                        file.display()
                    );
                    return Ok(());
                }
                Err(e) => last_error = e,
            },
        }
    }
    let (what, docs) = match args.autopilot {
        Which::Ardupilot => (
            "ArduPilot SITL (build/sitl/bin/ardusub, ardurover)",
            "docs/ardupilot.md",
        ),
        Which::Px4 => ("PX4 SITL (build/px4_sitl_default/bin/px4)", "docs/px4.md"),
    };
    let looked: Vec<String> = candidates.iter().map(|d| d.display().to_string()).collect();
    Err(CliError::Launch(format!(
        "no {what} found in {}{}.\n  Build it as {docs} says (marine-sitl does not build autopilots), then `marine-sitl setup {} --dir DIR`.",
        if looked.is_empty() { "no place given".to_string() } else { looked.join(", ") },
        if last_error.is_empty() { String::new() } else { format!("\n  ({})", last_error.lines().next().unwrap_or("")) },
        match args.autopilot { Which::Ardupilot => "ardupilot", Which::Px4 => "px4" }
    )))
}
