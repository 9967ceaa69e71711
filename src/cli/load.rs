//! What `simulate`, `run` and `launch` share: the vehicle (a file or a catalogue name), the sea
//! it meets (a scenario and the one-off flags), the faults on its timeline, and the flags'
//! small parsers.

use super::error::CliError;
use std::path::PathBuf;

/// The sea a run meets: a scenario file and the one-off flags, on `run` and `simulate`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SeaArgs {
    /// A scenario file (scenarios/*.toml): start pose, waves, wind, current profile.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Waves: `hs=1.5,tp=6[,dir=FROM_DEG][,gamma=3.3][,spread=S][,n=100][,seed=1]` (JONSWAP;
    /// `kind=pm` for Pierson–Moskowitz), or `kind=regular,h=HEIGHT,t=PERIOD[,dir=FROM_DEG]`.
    #[arg(long, value_name = "SPEC")]
    pub waves: Option<String>,
    /// Wind: SPEED (m/s), the direction it blows FROM (deg, as weather reports give it), and
    /// optionally the gusts' standard deviation (m/s).
    #[arg(long, value_name = "SPEED,FROM_DEG[,GUST]")]
    pub wind: Option<String>,
}

impl SeaArgs {
    /// `--waves` and `--wind` over a sea.
    pub(crate) fn apply(&self, sea: &mut crate::sea::SeaSpec) -> Result<(), CliError> {
        if let Some(text) = &self.waves {
            sea.waves = Some(crate::scenario::parse_waves_flag(text)?);
        }
        if let Some(text) = &self.wind {
            sea.wind = Some(crate::scenario::parse_wind_flag(text)?);
        }
        Ok(())
    }
}

/// Loads a vehicle: a file, or a catalogue name (`bluerov2`) when there is no such file.
pub(crate) fn load_vehicle(arg: &std::path::Path) -> Result<crate::Vehicle, CliError> {
    crate::config::load_vehicle(&crate::catalogue::vehicle(arg)).map_err(|e| {
        match (&e, crate::catalogue::unknown_vehicle_hint(arg)) {
            (crate::config::ConfigError::Io { .. }, Some(hint)) => CliError::Usage(hint),
            _ => e.into(),
        }
    })
}

/// Loads a vehicle file and the sea it meets. `--start N,E,D[,YAW_DEG]` (or the scenario's
/// `[start]`) places the vehicle; `--current SPEED,DIR_DEG` replaces the file's current (and a
/// scenario's); `--waves` and `--wind` replace a scenario's.
pub(crate) fn load_placed(
    path: &std::path::Path,
    start: Option<&str>,
    current: Option<&str>,
    sea_args: &SeaArgs,
) -> Result<(crate::Vehicle, crate::sea::SeaSpec, ScenarioFaults), CliError> {
    let mut vehicle = load_vehicle(path)?;
    let scenario = match &sea_args.scenario {
        Some(p) => crate::scenario::load(&crate::catalogue::scenario(p))?,
        None => crate::scenario::Scenario::default(),
    };
    let mut sea = scenario.sea.clone();
    scenario.apply_tether(&mut vehicle)?;
    let placed = match start {
        Some(text) => Some((
            text.parse::<crate::start::Start>()
                .map_err(CliError::Usage)?,
            format!("--start {text}"),
        )),
        None => scenario.start.map(|s| {
            let where_ = sea_args
                .scenario
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string());
            (s, format!("{where_}: [start]"))
        }),
    };
    if let Some((start, what)) = placed {
        vehicle
            .place(&start)
            .map_err(|e| CliError::Usage(format!("{what}: {e}")))?;
    }
    if let Some(text) = current {
        let c = parse_current(text).map_err(CliError::Usage)?;
        vehicle.environment.current_ned = c;
        // The flag is the whole current: a scenario's profile gives way to it.
        sea.current = None;
    }
    sea_args.apply(&mut sea)?;
    if sea.wind.is_some() && vehicle.is_surface_craft_without_wind_load() {
        return Err(CliError::Usage(format!(
            "{}: a wind needs the craft's [wind] section (areas and coefficients)",
            path.display()
        )));
    }
    let names: Vec<&str> = vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
    let faults = ScenarioFaults {
        faults: scenario.faults(&names)?,
        file: sea_args
            .scenario
            .as_ref()
            .map_or(String::new(), |p| p.display().to_string()),
        signing: scenario.signing.clone(),
    };
    Ok((vehicle, sea, faults))
}

/// A scenario file's `[[fault]]` entries, and the file, for messages; and its `[signing]`,
/// which `run` takes out.
#[derive(Debug, Default)]
pub(crate) struct ScenarioFaults {
    faults: Vec<crate::faults::Fault>,
    file: String,
    pub signing: crate::scenario::ScenarioSigning,
}

/// The `--fault` flags as a timeline for this vehicle, or the first bad flag's error.
/// `refuse` says why a fault cannot act in this command (a sensor fault without sensors).
pub(crate) fn fault_plan(
    texts: &[String],
    scenario: ScenarioFaults,
    vehicle: &crate::Vehicle,
    seed: u64,
    refuse: impl Fn(&crate::faults::Fault) -> Option<&'static str>,
) -> Result<crate::faults::FaultPlan, CliError> {
    let names: Vec<&str> = vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
    let mut faults = Vec::with_capacity(texts.len() + scenario.faults.len());
    for fault in scenario.faults {
        if let Some(why) = refuse(&fault) {
            return Err(CliError::Usage(format!(
                "{}: [[fault]] {}:{}: {why}",
                scenario.file,
                fault.target,
                fault.kind_text()
            )));
        }
        faults.push(fault);
    }
    for text in texts {
        let fault = crate::faults::parse_fault(text, &names).map_err(CliError::Usage)?;
        if let Some(why) = refuse(&fault) {
            return Err(CliError::Usage(format!("--fault {text}: {why}")));
        }
        faults.push(fault);
    }
    Ok(crate::faults::FaultPlan::new(faults).with_seed(seed))
}

/// `SPEED,DIR_DEG`: m/s (zero or more) and the compass direction the water flows toward.
pub(crate) fn parse_current(text: &str) -> Result<nalgebra::Vector3<f64>, String> {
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
pub(crate) fn parse_listen(text: &str) -> Result<std::net::SocketAddr, String> {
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
