//! Open-loop commands over time: `ACTUATOR=VALUE[@T0:T1]` windows (`simulate --set`, a world
//! file's `set`), and the commands they give at a time.

/// One `--set`: an actuator's command over a time window.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandWindow {
    pub actuator: usize,
    pub value: f64,
    pub from_s: f64,
    pub to_s: f64,
}

/// Parses `NAME=VALUE[@T0:T1]` against the vehicle's actuator names.
pub fn parse_set(text: &str, names: &[&str]) -> Result<CommandWindow, String> {
    let bad = |why: &str| format!("{text}: {why} (expected NAME=VALUE or NAME=VALUE@T0:T1)");
    let (name, rest) = text.split_once('=').ok_or_else(|| bad("no `=`"))?;
    let actuator = names.iter().position(|n| *n == name).ok_or_else(|| {
        format!(
            "{text}: no actuator named `{name}`; this vehicle has: {}",
            names.join(", ")
        )
    })?;
    let (value, window) = match rest.split_once('@') {
        Some((v, w)) => (v, Some(w)),
        None => (rest, None),
    };
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|_| bad("VALUE is not a number"))?;
    if !value.is_finite() {
        return Err(bad("VALUE must be finite"));
    }
    let (from_s, to_s) = match window {
        None => (f64::NEG_INFINITY, f64::INFINITY),
        Some(w) => {
            let (a, b) = w.split_once(':').ok_or_else(|| bad("window needs T0:T1"))?;
            let a: f64 = a.trim().parse().map_err(|_| bad("T0 is not a number"))?;
            let b: f64 = b.trim().parse().map_err(|_| bad("T1 is not a number"))?;
            if a.is_nan() || b.is_nan() || a > b {
                return Err(bad("T0 must not be after T1"));
            }
            (a, b)
        }
    };
    Ok(CommandWindow {
        actuator,
        value,
        from_s,
        to_s,
    })
}

/// Commands at time `t` from the windows (later `--set`s win where windows overlap).
pub fn commands_at(windows: &[CommandWindow], n_actuators: usize, t: f64, out: &mut [f64]) {
    for o in out.iter_mut().take(n_actuators) {
        *o = 0.0;
    }
    for w in windows {
        if t >= w.from_s && t < w.to_s {
            out[w.actuator] = w.value;
        }
    }
}

/// The first whole µs at or after `t_s` as the windows compare it (`t_us / 1e6 >= t_s`):
/// where a window's edge is.
pub fn first_us_at_or_after(t_s: f64) -> u64 {
    let mut us = (t_s * 1e6).ceil().max(0.0) as u64;
    while us > 0 && (us - 1) as f64 / 1e6 >= t_s {
        us -= 1;
    }
    while (us as f64 / 1e6) < t_s {
        us += 1;
    }
    us
}

/// The times (µs) at which the windows start or end: steps end there, so that each command
/// takes effect when it was given, whatever the step.
pub fn window_edges(windows: &[CommandWindow]) -> impl Iterator<Item = u64> + '_ {
    windows
        .iter()
        .flat_map(|w| [w.from_s, w.to_s])
        .filter(|t| t.is_finite() && *t > 0.0 && *t < 1e12)
        .map(first_us_at_or_after)
}
