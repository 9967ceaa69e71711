//! `marine-sitl campaign plan|run|report`: list a campaign's cases, run them (N at a time, or
//! this shard's share of them under a job engine), and merge the results into a report.

use super::error::CliError;
use crate::campaign::{self, report, Campaign, RunOptions};
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct CampaignArgs {
    #[command(subcommand)]
    pub action: Action,
}

#[derive(Debug, Subcommand)]
pub enum Action {
    /// List the cases (id, vehicle, sea, faults, seed) and their count.
    Plan {
        /// The campaign file (campaigns/*.toml).
        file: PathBuf,
    },
    /// Run the cases whose result is not in DIR yet, N at a time; under Slurm or Kubernetes,
    /// only this task's share.
    Run {
        file: PathBuf,
        /// Where the results go (DIR/cases/<id>.json, the runs of failed cases in DIR/runs/).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Cases at a time on this machine.
        #[arg(short = 'j', long, default_value_t = 1)]
        jobs: usize,
        /// Only this share, I of N (0-based): the cases with index % N == I. Without it, the
        /// share comes from SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT, or from
        /// JOB_COMPLETION_INDEX with --shards N; otherwise every case.
        #[arg(long, value_name = "I/N", value_parser = campaign::parse_shard)]
        shard: Option<(usize, usize)>,
        /// The number of shards of a Kubernetes Indexed Job (its completions).
        #[arg(long, value_name = "N")]
        shards: Option<usize>,
        /// No progress line.
        #[arg(long)]
        quiet: bool,
    },
    /// Merge whatever results DIR has into summary.csv, summary.json and report.html.
    Report {
        dir: PathBuf,
        /// Another campaign run to compare with, case by case.
        #[arg(long, value_name = "DIR")]
        baseline: Option<PathBuf>,
    },
}

pub fn run(args: CampaignArgs) -> Result<(), CliError> {
    match args.action {
        Action::Plan { file } => {
            let c = Campaign::from_file(&resolve(&file))?;
            let mut text = format!("{}: {} cases\n", c.name, c.count());
            text.push_str(&format!(
                "{:<6} {:<28} {:<48} {:<30} seed\n",
                "id", "vehicle", "sea", "faults"
            ));
            for case in c.cases() {
                let v = &c.vehicles[case.vehicle];
                text.push_str(&format!(
                    "{:<6} {:<28} {:<48} {:<30} {}\n",
                    case.id,
                    v.label,
                    case.sea.describe(),
                    if case.faults.is_empty() {
                        "—".to_string()
                    } else {
                        case.faults.join(" ")
                    },
                    case.seed
                ));
            }
            super::error::print_out(&text)
        }
        Action::Run {
            file,
            out,
            jobs,
            shard,
            shards,
            quiet,
        } => {
            let c = Campaign::from_file(&resolve(&file))?;
            let shard = match shard {
                Some(s) => Some(s),
                None => campaign::shard_from_env(|k| std::env::var(k).ok(), shards)
                    .map_err(CliError::Usage)?,
            };
            if jobs == 0 {
                return Err(CliError::Usage("-j 0: give at least 1".into()));
            }
            let exe = std::env::current_exe().map_err(|source| CliError::Io {
                path: PathBuf::from("marine-sitl"),
                source,
            })?;
            let tally = campaign::runner::run(
                &c,
                &RunOptions {
                    out,
                    jobs,
                    shard,
                    exe,
                    quiet,
                },
            )
            .map_err(CliError::Launch)?;
            // Failed cases are the campaign's findings, not the command's failure; errors are.
            if tally.errors > 0 {
                return Err(CliError::Launch(format!(
                    "{} of {} cases could not be judged (see their result files)",
                    tally.errors, tally.total
                )));
            }
            Ok(())
        }
        Action::Report { dir, baseline } => {
            let s = report::write(&dir, baseline.as_deref()).map_err(CliError::Launch)?;
            println!(
                "{}: {} cases, {} passed, {} failed, {} errors; {}",
                s.campaign,
                s.cases,
                s.passed,
                s.failed,
                s.errors,
                dir.join("report.html").display()
            );
            Ok(())
        }
    }
}

/// A campaign by path, or by name from the catalogue's `campaigns/`.
fn resolve(file: &std::path::Path) -> PathBuf {
    if file.is_file() || file.components().count() != 1 {
        return file.to_path_buf();
    }
    let name = file.to_string_lossy();
    let name = name.strip_suffix(".toml").unwrap_or(&name);
    let builtin = crate::catalogue::path(&format!("campaigns/{name}.toml"));
    if crate::catalogue::builtin(&builtin).is_some() {
        builtin
    } else {
        file.to_path_buf()
    }
}
