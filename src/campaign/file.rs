//! Campaign files (`campaigns/*.toml`): the vehicles, the seas, the faults and the seeds whose
//! cartesian product is the list of cases, one mission, and the criteria of a pass. Read like
//! vehicle files: unknown keys and wrong types are refused by the parser at their line and
//! column; a value that parses but cannot work is refused at its line, with its key.

use crate::config::ConfigError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::Spanned;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    pub name: Spanned<String>,
    #[serde(default)]
    pub description: String,
    /// Real time × X for the autopilot (ArduPilot's --speedup; the simulator's pace with PX4).
    #[serde(default)]
    pub speedup: Option<Spanned<f64>>,
    #[serde(rename = "vehicle")]
    pub vehicles: Vec<VehicleEntry>,
    #[serde(default)]
    pub sea: SeaAxes,
    #[serde(default)]
    pub faults: FaultAxis,
    #[serde(default)]
    pub seeds: SeedAxis,
    pub mission: MissionSection,
    #[serde(default)]
    pub criteria: CriteriaSection,
}

/// One `[[vehicle]]`: a vehicle file (or catalogue name), its autopilot and what it boots with.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleEntry {
    /// A catalogue name or a path relative to the campaign file.
    pub file: Spanned<String>,
    /// `ardupilot`, `px4` or `none` (default: as `launch` picks it from the vehicle file).
    pub autopilot: Option<Spanned<String>>,
    /// Parameters set at boot after the vehicle's own files (`launch --param`).
    #[serde(default)]
    pub params: BTreeMap<String, Spanned<f64>>,
    /// Where it starts (`--start N,E,D[,YAW]`).
    pub start: Option<Spanned<String>>,
    /// Real time × X for this vehicle's autopilot, over the campaign's.
    pub speedup: Option<Spanned<f64>>,
    /// A label for reports (default: the file's name, and the autopilot).
    pub label: Option<String>,
    /// ArduSub navigates on the DVL and acoustic fixes (`launch --dvl`).
    #[serde(default)]
    pub dvl: bool,
}

/// `[sea]`: every key is optional, and every list is one axis of the matrix.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeaAxes {
    /// Scenario files (relative to the campaign file) or catalogue names.
    #[serde(default)]
    pub scenario: Vec<Spanned<String>>,
    /// JONSWAP significant heights (m; 0 is calm).
    #[serde(default)]
    pub hs_m: Vec<Spanned<f64>>,
    /// Peak periods (s), with `hs_m`.
    #[serde(default)]
    pub tp_s: Vec<Spanned<f64>>,
    /// Where the waves come from (deg).
    #[serde(default)]
    pub waves_from_deg: Vec<Spanned<f64>>,
    /// Wind speeds (m/s).
    #[serde(default)]
    pub wind_m_s: Vec<Spanned<f64>>,
    /// Where the wind blows from (deg); without it, from where the waves come from.
    #[serde(default)]
    pub wind_from_deg: Vec<Spanned<f64>>,
    /// Current speeds (m/s), the same at every depth.
    #[serde(default)]
    pub current_m_s: Vec<Spanned<f64>>,
    /// Where the current flows toward (deg).
    #[serde(default)]
    pub current_toward_deg: Vec<Spanned<f64>>,
}

/// `[faults]`: sets of `--fault` specs, each set one case of this axis (`[]`: no fault).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultAxis {
    #[serde(default)]
    pub sets: Vec<Vec<Spanned<String>>>,
}

/// `[seeds]`: `count = N` (seeds 1..=N) or `list = [...]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedAxis {
    pub count: Option<Spanned<u64>>,
    pub list: Option<Spanned<Vec<u64>>>,
}

/// `[mission]`: one mission for every case.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSection {
    /// The mode to arm in and fly the phases in (with an autopilot).
    pub mode: Option<Spanned<String>>,
    /// Waypoints as north, east metres from the vehicle's home.
    pub waypoints_ne_m: Option<Spanned<Vec<[f64; 2]>>>,
    /// Waypoints as latitude, longitude (deg).
    pub waypoints: Option<Spanned<Vec<[f64; 2]>>>,
    /// A QGroundControl `.plan` or WPL 110 `.waypoints` file, relative to the campaign file.
    pub file: Option<Spanned<String>>,
    /// Stick phases, `NAME:SECONDS:F,L,V,Y` (after the mission).
    #[serde(default)]
    pub phases: Vec<Spanned<String>>,
    /// Start the mission at this time of the autopilot's clock (s), not sooner.
    pub mission_at_s: Option<Spanned<f64>>,
    /// Autopilot seconds the mission may take before the pilot gives up on it.
    pub mission_timeout_s: Option<Spanned<f64>>,
    /// PX4: fly the phases in OFFBOARD.
    #[serde(default)]
    pub offboard: bool,
    /// Open loop (`autopilot = "none"`): how long, and the commands (`simulate --set`).
    pub duration_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub set: Vec<Spanned<String>>,
    /// Wall-clock seconds a case may take before it is stopped and called an error.
    pub time_limit_s: Option<Spanned<f64>>,
}

/// `[criteria]`: each present key is one criterion, each giving a number and a verdict.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriteriaSection {
    /// Every waypoint reported reached and passed within this distance (m).
    pub waypoints_within_m: Option<Spanned<f64>>,
    /// The track's largest distance from the route (m).
    pub cross_track_max_m: Option<Spanned<f64>>,
    /// The track's rms distance from the route (m).
    pub cross_track_rms_m: Option<Spanned<f64>>,
    /// The heading's rms error from each leg's bearing over its straight part, worst leg (deg).
    pub heading_rms_deg: Option<Spanned<f64>>,
    /// A depth band (m) held for `depth_band_for_s` seconds in a row.
    pub depth_band_m: Option<Spanned<[f64; 2]>>,
    pub depth_band_for_s: Option<Spanned<f64>>,
    /// Position held within this radius of its mean (m) for `hold_for_s`, from 5 s into the
    /// phase `hold_phase` (default: the last phase).
    pub hold_within_m: Option<Spanned<f64>>,
    pub hold_for_s: Option<Spanned<f64>>,
    pub hold_phase: Option<Spanned<String>>,
    /// The mission's time on the autopilot's clock (s).
    pub mission_time_limit_s: Option<Spanned<f64>>,
    /// Energy drawn from the battery over the case (Wh).
    pub energy_wh_max: Option<Spanned<f64>>,
    /// No numerical blow-up (default on).
    pub no_blow_up: Option<bool>,
    /// No failsafe said by the autopilot (default on).
    pub no_failsafe: Option<bool>,
}

/// Where a campaign's relative paths are read from.
#[derive(Debug, Clone)]
pub struct Source {
    pub path: PathBuf,
    pub text: String,
}

impl Source {
    /// An error at a value's place in the file.
    pub fn at<T>(&self, value: &Spanned<T>, key: &str, reason: impl Into<String>) -> ConfigError {
        ConfigError::At {
            path: self.path.clone(),
            line: crate::faults::line_of(&self.text, value.span().start),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    /// A path in the file, relative to it (a catalogue name stays a name).
    pub fn relative(&self, name: &str) -> PathBuf {
        let p = Path::new(name);
        if p.is_absolute() || p.components().count() == 1 {
            // A bare name: a file beside the campaign if there is one, else the catalogue's.
            let beside = self.path.parent().unwrap_or(Path::new(".")).join(p);
            if p.components().count() == 1 && !beside.is_file() {
                return p.to_path_buf();
            }
            return if p.is_absolute() {
                p.to_path_buf()
            } else {
                beside
            };
        }
        self.path.parent().unwrap_or(Path::new(".")).join(p)
    }
}

/// Reads a campaign file (schema only; [`super::Campaign::from_file`] validates it).
pub fn read(path: &Path) -> Result<(CampaignFile, Source), ConfigError> {
    let text = crate::catalogue::read(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let file: CampaignFile = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })?;
    Ok((
        file,
        Source {
            path: path.to_path_buf(),
            text,
        },
    ))
}
