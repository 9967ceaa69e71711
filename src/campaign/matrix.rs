//! A campaign validated, and its cases: the cartesian product of its axes in a fixed order
//! (vehicle, scenario, Hs, Tp, wave direction, wind speed, wind direction, current speed,
//! current direction, fault set, seed — the seed varying fastest), numbered from 0. The same
//! file gives the same numbered list on every machine, which is what sharding rests on.

use super::file::{read, CampaignFile, CriteriaSection, Source};
use crate::config::ConfigError;
use crate::math::{GeoPoint, LocalFrame};
use crate::pilot::{Phase, Waypoint};
use nalgebra::Vector3;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Which autopilot flies a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AutopilotKind {
    ArduPilot,
    Px4,
    None,
}

/// A vehicle of the campaign, resolved.
#[derive(Debug, Clone, Serialize)]
pub struct VehicleCase {
    pub label: String,
    /// As `launch` and `simulate` take it: a path, or a catalogue name.
    pub file: PathBuf,
    pub autopilot: AutopilotKind,
    pub params: Vec<(String, f64)>,
    pub start: Option<String>,
    pub speedup: f64,
    /// `launch --dvl`.
    pub dvl: bool,
    #[serde(skip)]
    pub home: GeoPoint,
    /// ArduSub, Rover or PX4, and whether it is PX4's UUV.
    #[serde(skip)]
    pub flavour: Option<crate::pilot::Flavour>,
}

/// One sea of the matrix; `None` where the campaign leaves an axis out.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Sea {
    pub scenario: Option<String>,
    pub hs_m: Option<f64>,
    pub tp_s: Option<f64>,
    pub waves_from_deg: Option<f64>,
    pub wind_m_s: Option<f64>,
    pub wind_from_deg: Option<f64>,
    pub current_m_s: Option<f64>,
    pub current_toward_deg: Option<f64>,
}

impl Sea {
    /// `hs 1.0 m, from 120°, wind 6 m/s` — for tables and labels.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(s) = &self.scenario {
            // The scenario's name, not where it was read from.
            let name = Path::new(s)
                .file_stem()
                .map_or(s.clone(), |n| n.to_string_lossy().into_owned());
            parts.push(name);
        }
        if let Some(h) = self.hs_m {
            parts.push(format!("Hs {h} m"));
        }
        if let Some(t) = self.tp_s {
            parts.push(format!("Tp {t} s"));
        }
        if let Some(d) = self.waves_from_deg {
            parts.push(format!("waves from {d}°"));
        }
        if let Some(w) = self.wind_m_s {
            parts.push(format!("wind {w} m/s"));
        }
        if let Some(d) = self.wind_from_deg {
            parts.push(format!("from {d}°"));
        }
        if let Some(c) = self.current_m_s {
            parts.push(format!("current {c} m/s"));
        }
        if let Some(d) = self.current_toward_deg {
            parts.push(format!("toward {d}°"));
        }
        if parts.is_empty() {
            "the vehicle's own".into()
        } else {
            parts.join(", ")
        }
    }
}

/// What every case flies.
#[derive(Debug, Clone, Serialize)]
pub struct Mission {
    pub mode: Option<String>,
    /// North, east metres from home (resolved per vehicle into waypoints).
    pub route_ne_m: Vec<[f64; 2]>,
    pub phases: Vec<String>,
    pub mission_at_s: Option<f64>,
    pub mission_timeout_s: f64,
    pub offboard: bool,
    pub duration_s: Option<f64>,
    pub set: Vec<String>,
    pub time_limit_s: f64,
}

#[derive(Debug, Clone)]
pub struct Campaign {
    pub name: String,
    pub description: String,
    pub path: PathBuf,
    pub vehicles: Vec<VehicleCase>,
    pub seas: Vec<Sea>,
    pub fault_sets: Vec<Vec<String>>,
    pub seeds: Vec<u64>,
    pub mission: Mission,
    pub criteria: CriteriaSection,
    /// Where the file names each criterion's key, for errors; the text for line numbers.
    pub source: Source,
}

/// One case: an index into the product, and what it holds.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    pub index: usize,
    /// `0042`: the index, zero-padded to the count's width.
    pub id: String,
    pub vehicle: usize,
    pub sea: Sea,
    pub faults: Vec<String>,
    pub seed: u64,
}

/// The vehicle's route as waypoints.
pub fn waypoints(route_ne_m: &[[f64; 2]], home: &GeoPoint) -> Vec<Waypoint> {
    let frame = LocalFrame::new(*home);
    route_ne_m
        .iter()
        .map(|[n, e]| {
            let p = frame.ned_to_geo(&Vector3::new(*n, *e, 0.0));
            Waypoint {
                lat_deg: p.lat_deg,
                lon_deg: p.lon_deg,
            }
        })
        .collect()
}

impl Campaign {
    /// Reads and validates a campaign file.
    pub fn from_file(path: &Path) -> Result<Campaign, ConfigError> {
        let (file, source) = read(path)?;
        Self::validate(file, source)
    }

    fn validate(f: CampaignFile, src: Source) -> Result<Campaign, ConfigError> {
        let positive = |v: &toml::Spanned<f64>, key: &str| -> Result<f64, ConfigError> {
            let x = *v.get_ref();
            if x.is_finite() && x > 0.0 {
                Ok(x)
            } else {
                Err(src.at(v, key, format!("must be a positive number, got {x}")))
            }
        };
        let campaign_speedup = f
            .speedup
            .as_ref()
            .map(|s| positive(s, "speedup"))
            .transpose()?;
        if f.vehicles.is_empty() {
            return Err(src.at(
                &f.name,
                "vehicle",
                "a campaign needs at least one [[vehicle]]",
            ));
        }
        let mut vehicles = Vec::new();
        for (k, v) in f.vehicles.iter().enumerate() {
            let key = |name: &str| format!("vehicle[{k}].{name}");
            let file = src.relative(v.file.get_ref());
            let resolved = crate::catalogue::vehicle(&file);
            let vehicle = crate::config::load_vehicle(&resolved)
                .map_err(|e| src.at(&v.file, &key("file"), e.to_string()))?;
            let autopilot = match v.autopilot.as_ref().map(|a| a.get_ref().as_str()) {
                Some("ardupilot") => AutopilotKind::ArduPilot,
                Some("px4") => AutopilotKind::Px4,
                Some("none") => AutopilotKind::None,
                Some(other) => {
                    return Err(src.at(
                        v.autopilot.as_ref().expect("some"),
                        &key("autopilot"),
                        format!("`{other}`: expected ardupilot, px4 or none"),
                    ))
                }
                None if vehicle.autopilots.ardupilot.is_some() => AutopilotKind::ArduPilot,
                None if vehicle.autopilots.px4.is_some() => AutopilotKind::Px4,
                None => AutopilotKind::None,
            };
            let flavour = match autopilot {
                AutopilotKind::ArduPilot => {
                    let setup = vehicle.autopilots.ardupilot.as_ref().ok_or_else(|| {
                        src.at(
                            &v.file,
                            &key("autopilot"),
                            "its [ardupilot] names no binary",
                        )
                    })?;
                    Some(match setup.binary {
                        crate::config::schema::ArduPilotBinary::Ardusub => {
                            crate::pilot::Flavour::ArduSub
                        }
                        crate::config::schema::ArduPilotBinary::Ardurover => {
                            crate::pilot::Flavour::Rover
                        }
                    })
                }
                AutopilotKind::Px4 => {
                    let setup = vehicle.autopilots.px4.as_ref().ok_or_else(|| {
                        src.at(&v.file, &key("autopilot"), "its [px4] names no airframe")
                    })?;
                    Some(crate::pilot::Flavour::Px4 {
                        uuv: setup.airframe == 1022,
                    })
                }
                AutopilotKind::None => None,
            };
            let mut params = Vec::new();
            for (name, value) in &v.params {
                let text = format!("{name}={}", value.get_ref());
                crate::launch::autopilot::parse_param(&text)
                    .map_err(|e| src.at(value, &key(&format!("params.{name}")), e))?;
                params.push((name.clone(), *value.get_ref()));
            }
            if let Some(s) = &v.start {
                s.get_ref()
                    .parse::<crate::start::Start>()
                    .map_err(|e| src.at(s, &key("start"), e))?;
            }
            if v.dvl && (vehicle.sensors.dvl.is_none() || autopilot == AutopilotKind::None) {
                return Err(src.at(
                    &v.file,
                    &key("dvl"),
                    "needs an autopilot and a vehicle file with [sensors.dvl]",
                ));
            }
            let windy = f.sea.wind_m_s.iter().any(|w| *w.get_ref() > 0.0);
            if let crate::vehicle::Dynamics::Marine(b) = &vehicle.dynamics {
                let surface = matches!(b.restoring, crate::physics::Restoring::Surface { .. });
                if windy && surface && b.wind_load.is_none() {
                    return Err(src.at(
                        &v.file,
                        &key("file"),
                        "the sea has wind, and this craft has no [wind] section (areas and coefficients)",
                    ));
                }
            }
            let speedup = match &v.speedup {
                Some(s) => positive(s, &key("speedup"))?,
                // In lockstep ArduPilot runs as fast as it can at any speed-up; PX4 is paced
                // in real time × the speed-up, which the interop matrix proved at 2.
                None => campaign_speedup.unwrap_or(match autopilot {
                    AutopilotKind::Px4 => 2.0,
                    _ => 5.0,
                }),
            };
            let stem = resolved.file_stem().map_or_else(
                || v.file.get_ref().clone(),
                |s| s.to_string_lossy().into_owned(),
            );
            let label = v.label.clone().unwrap_or_else(|| match autopilot {
                AutopilotKind::ArduPilot => format!("{stem} (ArduPilot)"),
                AutopilotKind::Px4 => format!("{stem} (PX4)"),
                AutopilotKind::None => format!("{stem} (open loop)"),
            });
            vehicles.push(VehicleCase {
                label,
                file: resolved,
                autopilot,
                params,
                start: v.start.as_ref().map(|s| s.get_ref().clone()),
                speedup,
                dvl: v.dvl,
                home: vehicle.home,
                flavour,
            });
        }

        let seas = sea_axes(&f, &src)?;

        let mut fault_sets = Vec::new();
        for (k, set) in f.faults.sets.iter().enumerate() {
            let mut specs = Vec::new();
            for spec in set {
                // Checked against each vehicle's actuators: a name one of them lacks is refused.
                for v in &vehicles {
                    let vehicle = crate::config::load_vehicle(&v.file)
                        .map_err(|e| src.at(spec, "faults.sets", e.to_string()))?;
                    let names: Vec<&str> =
                        vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
                    crate::faults::parse_fault(spec.get_ref(), &names).map_err(|e| {
                        src.at(
                            spec,
                            &format!("faults.sets[{k}]"),
                            format!("{}: {e}", v.label),
                        )
                    })?;
                }
                specs.push(spec.get_ref().clone());
            }
            fault_sets.push(specs);
        }
        if fault_sets.is_empty() {
            fault_sets.push(Vec::new());
        }

        let seeds = match (&f.seeds.count, &f.seeds.list) {
            (Some(c), None) => {
                let n = *c.get_ref();
                if n == 0 {
                    return Err(src.at(c, "seeds.count", "must be at least 1"));
                }
                (1..=n).collect()
            }
            (None, Some(l)) if !l.get_ref().is_empty() => l.get_ref().clone(),
            (None, Some(l)) => return Err(src.at(l, "seeds.list", "must not be empty")),
            (Some(c), Some(_)) => return Err(src.at(c, "seeds", "give count or list, not both")),
            (None, None) => vec![1],
        };

        let m = &f.mission;
        let open_loop = vehicles.iter().any(|v| v.autopilot == AutopilotKind::None);
        let flown = vehicles.iter().any(|v| v.autopilot != AutopilotKind::None);
        let route_ne_m = match (&m.waypoints_ne_m, &m.waypoints, &m.file) {
            (Some(ne), None, None) => ne.get_ref().clone(),
            (None, Some(ll), None) => {
                // Lat/lon, as north-east of each vehicle's home later: kept in NE of the first
                // vehicle's home, the same point on Earth for every vehicle sharing it.
                let frame = LocalFrame::new(vehicles[0].home);
                ll.get_ref()
                    .iter()
                    .map(|[lat, lon]| {
                        let p = frame.geo_to_ned(&GeoPoint {
                            lat_deg: *lat,
                            lon_deg: *lon,
                            alt_m: 0.0,
                        });
                        [p.x, p.y]
                    })
                    .collect()
            }
            (None, None, Some(file)) => {
                let path = src.relative(file.get_ref());
                let wps = crate::pilot::plan::read_mission(&path)
                    .map_err(|e| src.at(file, "mission.file", e))?;
                let frame = LocalFrame::new(vehicles[0].home);
                wps.iter()
                    .map(|w| {
                        let p = frame.geo_to_ned(&GeoPoint {
                            lat_deg: w.lat_deg,
                            lon_deg: w.lon_deg,
                            alt_m: 0.0,
                        });
                        [p.x, p.y]
                    })
                    .collect()
            }
            (None, None, None) => Vec::new(),
            _ => {
                return Err(src.at(
                    &f.name,
                    "mission",
                    "give one of waypoints_ne_m, waypoints or file",
                ))
            }
        };
        for p in &m.phases {
            Phase::parse(p.get_ref()).map_err(|e| src.at(p, "mission.phases", e))?;
        }
        let mode = m.mode.as_ref().map(|s| s.get_ref().clone());
        if flown {
            let Some(mode_value) = &m.mode else {
                return Err(src.at(
                    &f.name,
                    "mission.mode",
                    "an autopilot needs the mode to arm in",
                ));
            };
            for v in vehicles.iter().filter(|v| v.flavour.is_some()) {
                let fl = v.flavour.expect("filtered");
                fl.mode(mode_value.get_ref())
                    .map_err(|e| src.at(mode_value, "mission.mode", format!("{}: {e}", v.label)))?;
                for p in &m.phases {
                    if let Some(name) = Phase::parse(p.get_ref()).ok().and_then(|p| p.mode) {
                        fl.mode(&name).map_err(|e| {
                            src.at(p, "mission.phases", format!("{}: {e}", v.label))
                        })?;
                    }
                }
            }
            if route_ne_m.is_empty() && m.phases.is_empty() {
                return Err(src.at(
                    &f.name,
                    "mission",
                    "nothing to fly: give waypoints or phases",
                ));
            }
        }
        let duration_s = m
            .duration_s
            .as_ref()
            .map(|d| positive(d, "mission.duration_s"))
            .transpose()?;
        if open_loop && duration_s.is_none() {
            return Err(src.at(
                &f.name,
                "mission.duration_s",
                "an open-loop vehicle (autopilot = \"none\") needs a duration",
            ));
        }
        for s in &m.set {
            if !s.get_ref().contains('=') {
                return Err(src.at(
                    s,
                    "mission.set",
                    "expected NAME=VALUE[@T0:T1], as simulate --set",
                ));
            }
        }
        let time_limit_s = m
            .time_limit_s
            .as_ref()
            .map(|t| positive(t, "mission.time_limit_s"))
            .transpose()?
            .unwrap_or(900.0);
        let mission_timeout_s = m
            .mission_timeout_s
            .as_ref()
            .map(|t| positive(t, "mission.mission_timeout_s"))
            .transpose()?
            .unwrap_or(600.0);
        let criteria = f.criteria.clone();
        check_criteria(&criteria, &src, !route_ne_m.is_empty())?;
        Ok(Campaign {
            name: f.name.get_ref().clone(),
            description: f.description.clone(),
            path: src.path.clone(),
            vehicles,
            seas,
            fault_sets,
            seeds,
            mission: Mission {
                mode,
                route_ne_m,
                phases: m.phases.iter().map(|p| p.get_ref().clone()).collect(),
                mission_at_s: m.mission_at_s.as_ref().map(|t| *t.get_ref()),
                mission_timeout_s,
                offboard: m.offboard,
                duration_s,
                set: m.set.iter().map(|s| s.get_ref().clone()).collect(),
                time_limit_s,
            },
            criteria,
            source: src,
        })
    }

    /// How many cases the product has.
    pub fn count(&self) -> usize {
        self.vehicles.len() * self.seas.len() * self.fault_sets.len() * self.seeds.len()
    }

    /// Every case, numbered in the product's order.
    pub fn cases(&self) -> Vec<Case> {
        let width = self.count().saturating_sub(1).to_string().len().max(4);
        let mut out = Vec::with_capacity(self.count());
        for v in 0..self.vehicles.len() {
            for sea in &self.seas {
                for faults in &self.fault_sets {
                    for &seed in &self.seeds {
                        let index = out.len();
                        out.push(Case {
                            index,
                            id: format!("{index:0width$}"),
                            vehicle: v,
                            sea: sea.clone(),
                            faults: faults.clone(),
                            seed,
                        });
                    }
                }
            }
        }
        out
    }
}

/// The seas: the product of every axis `[sea]` gives, in a fixed order.
fn sea_axes(f: &CampaignFile, src: &Source) -> Result<Vec<Sea>, ConfigError> {
    let s = &f.sea;
    let nonneg =
        |vals: &[toml::Spanned<f64>], key: &str| -> Result<Vec<Option<f64>>, ConfigError> {
            if vals.is_empty() {
                return Ok(vec![None]);
            }
            vals.iter()
                .map(|v| {
                    let x = *v.get_ref();
                    if x.is_finite() && x >= 0.0 {
                        Ok(Some(x))
                    } else {
                        Err(src.at(
                            v,
                            &format!("sea.{key}"),
                            format!("must be zero or positive, got {x}"),
                        ))
                    }
                })
                .collect()
        };
    let angles =
        |vals: &[toml::Spanned<f64>], key: &str| -> Result<Vec<Option<f64>>, ConfigError> {
            if vals.is_empty() {
                return Ok(vec![None]);
            }
            vals.iter()
                .map(|v| {
                    let x = *v.get_ref();
                    if x.is_finite() {
                        Ok(Some(x))
                    } else {
                        Err(src.at(v, &format!("sea.{key}"), "must be a number of degrees"))
                    }
                })
                .collect()
        };
    let mut scenarios: Vec<Option<String>> = Vec::new();
    for sc in &s.scenario {
        let path = src.relative(sc.get_ref());
        let resolved = crate::catalogue::scenario(&path);
        crate::scenario::load(&resolved).map_err(|e| src.at(sc, "sea.scenario", e.to_string()))?;
        scenarios.push(Some(resolved.display().to_string()));
    }
    if scenarios.is_empty() {
        scenarios.push(None);
    }
    let hs = nonneg(&s.hs_m, "hs_m")?;
    let tp = nonneg(&s.tp_s, "tp_s")?;
    if s.hs_m.iter().any(|h| *h.get_ref() > 0.0) && s.tp_s.is_empty() {
        return Err(src.at(
            &s.hs_m[0],
            "sea.tp_s",
            "waves of Hs > 0 need their peak period tp_s",
        ));
    }
    for t in &s.tp_s {
        if *t.get_ref() <= 0.0 {
            return Err(src.at(t, "sea.tp_s", "must be positive"));
        }
    }
    let from = angles(&s.waves_from_deg, "waves_from_deg")?;
    let wind = nonneg(&s.wind_m_s, "wind_m_s")?;
    let wind_from = angles(&s.wind_from_deg, "wind_from_deg")?;
    let current = nonneg(&s.current_m_s, "current_m_s")?;
    let toward = angles(&s.current_toward_deg, "current_toward_deg")?;
    let mut seas = Vec::new();
    for sc in &scenarios {
        for &h in &hs {
            for &t in &tp {
                for &d in &from {
                    for &w in &wind {
                        for &wf in &wind_from {
                            for &c in &current {
                                for &ct in &toward {
                                    seas.push(Sea {
                                        scenario: sc.clone(),
                                        hs_m: h,
                                        tp_s: t,
                                        waves_from_deg: d,
                                        wind_m_s: w,
                                        wind_from_deg: wf,
                                        current_m_s: c,
                                        current_toward_deg: ct,
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    Ok(seas)
}

fn check_criteria(c: &CriteriaSection, src: &Source, route: bool) -> Result<(), ConfigError> {
    let positive = |v: &Option<toml::Spanned<f64>>, key: &str| -> Result<(), ConfigError> {
        match v {
            Some(x) if !(x.get_ref().is_finite() && *x.get_ref() > 0.0) => Err(src.at(
                x,
                &format!("criteria.{key}"),
                format!("must be a positive number, got {}", x.get_ref()),
            )),
            _ => Ok(()),
        }
    };
    for (v, key) in [
        (&c.waypoints_within_m, "waypoints_within_m"),
        (&c.cross_track_max_m, "cross_track_max_m"),
        (&c.cross_track_rms_m, "cross_track_rms_m"),
        (&c.heading_rms_deg, "heading_rms_deg"),
        (&c.depth_band_for_s, "depth_band_for_s"),
        (&c.hold_within_m, "hold_within_m"),
        (&c.hold_for_s, "hold_for_s"),
        (&c.mission_time_limit_s, "mission_time_limit_s"),
        (&c.energy_wh_max, "energy_wh_max"),
    ] {
        positive(v, key)?;
        if !route
            && v.is_some()
            && matches!(
                key,
                "waypoints_within_m"
                    | "cross_track_max_m"
                    | "cross_track_rms_m"
                    | "heading_rms_deg"
            )
        {
            return Err(src.at(
                v.as_ref().expect("some"),
                &format!("criteria.{key}"),
                "a route criterion without a route (mission.waypoints_ne_m, waypoints or file)",
            ));
        }
    }
    if let Some(b) = &c.depth_band_m {
        let [lo, hi] = *b.get_ref();
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(src.at(
                b,
                "criteria.depth_band_m",
                "expected [shallowest, deepest] with shallowest < deepest",
            ));
        }
        if c.depth_band_for_s.is_none() {
            return Err(src.at(
                b,
                "criteria.depth_band_for_s",
                "a depth band needs how long it is held",
            ));
        }
    }
    if c.hold_within_m.is_some() != c.hold_for_s.is_some() {
        let v = c
            .hold_within_m
            .as_ref()
            .or(c.hold_for_s.as_ref())
            .expect("one");
        return Err(src.at(
            v,
            "criteria.hold_within_m",
            "hold_within_m and hold_for_s go together",
        ));
    }
    Ok(())
}
