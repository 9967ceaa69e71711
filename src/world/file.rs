//! World files (`worlds/*.toml`): one sea and many vehicles, each with a name, a vehicle file
//! (or catalogue name), a start pose, its link and its open-loop commands; `[[fleet]]` tables
//! make many of the same, laid out on a grid or at random in an area (seeded). Read like
//! vehicle files: unknown keys and wrong types refused at their line, a value that cannot work
//! refused at its line with its key.

use crate::config::ConfigError;
use crate::start::Start;
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    pub name: Spanned<String>,
    #[serde(default)]
    pub description: String,
    /// The sea every vehicle is in: a scenario file (relative to the world file) or a
    /// catalogue name. Its `[start]` is not used (each vehicle has its own).
    pub scenario: Option<Spanned<String>>,
    /// The seafloor's depth for every vehicle (m), over their files' own.
    pub seafloor_depth_m: Option<Spanned<f64>>,
    #[serde(default, rename = "vehicle")]
    pub vehicles: Vec<VehicleEntry>,
    #[serde(default)]
    pub fleet: Vec<FleetEntry>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleEntry {
    pub name: Spanned<String>,
    pub file: Spanned<String>,
    /// `N,E,D[,YAW_DEG]`, at rest as `--start` places a vehicle (default: the file's).
    pub start: Option<Spanned<String>>,
    /// `ardupilot:N` (ArduPilot instance N: JSON on 9002 + 10·N), `px4:N` (PX4 instance N:
    /// TCP 4560 + N), `mavlink:…` (as `run --link`), or `none` (open loop, the default).
    pub link: Option<Spanned<String>>,
    /// Open-loop commands, `ACTUATOR=VALUE[@T0:T1]` as `simulate --set`.
    #[serde(default)]
    pub set: Vec<Spanned<String>>,
    /// Its autopilot navigates on the vehicle's DVL and acoustic positioning (as `launch
    /// --dvl`): ArduSub through the side channel to its SERIAL1, PX4 on ODOMETRY.
    #[serde(default)]
    pub dvl: bool,
    /// Autopilot parameters at boot, `NAME=VALUE` (as `launch --param`).
    #[serde(default)]
    pub params: Vec<String>,
    /// The vehicle's acoustic positioning (`[sensors.acoustic]`) from an array on another
    /// vehicle of the world, instead of its file's fixed topside.
    pub acoustic_topside: Option<Spanned<TopsideEntry>>,
}

/// An acoustic array on a vehicle: where on it, and how well that vehicle knows its pose.
/// The defaults are a survey boat's with an RTK-less GNSS and a MEMS motion sensor.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopsideEntry {
    /// The vehicle carrying the array (a name of this world).
    pub vehicle: String,
    /// The array on it (m, FRD from its CO): a pole over the side, below the hull.
    #[serde(default = "d_lever")]
    pub lever_arm_m: [f64; 3],
    /// Its GNSS's horizontal error, 1σ per axis (m), wandering over `gnss_correlation_s`.
    #[serde(default = "d_gnss")]
    pub gnss_noise_m: f64,
    #[serde(default = "d_gnss_tau")]
    pub gnss_correlation_s: f64,
    /// Its heading's error, 1σ (deg).
    #[serde(default = "d_heading")]
    pub heading_noise_deg: f64,
    /// Its roll's and pitch's error, 1σ (deg).
    #[serde(default = "d_attitude")]
    pub attitude_noise_deg: f64,
    /// How late its motion sensor's attitude is (s).
    #[serde(default = "d_lag")]
    pub motion_lag_s: f64,
    /// The acoustic bearing's error, 1σ (deg): about 1 % of the range.
    #[serde(default = "d_bearing")]
    pub bearing_noise_deg: f64,
}

fn d_lever() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}
fn d_gnss() -> f64 {
    0.5
}
fn d_gnss_tau() -> f64 {
    60.0
}
fn d_heading() -> f64 {
    0.5
}
fn d_attitude() -> f64 {
    0.2
}
fn d_lag() -> f64 {
    0.05
}
fn d_bearing() -> f64 {
    0.5
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetEntry {
    /// The members are `<name>-0000`, `<name>-0001`, …
    pub name: Spanned<String>,
    pub file: Spanned<String>,
    pub count: Spanned<usize>,
    /// `grid` (rows along east, `spacing_m` apart) or `random` (uniform in `area_m`, at least
    /// `spacing_m` apart if given).
    pub layout: Spanned<String>,
    pub spacing_m: Option<Spanned<f64>>,
    /// North and east extent of the random layout (m), from `origin_ne_m`.
    pub area_m: Option<Spanned<[f64; 2]>>,
    /// Where the layout starts (m north, east of home).
    #[serde(default)]
    pub origin_ne_m: [f64; 2],
    /// Every member's heading (deg); random layouts draw one if absent.
    pub heading_deg: Option<f64>,
    /// The random layout's seed.
    #[serde(default = "one")]
    pub seed: u64,
    #[serde(default)]
    pub set: Vec<Spanned<String>>,
}

fn one() -> u64 {
    1
}

/// Draws for one member of a random layout before its area is called too small.
const RANDOM_TRIES: u32 = 10_000;

/// How a vehicle of the world is driven.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkChoice {
    None,
    ArduPilot {
        instance: u16,
    },
    Px4 {
        instance: u16,
    },
    /// As `run --link mavlink:…`.
    Mavlink(String),
}

/// One vehicle of the world, resolved.
#[derive(Debug, Clone)]
pub struct CraftSpec {
    pub name: String,
    pub file: PathBuf,
    pub start: Option<Start>,
    pub link: LinkChoice,
    pub set: Vec<String>,
    pub dvl: bool,
    pub params: Vec<String>,
    /// Its acoustic array on another vehicle (that vehicle's index).
    pub acoustic_topside: Option<(usize, TopsideEntry)>,
}

/// A world file, validated.
#[derive(Debug, Clone)]
pub struct WorldSpec {
    pub name: String,
    pub path: PathBuf,
    pub scenario: Option<PathBuf>,
    pub seafloor_depth_m: Option<f64>,
    pub crafts: Vec<CraftSpec>,
}

struct Src<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Src<'_> {
    fn at<T>(&self, v: &Spanned<T>, key: &str, reason: impl Into<String>) -> ConfigError {
        ConfigError::At {
            path: self.path.to_path_buf(),
            line: crate::faults::line_of(self.text, v.span().start),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    /// A file beside the world file, or a catalogue name.
    fn relative(&self, name: &str) -> PathBuf {
        let p = Path::new(name);
        let beside = self.path.parent().unwrap_or(Path::new(".")).join(p);
        if p.is_absolute() || (p.components().count() == 1 && !beside.is_file()) {
            p.to_path_buf()
        } else {
            beside
        }
    }
}

fn parse_link(text: &str) -> Result<LinkChoice, String> {
    let instance = |n: &str| {
        n.parse::<u16>()
            .map_err(|_| format!("`{text}`: `{n}` is not an instance number"))
    };
    match text.split_once(':') {
        None if text == "none" => Ok(LinkChoice::None),
        Some(("ardupilot", n)) => Ok(LinkChoice::ArduPilot {
            instance: instance(n)?,
        }),
        Some(("px4", n)) => Ok(LinkChoice::Px4 {
            instance: instance(n)?,
        }),
        Some(("mavlink", _)) => Ok(LinkChoice::Mavlink(text.to_string())),
        _ => Err(format!(
            "`{text}`: expected none, ardupilot:N, px4:N or mavlink:…"
        )),
    }
}

/// Reads and validates a world file.
pub fn read(path: &Path) -> Result<WorldSpec, ConfigError> {
    let text = crate::catalogue::read(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let f: WorldFile = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let src = Src { path, text: &text };
    let scenario = match &f.scenario {
        None => None,
        Some(s) => {
            let p = crate::catalogue::scenario(&src.relative(s.get_ref()));
            crate::scenario::load(&p).map_err(|e| src.at(s, "scenario", e.to_string()))?;
            Some(p)
        }
    };
    let seafloor_depth_m = match &f.seafloor_depth_m {
        Some(d) if !(d.get_ref().is_finite() && *d.get_ref() > 0.0) => {
            return Err(src.at(d, "seafloor_depth_m", "must be a positive depth"))
        }
        d => d.as_ref().map(|d| *d.get_ref()),
    };
    let mut crafts: Vec<CraftSpec> = Vec::new();
    let mut names = std::collections::HashSet::new();
    let mut taken = |name: &Spanned<String>, key: &str| {
        let n = name.get_ref();
        let good = !n.is_empty()
            && n.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !good {
            return Err(src.at(
                name,
                key,
                format!("`{n}`: a name is letters, digits, - and _"),
            ));
        }
        if !names.insert(n.clone()) {
            return Err(src.at(
                name,
                key,
                format!("`{n}`: two vehicles of the world share this name"),
            ));
        }
        Ok(())
    };
    for (k, v) in f.vehicles.iter().enumerate() {
        let key = |s: &str| format!("vehicle[{k}].{s}");
        taken(&v.name, &key("name"))?;
        let file = crate::catalogue::vehicle(&src.relative(v.file.get_ref()));
        let start = match &v.start {
            None => None,
            Some(s) => Some(
                s.get_ref()
                    .parse::<Start>()
                    .map_err(|e| src.at(s, &key("start"), e))?,
            ),
        };
        let link = match &v.link {
            None => LinkChoice::None,
            Some(l) => parse_link(l.get_ref()).map_err(|e| src.at(l, &key("link"), e))?,
        };
        crafts.push(CraftSpec {
            name: v.name.get_ref().clone(),
            file,
            start,
            link,
            set: v.set.iter().map(|s| s.get_ref().clone()).collect(),
            dvl: v.dvl,
            params: v.params.clone(),
            acoustic_topside: None,
        });
    }
    for (k, fl) in f.fleet.iter().enumerate() {
        let key = |s: &str| format!("fleet[{k}].{s}");
        let n = *fl.count.get_ref();
        if n == 0 || n > 100_000 {
            return Err(src.at(&fl.count, &key("count"), "from 1 to 100000"));
        }
        let file = crate::catalogue::vehicle(&src.relative(fl.file.get_ref()));
        let positions: Vec<(f64, f64, f64)> = match fl.layout.get_ref().as_str() {
            "grid" => {
                let Some(s) = &fl.spacing_m else {
                    return Err(src.at(&fl.layout, &key("spacing_m"), "a grid needs its spacing"));
                };
                let spacing = *s.get_ref();
                if !(spacing.is_finite() && spacing > 0.0) {
                    return Err(src.at(s, &key("spacing_m"), "must be positive"));
                }
                let side = (n as f64).sqrt().ceil() as usize;
                (0..n)
                    .map(|i| {
                        (
                            fl.origin_ne_m[0] + (i / side) as f64 * spacing,
                            fl.origin_ne_m[1] + (i % side) as f64 * spacing,
                            fl.heading_deg.unwrap_or(0.0),
                        )
                    })
                    .collect()
            }
            "random" => {
                let Some(a) = &fl.area_m else {
                    return Err(src.at(
                        &fl.layout,
                        &key("area_m"),
                        "a random layout needs its area",
                    ));
                };
                let [an, ae] = *a.get_ref();
                if !(an.is_finite() && ae.is_finite() && an > 0.0 && ae > 0.0) {
                    return Err(src.at(a, &key("area_m"), "must be two positive extents"));
                }
                // spacing_m, if given, is the least distance between members: draws nearer
                // than that to one already placed are drawn again.
                let least = match &fl.spacing_m {
                    Some(sp) if !(sp.get_ref().is_finite() && *sp.get_ref() >= 0.0) => {
                        return Err(src.at(sp, &key("spacing_m"), "must be 0 or more"));
                    }
                    Some(sp) => *sp.get_ref(),
                    None => 0.0,
                };
                let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(fl.seed);
                let mut placed: Vec<(f64, f64, f64)> = Vec::with_capacity(n);
                while placed.len() < n {
                    let mut tries = 0;
                    let (north, east) = loop {
                        let north = fl.origin_ne_m[0] + rng.random::<f64>() * an;
                        let east = fl.origin_ne_m[1] + rng.random::<f64>() * ae;
                        if placed
                            .iter()
                            .all(|(pn, pe, _)| (pn - north).hypot(pe - east) >= least)
                        {
                            break (north, east);
                        }
                        tries += 1;
                        if tries == RANDOM_TRIES {
                            return Err(src.at(
                                a,
                                &key("area_m"),
                                format!(
                                    "{n} vehicles {least} m apart do not fit in {an} × {ae} m (placed {} of them)",
                                    placed.len()
                                ),
                            ));
                        }
                    };
                    let heading = fl
                        .heading_deg
                        .unwrap_or_else(|| rng.random::<f64>() * 360.0);
                    placed.push((north, east, heading));
                }
                placed
            }
            other => {
                return Err(src.at(
                    &fl.layout,
                    &key("layout"),
                    format!("`{other}`: expected grid or random"),
                ))
            }
        };
        let width = (n - 1).to_string().len().max(4);
        for (i, (north, east, heading)) in positions.into_iter().enumerate() {
            let name = format!("{}-{i:0width$}", fl.name.get_ref());
            let spanned = Spanned::new(fl.name.span(), name.clone());
            taken(&spanned, &key("name"))?;
            crafts.push(CraftSpec {
                name,
                file: file.clone(),
                start: Some(Start {
                    north,
                    east,
                    down: 0.0,
                    yaw_deg: Some(heading),
                }),
                link: LinkChoice::None,
                set: fl.set.iter().map(|s| s.get_ref().clone()).collect(),
                dvl: false,
                params: Vec::new(),
                acoustic_topside: None,
            });
        }
    }
    if crafts.is_empty() {
        return Err(src.at(
            &f.name,
            "vehicle",
            "a world needs at least one [[vehicle]] or [[fleet]]",
        ));
    }
    for (k, v) in f.vehicles.iter().enumerate() {
        let Some(t) = &v.acoustic_topside else {
            continue;
        };
        let key = format!("vehicle[{k}].acoustic_topside.vehicle");
        let entry = t.get_ref();
        let Some(on) = crafts.iter().position(|c| c.name == entry.vehicle) else {
            return Err(src.at(
                t,
                &key,
                format!(
                    "`{}`: no vehicle of this world has that name",
                    entry.vehicle
                ),
            ));
        };
        if on == k {
            return Err(src.at(t, &key, "a vehicle cannot carry its own topside array"));
        }
        let finite = entry.lever_arm_m.iter().all(|x| x.is_finite())
            && [
                entry.gnss_noise_m,
                entry.gnss_correlation_s,
                entry.heading_noise_deg,
                entry.attitude_noise_deg,
                entry.motion_lag_s,
                entry.bearing_noise_deg,
            ]
            .iter()
            .all(|x| x.is_finite() && *x >= 0.0);
        if !finite {
            return Err(src.at(
                t,
                &format!("vehicle[{k}].acoustic_topside"),
                "the lever arm must be finite and the errors zero or positive",
            ));
        }
        crafts[k].acoustic_topside = Some((on, entry.clone()));
    }
    Ok(WorldSpec {
        name: f.name.get_ref().clone(),
        path: path.to_path_buf(),
        scenario,
        seafloor_depth_m,
        crafts,
    })
}
