//! The run directory and its `run.json`: what ran (marine-sitl's version, the vehicle file and
//! its hash, every process's command line and the environment it was given, seeds, ports),
//! when, and how it ended — so that a folder sent to a colleague says what it holds.

use serde::Serialize;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

#[derive(Debug, Clone, Serialize)]
pub struct RunRecord {
    pub marine_sitl: Build,
    pub vehicle: VehicleRecord,
    pub autopilot: Option<AutopilotRecord>,
    /// The simulator's part, as the `marine-sitl run` command that does the same.
    pub simulator: SimulatorRecord,
    pub processes: Vec<ProcessRecord>,
    pub seeds: BTreeMap<String, u64>,
    /// What listens or connects where (`json`, `ground_station`, …).
    pub ports: BTreeMap<String, String>,
    /// Files of the run, relative to its directory.
    pub files: BTreeMap<String, String>,
    /// Where the MAVLink signing key came from (its file, never the key), and how the
    /// autopilot got it; `null` when the run is not signed.
    pub signing: Option<String>,
    pub started: String,
    pub ready: Option<String>,
    pub ended: Option<String>,
    /// Why it ended: `SIGINT`, `SIGTERM`, `--exit-after`, the autopilot's exit, an error.
    pub exit_reason: Option<String>,
    /// CPU time (s, user + system): `simulator` is this process (the simulator and the
    /// launcher), `autopilot` every autopilot process it started and waited for.
    pub cpu_s: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Build {
    pub version: String,
    pub git: String,
}

impl Build {
    pub fn this() -> Build {
        Build {
            version: env!("CARGO_PKG_VERSION").to_string(),
            git: crate::catalogue::GIT_DESCRIPTION.to_string(),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct VehicleRecord {
    pub name: String,
    /// As given; built-in files appear as `builtin:/params/vehicles/…`.
    pub file: String,
    pub sha256: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct AutopilotRecord {
    /// `ArduSub`, `ArduPilot Rover`, `PX4`.
    pub name: String,
    /// The frame (ArduPilot) or airframe (PX4).
    pub frame: String,
    pub binary: String,
    /// The parameter files it booted with, in order, and where each came from.
    pub parameter_files: Vec<(String, String)>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SimulatorRecord {
    pub command_line: String,
    pub listening: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct ProcessRecord {
    pub name: String,
    pub command_line: String,
    pub program: String,
    pub args: Vec<String>,
    /// Only the variables we set (the rest was inherited).
    pub env: BTreeMap<String, String>,
    pub cwd: String,
    pub pid: u32,
    pub started: String,
    pub ended: Option<String>,
    pub exit: Option<String>,
}

impl RunRecord {
    /// Writes `run.json` into `dir` (again whenever something changed: the latest is kept if
    /// the launcher is killed).
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        let path = dir.join("run.json");
        let tmp = dir.join("run.json.tmp");
        std::fs::write(&tmp, text + "\n")?;
        std::fs::rename(tmp, path)
    }
}

/// CPU time (user + system, s) of this process (`self_`) or of its children it waited for.
pub fn cpu_seconds(children: bool) -> f64 {
    let who = if children {
        libc::RUSAGE_CHILDREN
    } else {
        libc::RUSAGE_SELF
    };
    // SAFETY: getrusage writes only into the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(who, &mut ru) } != 0 {
        return f64::NAN;
    }
    rusage_seconds(&ru)
}

/// User + system time of a `rusage` (s).
pub fn rusage_seconds(ru: &libc::rusage) -> f64 {
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// SHA-256 of a text, in hex.
pub fn sha256_hex(text: &str) -> String {
    let digest = Sha256::digest(text.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// `runs/20261224-051200-bluerov2` (UTC), made unique with `-2`, `-3`… if it exists.
pub fn default_run_dir(vehicle: &str, now: SystemTime) -> PathBuf {
    let base = PathBuf::from("runs").join(format!("{}-{vehicle}", compact_utc(now)));
    let mut dir = base.clone();
    let mut n = 2;
    while dir.exists() {
        dir = PathBuf::from(format!("{}-{n}", base.display()));
        n += 1;
    }
    dir
}

/// `2026-12-24T05:12:00.123Z`.
pub fn iso8601(t: SystemTime) -> String {
    let (y, mo, d, h, mi, s, ms) = civil(t);
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
}

/// `20261224-051200`.
fn compact_utc(t: SystemTime) -> String {
    let (y, mo, d, h, mi, s, _) = civil(t);
    format!("{y:04}{mo:02}{d:02}-{h:02}{mi:02}{s:02}")
}

/// UTC calendar date and time of day (the proleptic Gregorian calendar, days from the epoch as
/// in Howard Hinnant's `civil_from_days`).
fn civil(t: SystemTime) -> (i64, u32, u32, u32, u32, u32, u32) {
    let since = t.duration_since(UNIX_EPOCH).unwrap_or_default();
    let secs = since.as_secs() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        y,
        m,
        d,
        (rem / 3600) as u32,
        (rem / 60 % 60) as u32,
        (rem % 60) as u32,
        since.subsec_millis(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn dates_are_utc_calendar_dates() {
        let t = UNIX_EPOCH + Duration::from_millis(1_798_087_920_123);
        assert_eq!(iso8601(t), "2026-12-24T04:52:00.123Z");
        assert_eq!(compact_utc(t), "20261224-045200");
        assert_eq!(iso8601(UNIX_EPOCH), "1970-01-01T00:00:00.000Z");
        // 29 February of a leap year.
        let leap = UNIX_EPOCH + Duration::from_secs(951_782_400);
        assert_eq!(iso8601(leap), "2000-02-29T00:00:00.000Z");
    }

    #[test]
    fn hashes_are_sha256() {
        assert_eq!(
            sha256_hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
