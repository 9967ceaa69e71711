//! A thruster's static characteristic from measured data: thrust and current against PWM at
//! several battery voltages (the Blue Robotics T200 public data), interpolated linearly in
//! PWM and in voltage. At a table point the table's own value comes back exactly, zero-thrust
//! band included ("static characteristic!" in the seeds: the lag is added separately).

use crate::config::error::ConfigError;
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct ThrusterTable {
    /// Increasing voltages (V).
    pub voltages: Vec<f64>,
    /// Increasing PWM values (µs), shared by every voltage.
    pub pwm_us: Vec<f64>,
    /// Thrust (N, negative = reverse) and current (A), row v at `v·stride`, each row and the
    /// grid padded with a copy of its last entry ([`pad`]): an interval's upper point always
    /// exists, so interpolation needs no branch at the grid's top end.
    thrust_n: Vec<f64>,
    current_a: Vec<f64>,
    /// 1 / the PWM spacing, and 1 / the voltage spacing, when evenly spaced.
    pwm_inv_step: Option<f64>,
    voltage_inv_step: Option<f64>,
}

/// Bracketing index and weight of `x` in increasing `xs` (clamped at the ends: the last
/// point with weight 0 above them, which the padded grid interpolates exactly). On an evenly
/// spaced grid (`inv_step` = Some: the T200 data's 4 µs and 2 V) the index and weight are
/// computed with a multiplication, not searched and divided: a table thruster is looked up
/// twice a step (thrust and current), and this was a tenth of the Heavy's step.
fn bracket(xs: &[f64], inv_step: Option<f64>, x: f64) -> (usize, f64) {
    if xs.len() == 1 || x <= xs[0] {
        return (0, 0.0);
    }
    let last = xs.len() - 1;
    if x >= xs[last] {
        return (last, 0.0);
    }
    match inv_step {
        Some(inv) => {
            // Through i64: f64 → i64 is one instruction on x86-64, f64 → u64 a dozen (x is
            // above xs[0] here, or NaN, which becomes 0 either way).
            let mut i = ((((x - xs[0]) * inv) as i64) as usize).min(last - 1);
            // The product can land a rounding below a grid point: step back or on so that
            // xs[i] <= x < xs[i + 1], and a table point returns its own value exactly.
            if x < xs[i] {
                i -= 1;
            } else if x >= xs[i + 1] && i + 1 < last {
                i += 1;
            }
            (i, (x - xs[i]) * inv)
        }
        None => {
            let i = xs.partition_point(|&v| v <= x) - 1;
            (i, (x - xs[i]) / (xs[i + 1] - xs[i]))
        }
    }
}

/// Rows of a grid, flat, each row and the grid itself followed by a copy of its last entry.
fn pad(rows: &[Vec<f64>]) -> Vec<f64> {
    let mut flat = Vec::with_capacity((rows.len() + 1) * (rows.first().map_or(0, Vec::len) + 1));
    for row in rows.iter().chain(rows.last()) {
        flat.extend(row.iter().chain(row.last()));
    }
    flat
}

/// 1 / the common spacing of a grid, if it is evenly spaced.
fn even_inv_step(xs: &[f64]) -> Option<f64> {
    let h = xs.get(1)? - xs[0];
    xs.windows(2)
        .all(|w| ((w[1] - w[0]) - h).abs() < 1e-9 * h.abs().max(1.0))
        .then_some(1.0 / h)
}

/// Where a value falls on one of a table's grids: the interval's first index and the weight
/// of the next point. Found once, it serves every lookup at that value (a thruster's current
/// and its thrust at one pulse width; every thruster of a table at one voltage).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GridPoint {
    index: usize,
    weight: f64,
}

impl ThrusterTable {
    /// A pulse width's place on the PWM grid.
    pub fn pwm_point(&self, pwm_us: f64) -> GridPoint {
        let (index, weight) = bracket(&self.pwm_us, self.pwm_inv_step, pwm_us);
        GridPoint { index, weight }
    }

    /// A battery voltage's place on the voltage grid.
    pub fn voltage_point(&self, voltage: f64) -> GridPoint {
        let (index, weight) = bracket(&self.voltages, self.voltage_inv_step, voltage);
        GridPoint { index, weight }
    }

    /// Bilinear interpolation on a padded grid. At weight 0 a point's own value comes back
    /// exactly (`a + 0·(b − a)` is `a`: the table's values are finite).
    fn interp(&self, grid: &[f64], pwm: GridPoint, voltage: GridPoint) -> f64 {
        let stride = self.pwm_us.len() + 1;
        let at_voltage = |vi: usize| {
            let row = &grid[vi * stride + pwm.index..][..2];
            row[0] + pwm.weight * (row[1] - row[0])
        };
        let a = at_voltage(voltage.index);
        a + voltage.weight * (at_voltage(voltage.index + 1) - a)
    }

    /// Static thrust (N) at a pulse width and battery voltage.
    pub fn thrust(&self, pwm_us: f64, voltage: f64) -> f64 {
        self.thrust_at(self.pwm_point(pwm_us), self.voltage_point(voltage))
    }

    /// Current drawn (A) at a pulse width and battery voltage.
    pub fn current(&self, pwm_us: f64, voltage: f64) -> f64 {
        self.current_at(self.pwm_point(pwm_us), self.voltage_point(voltage))
    }

    /// [`Self::thrust`] at points found before.
    pub fn thrust_at(&self, pwm: GridPoint, voltage: GridPoint) -> f64 {
        self.interp(&self.thrust_n, pwm, voltage)
    }

    /// [`Self::current`] at points found before.
    pub fn current_at(&self, pwm: GridPoint, voltage: GridPoint) -> f64 {
        self.interp(&self.current_a, pwm, voltage)
    }

    /// Reads a CSV with `#` comment lines and a header naming at least `voltage_V`, `pwm_us`,
    /// `current_A` and `force_N` (the layout of `params/actuators/t200.csv`).
    pub fn from_csv(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::catalogue::read(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse_csv(&text, path)
    }

    pub fn parse_csv(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let err = |line: usize, reason: String| ConfigError::Table {
            path: path.to_path_buf(),
            line,
            reason,
        };
        let mut header: Option<(usize, usize, usize, usize, usize)> = None;
        let mut rows: Vec<(f64, f64, f64, f64)> = Vec::new();
        for (n, raw) in text.lines().enumerate() {
            let line_no = n + 1;
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let cols: Vec<&str> = line.split(',').map(str::trim).collect();
            match header {
                None => {
                    let find = |name: &str| {
                        cols.iter()
                            .position(|c| *c == name)
                            .ok_or_else(|| err(line_no, format!("header has no `{name}` column")))
                    };
                    header = Some((
                        find("voltage_V")?,
                        find("pwm_us")?,
                        find("current_A")?,
                        find("force_N")?,
                        cols.len(),
                    ));
                }
                Some((iv, ip, ic, it, width)) => {
                    if cols.len() != width {
                        return Err(err(
                            line_no,
                            format!("expected {width} columns, found {}", cols.len()),
                        ));
                    }
                    let num = |i: usize| {
                        cols[i]
                            .parse::<f64>()
                            .ok()
                            .filter(|x| x.is_finite())
                            .ok_or_else(|| {
                                err(
                                    line_no,
                                    format!("column {} is not a number: `{}`", i + 1, cols[i]),
                                )
                            })
                    };
                    rows.push((num(iv)?, num(ip)?, num(ic)?, num(it)?));
                }
            }
        }
        if rows.is_empty() {
            return Err(err(0, "no data rows".into()));
        }
        let mut voltages: Vec<f64> = rows.iter().map(|r| r.0).collect();
        voltages.sort_by(f64::total_cmp);
        voltages.dedup();
        let mut pwm_us: Vec<f64> = rows.iter().map(|r| r.1).collect();
        pwm_us.sort_by(f64::total_cmp);
        pwm_us.dedup();
        let (nv, np) = (voltages.len(), pwm_us.len());
        let mut thrust = vec![vec![f64::NAN; np]; nv];
        let mut current = vec![vec![f64::NAN; np]; nv];
        for r in &rows {
            let vi = voltages.iter().position(|&v| v == r.0).unwrap_or(0);
            let pi = pwm_us.iter().position(|&p| p == r.1).unwrap_or(0);
            thrust[vi][pi] = r.3;
            current[vi][pi] = r.2;
        }
        for (vi, row) in thrust.iter().enumerate() {
            if let Some(pi) = row.iter().position(|x| x.is_nan()) {
                return Err(err(
                    0,
                    format!(
                        "no row for {} V at {} µs: every voltage needs every PWM",
                        voltages[vi], pwm_us[pi]
                    ),
                ));
            }
        }
        Ok(Self {
            pwm_inv_step: even_inv_step(&pwm_us),
            voltage_inv_step: even_inv_step(&voltages),
            voltages,
            pwm_us,
            thrust_n: pad(&thrust),
            current_a: pad(&current),
        })
    }
}
