//! Scenario files (`scenarios/*.toml`, `--scenario FILE`): where a run starts and the sea it
//! meets — waves, wind, a current with a depth profile — a tether (replacing the vehicle
//! file's) and its winch's timeline, and the one-off flags that say the same for the common
//! cases (`--waves`, `--wind`, `--current`).
//!
//! Closed to unknown keys like vehicle files; errors name the file, the line and the key.
//!
//! A scenario may also say which MAVLink signing key each endpoint uses (`[signing]`, the
//! key files' paths relative to the scenario file): the keys themselves are read by `run`.

use crate::sea::waves::{SeawaySpec, Spectrum};
use crate::sea::{CurrentLayer, CurrentProfile, CurrentSpec, SeaSpec, Variation, WindSpec};
use crate::start::Start;
use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    #[serde(default)]
    pub description: String,
    /// Seeds the gusts and the current's variation.
    #[serde(default = "one")]
    pub seed: u64,
    pub start: Option<StartSection>,
    pub waves: Option<WavesSection>,
    pub wind: Option<WindSection>,
    pub current: Option<CurrentSection>,
    /// Faults on the timeline (`[[fault]]`: target, kind, value, from_s, to_s).
    #[serde(default)]
    pub fault: Vec<crate::faults::FaultTable>,
    /// MAVLink signing keys: one for every endpoint, and any endpoint's own.
    pub signing: Option<SigningSection>,
    /// A tether for the vehicle, replacing its file's (docs/tether.md).
    pub tether: Option<crate::config::tether::TetherSection>,
    /// The tether's winch: pay-out (positive rate) and haul-in over windows of the run.
    #[serde(default)]
    pub winch: Vec<WinchSection>,
}

/// `[signing]`: `key_file` or `passphrase_file` for every MAVLink endpoint; `[signing.hil]`,
/// `[signing.gcs]`, `[signing.side_channel]` for one of them (or `unsigned = true`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningSection {
    pub key_file: Option<std::path::PathBuf>,
    pub passphrase_file: Option<std::path::PathBuf>,
    pub hil: Option<EndpointSigning>,
    pub gcs: Option<EndpointSigning>,
    pub side_channel: Option<EndpointSigning>,
}

/// One endpoint's key in `[signing.NAME]`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndpointSigning {
    pub key_file: Option<std::path::PathBuf>,
    pub passphrase_file: Option<std::path::PathBuf>,
    /// This endpoint neither signs nor checks, whatever the other keys.
    #[serde(default)]
    pub unsigned: bool,
}

/// Where one endpoint's key comes from, as a scenario says it (paths made relative to where
/// the run starts).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeyChoice {
    KeyFile(std::path::PathBuf),
    PassphraseFile(std::path::PathBuf),
    Unsigned,
}

/// What a scenario's `[signing]` says: the key of every endpoint, and endpoints' own.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ScenarioSigning {
    pub all: Option<KeyChoice>,
    pub hil: Option<KeyChoice>,
    pub gcs: Option<KeyChoice>,
    pub side_channel: Option<KeyChoice>,
}

/// One `[[winch]]` window; its values with their places in the file, so that an error names
/// the line of the window it is in.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WinchSection {
    pub from_s: toml::Spanned<f64>,
    /// To the end of the run if absent.
    pub to_s: Option<toml::Spanned<f64>>,
    /// m/s, positive paying out.
    pub rate_m_s: toml::Spanned<f64>,
}

fn one() -> u64 {
    1
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSection {
    #[serde(default)]
    pub north_m: f64,
    #[serde(default)]
    pub east_m: f64,
    #[serde(default)]
    pub down_m: f64,
    pub yaw_deg: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpectrumName {
    Jonswap,
    PiersonMoskowitz,
    Regular,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WavesSection {
    pub spectrum: SpectrumName,
    /// JONSWAP and Pierson–Moskowitz: significant height (m) and peak period (s).
    pub hs_m: Option<f64>,
    pub tp_s: Option<f64>,
    /// JONSWAP's peak enhancement (3.3 for a North Sea wind sea).
    #[serde(default = "d_gamma")]
    pub gamma: f64,
    /// Regular: height crest to trough (m) and period (s).
    pub height_m: Option<f64>,
    pub period_s: Option<f64>,
    /// Where the waves come from (deg, 0 north, 90 east).
    #[serde(default)]
    pub from_deg: f64,
    /// Directional spreading exponent s (cos^2s); 0: long-crested.
    #[serde(default)]
    pub spreading: f64,
    #[serde(default = "d_components")]
    pub components: usize,
    #[serde(default = "one")]
    pub seed: u64,
}

fn d_gamma() -> f64 {
    3.3
}
fn d_components() -> usize {
    100
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariationSection {
    #[serde(default)]
    pub speed_sigma_m_s: f64,
    #[serde(default)]
    pub direction_sigma_deg: f64,
    pub time_constant_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindSection {
    pub speed_m_s: f64,
    /// Where it blows from (deg), as weather reports give it.
    pub from_deg: f64,
    pub gusts: Option<VariationSection>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ProfileName {
    #[default]
    Uniform,
    PowerLaw,
    Layers,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerSection {
    pub depth_m: f64,
    pub speed_m_s: f64,
    pub toward_deg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurrentSection {
    /// At the surface (uniform, power_law) (m/s); where it flows toward (deg).
    #[serde(default)]
    pub speed_m_s: f64,
    #[serde(default)]
    pub toward_deg: f64,
    #[serde(default)]
    pub profile: ProfileName,
    /// power_law: v(d) = v·((h − d)/h)^exponent.
    #[serde(default = "d_exponent")]
    pub exponent: f64,
    /// layers: speed and direction at depths, interpolated between.
    #[serde(default)]
    pub layers: Vec<LayerSection>,
    pub variation: Option<VariationSection>,
}

fn d_exponent() -> f64 {
    1.0 / 7.0
}

/// A scenario ready to run.
#[derive(Debug, Clone, Default)]
pub struct Scenario {
    pub description: String,
    pub start: Option<Start>,
    pub sea: SeaSpec,
    /// `[signing]`: which key each MAVLink endpoint uses.
    pub signing: ScenarioSigning,
    /// The `[[fault]]` tables, turned into faults once the vehicle (its actuator names) is
    /// known: [`Scenario::faults`].
    fault_tables: Vec<crate::faults::FaultTable>,
    /// The `[tether]` table, turned into a tether once the vehicle (its water) is known:
    /// [`Scenario::apply_tether`].
    tether: Option<crate::config::tether::TetherSection>,
    winch: Vec<crate::physics::tether::WinchWindow>,
    source: String,
    path: std::path::PathBuf,
}

impl Scenario {
    /// The scenario's faults for a vehicle with these actuator names (errors: file, line, key).
    pub fn faults(
        &self,
        actuators: &[&str],
    ) -> Result<Vec<crate::faults::Fault>, crate::config::ConfigError> {
        self.fault_tables
            .iter()
            .map(|t| t.to_fault(actuators, &self.source, &self.path))
            .collect()
    }

    /// Gives the vehicle the scenario's tether (in place of its file's) and the winch's
    /// timeline, and refuses a tether that cannot reach the vehicle where it starts (errors:
    /// file, line, key). Before the vehicle is placed: placing it checks the tether again.
    pub fn apply_tether(&self, vehicle: &mut crate::Vehicle) -> Result<(), ScenarioError> {
        let c = Checker {
            path: &self.path,
            text: &self.source,
        };
        if let Some(s) = &self.tether {
            if vehicle.marine().is_none() {
                return Err(c.invalid("tether", "length_m", "[tether] is for marine craft"));
            }
            let invalid = |key: &str, reason: String| c.invalid("tether", key, reason);
            let t = crate::config::tether::build_tether(
                s,
                vehicle.environment.water_density,
                &invalid,
            )?;
            let water = crate::physics::tether::Water::of(&vehicle.environment);
            if let Some((key, why)) = t.refusal(&vehicle.initial, &water) {
                return Err(invalid(key, why));
            }
            vehicle.tether = Some(t);
        }
        if !self.winch.is_empty() {
            let Some(t) = vehicle.tether.as_mut() else {
                return Err(c.invalid(
                    "winch",
                    "from_s",
                    "a winch needs a tether: give [tether] here or in the vehicle file",
                ));
            };
            t.winch = crate::physics::tether::Winch::new(&self.winch);
        }
        Ok(())
    }
}

/// Why a scenario (or a sea flag) cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}:{line}: {key}: {reason}")]
    Invalid {
        path: String,
        line: usize,
        key: String,
        reason: String,
    },
    #[error("{flag}: {reason}")]
    Flag { flag: String, reason: String },
}

struct Checker<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Checker<'_> {
    /// The line of `key` in `table` (`waves`, `current.variation`, `current.layers`), for
    /// errors: where the value is written, or the table's header when the key was left out.
    fn line_of(&self, table: &str, key: &str) -> usize {
        let mut current = String::new();
        let mut header_line = 1;
        for (i, raw) in self.text.lines().enumerate() {
            let line = raw.trim();
            if line.starts_with('[') {
                current = line
                    .trim_matches(|c| c == '[' || c == ']')
                    .trim()
                    .to_string();
                if current == table {
                    header_line = i + 1;
                }
                continue;
            }
            let name = line.split('=').next().unwrap_or("").trim();
            if current == table && name == key {
                return i + 1;
            }
        }
        header_line
    }

    fn invalid(&self, table: &str, key: &str, reason: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.display().to_string(),
            line: self.line_of(table, key),
            key: if table.is_empty() {
                key.to_string()
            } else {
                format!("{table}.{key}")
            },
            reason: reason.into(),
        }
    }

    fn positive(&self, table: &str, key: &str, x: Option<f64>) -> Result<f64, ScenarioError> {
        match x {
            Some(v) if v.is_finite() && v > 0.0 => Ok(v),
            Some(v) => Err(self.invalid(table, key, format!("must be positive, got {v}"))),
            None => Err(self.invalid(table, key, "is required")),
        }
    }

    fn non_negative(&self, table: &str, key: &str, x: f64) -> Result<f64, ScenarioError> {
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(self.invalid(table, key, format!("must be zero or positive, got {x}")))
        }
    }

    fn finite(&self, table: &str, key: &str, x: f64) -> Result<f64, ScenarioError> {
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.invalid(table, key, format!("{x} is not a finite number")))
        }
    }
}

/// Reads and validates a scenario file.
pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    let text = crate::catalogue::read(path).map_err(|source| ScenarioError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse(&text, path)
}

/// Parses and validates scenario text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
    let file: ScenarioFile = toml::from_str(text).map_err(|e| ScenarioError::Parse {
        path: path.display().to_string(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let c = Checker { path, text };
    let start = match &file.start {
        None => None,
        Some(s) => Some(Start {
            north: c.finite("start", "north_m", s.north_m)?,
            east: c.finite("start", "east_m", s.east_m)?,
            down: c.finite("start", "down_m", s.down_m)?,
            yaw_deg: s
                .yaw_deg
                .map(|y| c.finite("start", "yaw_deg", y))
                .transpose()?,
        }),
    };
    let waves = file.waves.as_ref().map(|w| waves(&c, w)).transpose()?;
    let wind = match &file.wind {
        None => None,
        Some(w) => Some(WindSpec {
            speed_m_s: c.non_negative("wind", "speed_m_s", w.speed_m_s)?,
            from_deg: c.finite("wind", "from_deg", w.from_deg)?,
            gusts: w
                .gusts
                .as_ref()
                .map(|g| variation(&c, "wind.gusts", g))
                .transpose()?,
        }),
    };
    let current = file.current.as_ref().map(|s| current(&c, s)).transpose()?;
    let signing = match &file.signing {
        None => ScenarioSigning::default(),
        Some(s) => signing(&c, s)?,
    };
    let winch = winch(&c, &file.winch)?;
    Ok(Scenario {
        description: file.description,
        start,
        sea: SeaSpec {
            waves,
            current,
            wind,
            seed: file.seed,
        },
        signing,
        fault_tables: file.fault,
        tether: file.tether,
        winch,
        source: text.to_string(),
        path: path.to_path_buf(),
    })
}

/// `[signing]` with its paths beside the scenario file; one key per table at most.
fn signing(c: &Checker, s: &SigningSection) -> Result<ScenarioSigning, ScenarioError> {
    let beside = |p: &std::path::Path| match c.path.parent() {
        Some(dir) if p.is_relative() => dir.join(p),
        _ => p.to_path_buf(),
    };
    let choice = |table: &str,
                  key: &Option<std::path::PathBuf>,
                  passphrase: &Option<std::path::PathBuf>,
                  unsigned: bool|
     -> Result<Option<KeyChoice>, ScenarioError> {
        match (key, passphrase, unsigned) {
            (None, None, false) => Ok(None),
            (Some(k), None, false) => Ok(Some(KeyChoice::KeyFile(beside(k)))),
            (None, Some(p), false) => Ok(Some(KeyChoice::PassphraseFile(beside(p)))),
            (None, None, true) => Ok(Some(KeyChoice::Unsigned)),
            _ => Err(c.invalid(
                table,
                if unsigned {
                    "unsigned"
                } else {
                    "passphrase_file"
                },
                "give one of key_file, passphrase_file and unsigned = true",
            )),
        }
    };
    let endpoint = |name: &str, e: &Option<EndpointSigning>| match e {
        None => Ok(None),
        Some(e) => choice(
            &format!("signing.{name}"),
            &e.key_file,
            &e.passphrase_file,
            e.unsigned,
        ),
    };
    Ok(ScenarioSigning {
        all: choice("signing", &s.key_file, &s.passphrase_file, false)?,
        hil: endpoint("hil", &s.hil)?,
        gcs: endpoint("gcs", &s.gcs)?,
        side_channel: endpoint("side_channel", &s.side_channel)?,
    })
}

fn waves(c: &Checker, w: &WavesSection) -> Result<SeawaySpec, ScenarioError> {
    let t = "waves";
    let spectrum = match w.spectrum {
        SpectrumName::Jonswap => Spectrum::Jonswap {
            hs: c.positive(t, "hs_m", w.hs_m)?,
            tp: c.positive(t, "tp_s", w.tp_s)?,
            gamma: c.positive(t, "gamma", Some(w.gamma))?,
        },
        SpectrumName::PiersonMoskowitz => Spectrum::PiersonMoskowitz {
            hs: c.positive(t, "hs_m", w.hs_m)?,
            tp: c.positive(t, "tp_s", w.tp_s)?,
        },
        SpectrumName::Regular => Spectrum::Regular {
            height: c.positive(t, "height_m", w.height_m)?,
            period: c.positive(t, "period_s", w.period_s)?,
        },
    };
    if w.components == 0 || w.components > 10_000 {
        return Err(c.invalid(
            t,
            "components",
            format!("must be 1–10000, got {}", w.components),
        ));
    }
    Ok(SeawaySpec {
        spectrum,
        from_deg: c.finite(t, "from_deg", w.from_deg)?,
        spreading: c.non_negative(t, "spreading", w.spreading)?,
        components: w.components,
        seed: w.seed,
    })
}

/// The `[[winch]]` windows, in µs of the run.
fn winch(
    c: &Checker,
    tables: &[WinchSection],
) -> Result<Vec<crate::physics::tether::WinchWindow>, ScenarioError> {
    use crate::physics::tether::{WinchWindow, MAX_WINCH_WINDOWS};
    if tables.len() > MAX_WINCH_WINDOWS {
        return Err(c.invalid(
            "winch",
            "from_s",
            format!("at most {MAX_WINCH_WINDOWS} windows, got {}", tables.len()),
        ));
    }
    let at = |value: &toml::Spanned<f64>, key: &str, reason: String| ScenarioError::Invalid {
        path: c.path.display().to_string(),
        line: crate::faults::line_of(c.text, value.span().start),
        key: format!("winch.{key}"),
        reason,
    };
    let mut out = Vec::with_capacity(tables.len());
    for w in tables {
        let from = *w.from_s.get_ref();
        if !(from.is_finite() && from >= 0.0) {
            return Err(at(
                &w.from_s,
                "from_s",
                format!("must be zero or positive, got {from}"),
            ));
        }
        let to_us = match &w.to_s {
            None => u64::MAX,
            Some(to) if to.get_ref().is_finite() && *to.get_ref() > from => {
                (to.get_ref() * 1e6).round() as u64
            }
            Some(to) => {
                let reason = format!("must be after from_s ({from} s), got {}", to.get_ref());
                return Err(at(to, "to_s", reason));
            }
        };
        let rate = *w.rate_m_s.get_ref();
        if !rate.is_finite() {
            return Err(at(
                &w.rate_m_s,
                "rate_m_s",
                format!("{rate} is not a finite number"),
            ));
        }
        out.push(WinchWindow {
            from_us: (from * 1e6).round() as u64,
            to_us,
            rate_m_s: rate,
        });
    }
    Ok(out)
}

fn variation(c: &Checker, t: &str, v: &VariationSection) -> Result<Variation, ScenarioError> {
    Ok(Variation {
        speed_sigma_m_s: c.non_negative(t, "speed_sigma_m_s", v.speed_sigma_m_s)?,
        direction_sigma_deg: c.non_negative(t, "direction_sigma_deg", v.direction_sigma_deg)?,
        time_constant_s: c.positive(t, "time_constant_s", Some(v.time_constant_s))?,
    })
}

fn current(c: &Checker, s: &CurrentSection) -> Result<CurrentSpec, ScenarioError> {
    let t = "current";
    let profile = match s.profile {
        ProfileName::Uniform => CurrentProfile::Uniform,
        ProfileName::PowerLaw => CurrentProfile::PowerLaw {
            exponent: c.positive(t, "exponent", Some(s.exponent))?,
        },
        ProfileName::Layers => {
            if s.layers.len() < 2 {
                return Err(c.invalid(t, "layers", "needs at least two layers"));
            }
            let mut layers = Vec::new();
            for (i, l) in s.layers.iter().enumerate() {
                let depth = c.non_negative(t, "layers", l.depth_m)?;
                if layers
                    .last()
                    .is_some_and(|p: &CurrentLayer| depth <= p.depth_m)
                {
                    return Err(c.invalid(
                        t,
                        "layers",
                        format!("layer {i}: depths must increase ({depth} m)"),
                    ));
                }
                layers.push(CurrentLayer {
                    depth_m: depth,
                    speed_m_s: c.non_negative(t, "layers", l.speed_m_s)?,
                    toward_deg: c.finite(t, "layers", l.toward_deg)?,
                });
            }
            CurrentProfile::Layers(layers)
        }
    };
    Ok(CurrentSpec {
        speed_m_s: c.non_negative(t, "speed_m_s", s.speed_m_s)?,
        toward_deg: c.finite(t, "toward_deg", s.toward_deg)?,
        profile,
        variation: s
            .variation
            .as_ref()
            .map(|v| variation(c, "current.variation", v))
            .transpose()?,
    })
}

/// `--waves hs=1.5,tp=6[,dir=FROM_DEG][,gamma=3.3][,spread=S][,n=100][,seed=1]` (JONSWAP),
/// `kind=pm` for Pierson–Moskowitz, or `kind=regular,h=1,t=8[,dir=..]`.
pub fn parse_waves_flag(text: &str) -> Result<SeawaySpec, ScenarioError> {
    let flag = format!("--waves {text}");
    let bad = |reason: String| ScenarioError::Flag {
        flag: flag.clone(),
        reason,
    };
    let mut kind = "jonswap".to_string();
    let (mut hs, mut tp, mut gamma, mut h, mut t) = (None, None, 3.3, None, None);
    let (mut dir, mut spread, mut n, mut seed) = (0.0, 0.0, 100usize, 1u64);
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (key, value) = part
            .split_once('=')
            .ok_or_else(|| bad(format!("`{part}`: expected KEY=VALUE")))?;
        let number = || {
            value
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("{key} `{value}` is not a number")))
        };
        match key {
            "kind" => kind = value.to_string(),
            "hs" => hs = Some(number()?),
            "tp" => tp = Some(number()?),
            "gamma" => gamma = number()?,
            "h" => h = Some(number()?),
            "t" => t = Some(number()?),
            "dir" => dir = number()?,
            "spread" => spread = number()?,
            "n" => n = number()? as usize,
            "seed" => seed = number()? as u64,
            other => {
                return Err(bad(format!(
                    "unknown key `{other}` (hs, tp, dir, gamma, spread, n, seed, kind, h, t)"
                )))
            }
        }
    }
    let need = |x: Option<f64>, key: &str| match x {
        Some(v) if v > 0.0 => Ok(v),
        Some(v) => Err(bad(format!("{key} must be positive, got {v}"))),
        None => Err(bad(format!("{key}= is required"))),
    };
    let spectrum = match kind.as_str() {
        "jonswap" => Spectrum::Jonswap {
            hs: need(hs, "hs")?,
            tp: need(tp, "tp")?,
            gamma: need(Some(gamma), "gamma")?,
        },
        "pm" => Spectrum::PiersonMoskowitz {
            hs: need(hs, "hs")?,
            tp: need(tp, "tp")?,
        },
        "regular" => Spectrum::Regular {
            height: need(h, "h")?,
            period: need(t, "t")?,
        },
        other => {
            return Err(bad(format!(
                "unknown kind `{other}` (jonswap, pm, regular)"
            )))
        }
    };
    if !(1..=10_000).contains(&n) || spread < 0.0 {
        return Err(bad("n must be 1–10000 and spread ≥ 0".into()));
    }
    Ok(SeawaySpec {
        spectrum,
        from_deg: dir,
        spreading: spread,
        components: n,
        seed,
    })
}

/// `--wind SPEED,FROM_DEG[,GUST_SIGMA]`: mean speed (m/s), the direction it blows from, and
/// gusts of this standard deviation (m/s, 10 s time constant).
pub fn parse_wind_flag(text: &str) -> Result<WindSpec, ScenarioError> {
    let bad = |reason: String| ScenarioError::Flag {
        flag: format!("--wind {text}"),
        reason,
    };
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if !(2..=3).contains(&parts.len()) {
        return Err(bad(
            "expected SPEED,FROM_DEG[,GUST_SIGMA] (m/s, the direction it blows from)".into(),
        ));
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(format!("`{p}` is not a number")))?;
    }
    if v[0] < 0.0 || v[2] < 0.0 {
        return Err(bad("speed and gusts must not be negative".into()));
    }
    Ok(WindSpec {
        speed_m_s: v[0],
        from_deg: v[1],
        gusts: (v[2] > 0.0).then_some(Variation {
            speed_sigma_m_s: v[2],
            direction_sigma_deg: 10.0,
            time_constant_s: 10.0,
        }),
    })
}
