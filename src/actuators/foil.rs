//! Section coefficients of a control surface: C_L(α), C_D(α) and, where known, C_M(α).

use crate::config::error::ConfigError;
use crate::physics::hydrodynamics::interp1;
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub enum FoilCoefficients {
    /// C_L = a·α, C_D = C_D0 + k·α² (α in rad).
    Linear {
        cl_alpha: f64,
        cd0: f64,
        cd_alpha2: f64,
    },
    /// Tabulated against α in degrees (increasing), −180..180 for a surface that may stall or
    /// meet the flow backwards.
    Table {
        alpha_deg: Vec<f64>,
        cl: Vec<f64>,
        cd: Vec<f64>,
        cm: Option<Vec<f64>>,
    },
}

impl FoilCoefficients {
    /// (C_L, C_D, C_M) at an angle of attack α (rad, any value; wrapped to ±π).
    pub fn at(&self, alpha: f64) -> (f64, f64, f64) {
        match self {
            FoilCoefficients::Linear {
                cl_alpha,
                cd0,
                cd_alpha2,
            } => (cl_alpha * alpha, cd0 + cd_alpha2 * alpha * alpha, 0.0),
            FoilCoefficients::Table {
                alpha_deg,
                cl,
                cd,
                cm,
            } => {
                let a = crate::math::unwrap_angle(0.0, alpha).to_degrees();
                let cm = cm.as_ref().map_or(0.0, |c| interp1(alpha_deg, c, a));
                (interp1(alpha_deg, cl, a), interp1(alpha_deg, cd, a), cm)
            }
        }
    }

    /// Reads rows `source,Re,alpha_deg,cl,cd[,cm]` (with `#` comments and a header) and keeps
    /// those of one source and Reynolds number.
    pub fn from_csv(path: &Path, source: &str, reynolds: f64) -> Result<Self, ConfigError> {
        let text = crate::catalogue::read(path).map_err(|e| ConfigError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        let err = |line: usize, reason: String| ConfigError::Table {
            path: path.to_path_buf(),
            line,
            reason,
        };
        let mut rows: Vec<(f64, f64, f64, Option<f64>)> = Vec::new();
        let mut seen_header = false;
        for (n, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            if !seen_header {
                seen_header = true;
                if !line.starts_with("source,Re,alpha_deg,cl,cd") {
                    return Err(err(
                        n + 1,
                        "expected the header `source,Re,alpha_deg,cl,cd[,cm]`".into(),
                    ));
                }
                continue;
            }
            let cols: Vec<&str> = line.split(',').map(str::trim).collect();
            if cols.len() < 5 {
                return Err(err(
                    n + 1,
                    format!("expected at least 5 columns, found {}", cols.len()),
                ));
            }
            let num = |i: usize| {
                cols[i]
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        err(
                            n + 1,
                            format!("column {} is not a number: `{}`", i + 1, cols[i]),
                        )
                    })
            };
            if cols[0] != source || num(1)? != reynolds {
                continue;
            }
            let cm = if cols.len() > 5 { Some(num(5)?) } else { None };
            rows.push((num(2)?, num(3)?, num(4)?, cm));
        }
        if rows.len() < 2 {
            return Err(err(
                0,
                format!("fewer than two rows for source `{source}` at Re {reynolds}"),
            ));
        }
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        rows.dedup_by(|a, b| a.0 == b.0);
        let has_cm = rows.iter().all(|r| r.3.is_some());
        Ok(FoilCoefficients::Table {
            alpha_deg: rows.iter().map(|r| r.0).collect(),
            cl: rows.iter().map(|r| r.1).collect(),
            cd: rows.iter().map(|r| r.2).collect(),
            cm: has_cm.then(|| rows.iter().map(|r| r.3.unwrap_or(0.0)).collect()),
        })
    }
}
