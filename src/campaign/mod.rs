//! Campaigns: an autopilot's configuration against many seas, seeds and faults — missions
//! with verdicts, run in parallel on one machine or sharded by a job engine (Slurm job
//! arrays, Kubernetes Indexed Jobs), never by a scheduler of our own.
//!
//! `file.rs`: the campaign file's schema; `matrix.rs`: it validated and its numbered cases
//! (the cartesian product); `criteria.rs`: the numbers and verdicts of a pass on the truth;
//! `runner.rs`: running a share of the cases through `launch` (or `simulate`) and the pilot,
//! one result file a case; `report.rs`: the merged summary and the HTML report.

pub mod criteria;
pub mod file;
pub mod matrix;
pub mod report;
pub mod runner;

pub use matrix::{Campaign, Case};
pub use runner::{CaseResult, RunOptions, Verdict};

/// This run's share from the job engine's environment: Slurm's job array
/// (`SLURM_ARRAY_TASK_ID` counted from `SLURM_ARRAY_TASK_MIN`, of `SLURM_ARRAY_TASK_COUNT`),
/// or Kubernetes' Indexed Job (`JOB_COMPLETION_INDEX`, with `shards` given). `None`: the
/// whole campaign.
pub fn shard_from_env(
    var: impl Fn(&str) -> Option<String>,
    shards: Option<usize>,
) -> Result<Option<(usize, usize)>, String> {
    let num = |name: &str| -> Result<Option<usize>, String> {
        match var(name) {
            None => Ok(None),
            Some(v) => v
                .trim()
                .parse()
                .map(Some)
                .map_err(|_| format!("{name}={v}: not a number")),
        }
    };
    if let (Some(id), Some(count)) = (num("SLURM_ARRAY_TASK_ID")?, num("SLURM_ARRAY_TASK_COUNT")?) {
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let index = id.checked_sub(min).filter(|i| *i < count).ok_or_else(|| {
            format!("SLURM_ARRAY_TASK_ID {id} is outside the array of {count} from {min}")
        })?;
        return Ok(Some((index, count)));
    }
    if let Some(index) = num("JOB_COMPLETION_INDEX")? {
        let n =
            shards.ok_or("JOB_COMPLETION_INDEX is set: give --shards N (the Job's completions)")?;
        if index >= n {
            return Err(format!(
                "JOB_COMPLETION_INDEX {index} is not below --shards {n}"
            ));
        }
        return Ok(Some((index, n)));
    }
    Ok(None)
}

/// `I/N` from `--shard`.
pub fn parse_shard(text: &str) -> Result<(usize, usize), String> {
    let bad = || format!("--shard {text}: expected I/N with 0 ≤ I < N");
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_come_from_slurm_or_kubernetes() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                pairs
                    .iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(shard_from_env(env(&[]), None), Ok(None));
        assert_eq!(
            shard_from_env(
                env(&[
                    ("SLURM_ARRAY_TASK_ID", "5"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                    ("SLURM_ARRAY_TASK_MIN", "3")
                ]),
                None
            ),
            Ok(Some((2, 4)))
        );
        assert_eq!(
            shard_from_env(env(&[("JOB_COMPLETION_INDEX", "1")]), Some(3)),
            Ok(Some((1, 3)))
        );
        assert!(shard_from_env(env(&[("JOB_COMPLETION_INDEX", "1")]), None).is_err());
        assert_eq!(parse_shard("2/5"), Ok((2, 5)));
        assert!(parse_shard("5/5").is_err());
    }
}
