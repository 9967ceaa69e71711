//! Faults as people write them: `--fault TARGET:KIND[=VALUE]@FROM[:TO]` on the command line,
//! and `[[fault]]` tables (`target`, `kind`, `value`, `from_s`, `to_s`) in a scenario file.
//! Both go through one check, so a fault means the same and is refused for the same reasons
//! wherever it is written; only the way an error points at the text differs (the flag's text,
//! or the file, line and key).

use super::{seconds_to_us, ActuatorFault, Fault, FaultEffect, LinkFault, SensorFault, FOREVER_US};
use crate::config::ConfigError;
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

/// The targets that are not actuators. They take precedence over an actuator of the same
/// name (no catalogue vehicle has one).
pub const TARGETS: [&str; 6] = ["gps", "compass", "baro", "imu", "rangefinder", "link"];

const USAGE: &str = "expected TARGET:KIND[=VALUE]@FROM[:TO], e.g. motor3:fail@20:40";

/// The part of a fault an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Target,
    Kind,
    Value,
    From,
    To,
}

struct Why {
    part: Part,
    reason: String,
}

fn why(part: Part, reason: impl Into<String>) -> Why {
    Why {
        part,
        reason: reason.into(),
    }
}

/// A value's range and how the usage names it (`efficiency=F`).
#[derive(Clone, Copy)]
struct Range {
    placeholder: &'static str,
    min: f64,
    max: f64,
    /// The upper bound itself is allowed.
    max_inclusive: bool,
    unit: &'static str,
}

const fn range(placeholder: &'static str, min: f64, max: f64, unit: &'static str) -> Range {
    Range {
        placeholder,
        min,
        max,
        max_inclusive: true,
        unit,
    }
}

type Kinds = &'static [(&'static str, Option<Range>)];

const GPS: Kinds = &[
    ("loss", None),
    ("jump", Some(range("METRES", -1e5, 1e5, " m"))),
    ("noise", Some(range("METRES", 0.0, 1e4, " m"))),
];
const COMPASS: Kinds = &[("bias", Some(range("DEG", -180.0, 180.0, "°")))];
const BARO: Kinds = &[
    ("drift", Some(range("PA_PER_S", -1e4, 1e4, " Pa/s"))),
    ("freeze", None),
];
const IMU: Kinds = &[
    ("bias", Some(range("M_S2", -160.0, 160.0, " m/s²"))),
    ("bias_x", Some(range("M_S2", -160.0, 160.0, " m/s²"))),
    ("bias_y", Some(range("M_S2", -160.0, 160.0, " m/s²"))),
    ("bias_z", Some(range("M_S2", -160.0, 160.0, " m/s²"))),
];
const RANGEFINDER: Kinds = &[("off", None)];
const LINK: Kinds = &[
    (
        "drop",
        // F = 1 would answer nothing: ArduPilot would resend one frame forever and the
        // simulated time (and so the fault's end) would never come.
        Some(Range {
            placeholder: "FRACTION",
            min: 0.0,
            max: 1.0,
            max_inclusive: false,
            unit: "",
        }),
    ),
    ("latency", Some(range("SECONDS", 0.0, 10.0, " s"))),
];
const ACTUATOR: Kinds = &[
    ("fail", None),
    ("efficiency", Some(range("F", 0.0, 1.0, ""))),
    ("stuck", None),
    ("reversed", None),
    ("offset", Some(range("X", -1.0, 1.0, ""))),
];

/// The kinds of each target: name and value range (none: takes no value).
fn kinds_of(target: &str) -> Kinds {
    match target {
        "gps" => GPS,
        "compass" => COMPASS,
        "baro" => BARO,
        "imu" => IMU,
        "rangefinder" => RANGEFINDER,
        "link" => LINK,
        _ => ACTUATOR,
    }
}

fn kinds_usage(target: &str) -> String {
    kinds_of(target)
        .iter()
        .map(|(name, r)| match r {
            None => name.to_string(),
            Some(r) => format!("{name}={}", r.placeholder),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The one check every way of writing a fault goes through.
fn build(
    target: &str,
    kind: &str,
    value: Option<f64>,
    from_s: f64,
    to_s: Option<f64>,
    actuators: &[&str],
) -> Result<Fault, Why> {
    if target.is_empty() {
        return Err(why(Part::Target, "no TARGET before the `:`"));
    }
    let actuator = if TARGETS.contains(&target) {
        None
    } else {
        Some(actuators.iter().position(|n| *n == target).ok_or_else(|| {
            why(
                Part::Target,
                format!(
                    "no actuator named `{target}`; this vehicle has: {}; other targets: {}",
                    if actuators.is_empty() {
                        "none".to_string()
                    } else {
                        actuators.join(", ")
                    },
                    TARGETS.join(", ")
                ),
            )
        })?)
    };
    let Some((_, range)) = kinds_of(target).iter().find(|(k, _)| *k == kind) else {
        let whose = if actuator.is_some() {
            "an actuator's".to_string()
        } else {
            format!("{target}'s")
        };
        return Err(why(
            Part::Kind,
            if kind.is_empty() {
                format!(
                    "no KIND after `{target}:`; {whose} are: {}",
                    kinds_usage(target)
                )
            } else {
                format!(
                    "`{target}` has no fault `{kind}`; {whose} are: {}",
                    kinds_usage(target)
                )
            },
        ));
    };
    let v = match (range, value) {
        (None, None) => 0.0,
        (None, Some(_)) => return Err(why(Part::Value, format!("`{kind}` takes no value"))),
        (Some(r), None) => {
            return Err(why(
                Part::Value,
                format!(
                    "`{kind}` needs a value: {kind}={} with {} {}",
                    r.placeholder,
                    r.placeholder,
                    bounds(r)
                ),
            ))
        }
        (Some(r), Some(v)) => {
            let inside =
                v.is_finite() && v >= r.min && (v < r.max || (r.max_inclusive && v == r.max));
            if !inside {
                return Err(why(
                    Part::Value,
                    format!("{kind}={v}: {} must be {}", r.placeholder, bounds(r)),
                ));
            }
            v
        }
    };
    let effect = match actuator {
        Some(index) => FaultEffect::Actuator {
            index,
            fault: match kind {
                "fail" => ActuatorFault::Fail,
                "efficiency" => ActuatorFault::Efficiency(v),
                "stuck" => ActuatorFault::Stuck,
                "reversed" => ActuatorFault::Reversed,
                _ => ActuatorFault::Offset(v),
            },
        },
        None => match (target, kind) {
            ("gps", "loss") => FaultEffect::Sensor(SensorFault::GpsLoss),
            ("gps", "jump") => FaultEffect::Sensor(SensorFault::GpsJump { north_m: v }),
            ("gps", _) => FaultEffect::Sensor(SensorFault::GpsNoise { sigma_m: v }),
            ("compass", _) => FaultEffect::Sensor(SensorFault::CompassBias { deg: v }),
            ("baro", "drift") => FaultEffect::Sensor(SensorFault::BaroDrift { pa_per_s: v }),
            ("baro", _) => FaultEffect::Sensor(SensorFault::BaroFreeze),
            ("imu", k) => FaultEffect::Sensor(SensorFault::ImuBias {
                axis: match k {
                    "bias_x" => Some(0),
                    "bias_y" => Some(1),
                    "bias_z" => Some(2),
                    _ => None,
                },
                m_s2: v,
            }),
            ("rangefinder", _) => FaultEffect::Sensor(SensorFault::RangefinderOff),
            (_, "drop") => FaultEffect::Link(LinkFault::Drop { fraction: v }),
            _ => FaultEffect::Link(LinkFault::Latency { seconds: v }),
        },
    };
    if !(from_s.is_finite() && from_s >= 0.0) {
        return Err(why(
            Part::From,
            format!("FROM {from_s}: must be zero or positive (seconds of simulated time)"),
        ));
    }
    let from_us = seconds_to_us(from_s);
    let to_us = match to_s {
        None => FOREVER_US,
        Some(to) => {
            if !to.is_finite() {
                return Err(why(Part::To, format!("TO {to}: must be a finite number")));
            }
            let to_us = seconds_to_us(to);
            if to_us <= from_us {
                return Err(why(
                    Part::To,
                    format!("TO {to} s must be after FROM {from_s} s"),
                ));
            }
            to_us
        }
    };
    Ok(Fault {
        target: target.to_string(),
        effect,
        from_us,
        to_us,
    })
}

fn bounds(r: &Range) -> String {
    let (min, max, u) = (r.min, r.max, r.unit);
    if r.max_inclusive {
        format!("within {min}..{max}{u}")
    } else {
        format!("at least {min} and below {max}{u}")
    }
}

/// One `--fault TARGET:KIND[=VALUE]@FROM[:TO]` (seconds of simulated time; no TO: to the
/// end) against the vehicle's actuator names (file order). The error names the flag's text
/// and the reason.
pub fn parse_fault(text: &str, actuators: &[&str]) -> Result<Fault, String> {
    let fail = |reason: String| format!("--fault {text}: {reason}");
    let (what, when) = text
        .split_once('@')
        .ok_or_else(|| fail(format!("no `@FROM` ({USAGE})")))?;
    let (target, kind) = what
        .split_once(':')
        .ok_or_else(|| fail(format!("no `:` between TARGET and KIND ({USAGE})")))?;
    let (kind, value) = match kind.split_once('=') {
        Some((k, v)) => (k, Some(v)),
        None => (kind, None),
    };
    let number = |s: &str, what: &str| {
        s.trim()
            .parse::<f64>()
            .map_err(|_| fail(format!("{what} `{s}` is not a number ({USAGE})")))
    };
    let value = value.map(|v| number(v, "VALUE")).transpose()?;
    let (from, to) = match when.split_once(':') {
        Some((a, b)) => (number(a, "FROM")?, Some(number(b, "TO")?)),
        None => (number(when, "FROM")?, None),
    };
    build(target.trim(), kind.trim(), value, from, to, actuators).map_err(|w| fail(w.reason))
}

/// One `[[fault]]` table of a scenario file, for a serde schema to embed (e.g.
/// `#[serde(default)] fault: Vec<FaultTable>`) and deserialize with `toml::from_str`: every
/// key keeps its place in the text, so [`FaultTable::to_fault`] can name the line. Unknown
/// keys and wrong types are refused by the parser itself, at their line and column.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultTable {
    /// An actuator's name, or one of [`TARGETS`].
    pub target: Spanned<String>,
    /// `fail`, `efficiency`, `loss`, `drop`, … (see [`crate::faults`]).
    pub kind: Spanned<String>,
    /// The kind's number, for those that take one.
    pub value: Option<Spanned<f64>>,
    /// Start (s of simulated time).
    pub from_s: Spanned<f64>,
    /// End (s); none: to the end of the run.
    pub to_s: Option<Spanned<f64>>,
}

impl FaultTable {
    /// The fault this table describes, for a vehicle with these actuator names (file order).
    /// `source` is the text the table was parsed from (for the line number), `path` its file.
    /// Errors read `path:line: fault.key: reason`.
    pub fn to_fault(
        &self,
        actuators: &[&str],
        source: &str,
        path: &Path,
    ) -> Result<Fault, ConfigError> {
        build(
            self.target.get_ref().trim(),
            self.kind.get_ref().trim(),
            self.value.as_ref().map(|v| *v.get_ref()),
            *self.from_s.get_ref(),
            self.to_s.as_ref().map(|v| *v.get_ref()),
            actuators,
        )
        .map_err(|w| {
            let (key, start) = match w.part {
                Part::Target => ("target", self.target.span().start),
                Part::Kind => ("kind", self.kind.span().start),
                Part::Value => match &self.value {
                    Some(v) => ("value", v.span().start),
                    // A missing value is the kind's business: point there.
                    None => ("value", self.kind.span().start),
                },
                Part::From => ("from_s", self.from_s.span().start),
                Part::To => (
                    "to_s",
                    self.to_s
                        .as_ref()
                        .map_or(self.from_s.span().start, |t| t.span().start),
                ),
            };
            ConfigError::At {
                path: path.to_path_buf(),
                line: line_of(source, start),
                key: format!("fault.{key}"),
                reason: w.reason,
            }
        })
    }
}

/// 1-based line of a byte offset.
pub fn line_of(source: &str, offset: usize) -> usize {
    let end = offset.min(source.len());
    source.as_bytes()[..end]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Every `[[fault]]` table of a TOML document (other keys are left to their own reader), for
/// a vehicle with these actuator names. `path` is only used in error messages, which name
/// the file, line and key.
pub fn faults_from_toml(
    source: &str,
    path: &Path,
    actuators: &[&str],
) -> Result<Vec<Fault>, ConfigError> {
    #[derive(Deserialize)]
    struct Document {
        #[serde(default)]
        fault: Vec<FaultTable>,
    }
    let doc: Document = toml::from_str(source).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })?;
    doc.fault
        .iter()
        .map(|f| f.to_fault(actuators, source, path))
        .collect()
}

/// One fault from a table already parsed into a `toml::Table` (one element of a
/// `[[fault]]` array). A parsed table keeps no positions, so errors name the file and
/// `key` + the key (e.g. `fault[2].kind`), not the line: to have the line, deserialize
/// [`FaultTable`] or call [`faults_from_toml`] on the text.
pub fn fault_from_table(
    table: &toml::Table,
    key: &str,
    path: &Path,
    actuators: &[&str],
) -> Result<Fault, ConfigError> {
    let invalid = |name: &str, reason: String| ConfigError::Invalid {
        path: path.to_path_buf(),
        key: format!("{key}.{name}"),
        reason,
    };
    const KEYS: [&str; 5] = ["target", "kind", "value", "from_s", "to_s"];
    if let Some(unknown) = table.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(invalid(
            unknown,
            format!("unknown key; a fault has {}", KEYS.join(", ")),
        ));
    }
    let text = |name: &str| match table.get(name) {
        Some(toml::Value::String(s)) => Ok(s.trim()),
        Some(other) => Err(invalid(
            name,
            format!("expected a string, got {}", other.type_str()),
        )),
        None => Err(invalid(name, "missing".into())),
    };
    let number = |name: &str| match table.get(name) {
        Some(toml::Value::Float(x)) => Ok(Some(*x)),
        Some(toml::Value::Integer(i)) => Ok(Some(*i as f64)),
        Some(other) => Err(invalid(
            name,
            format!("expected a number, got {}", other.type_str()),
        )),
        None => Ok(None),
    };
    let from_s = number("from_s")?.ok_or_else(|| invalid("from_s", "missing".into()))?;
    build(
        text("target")?,
        text("kind")?,
        number("value")?,
        from_s,
        number("to_s")?,
        actuators,
    )
    .map_err(|w| {
        let name = match w.part {
            Part::Target => "target",
            Part::Kind => "kind",
            Part::Value => "value",
            Part::From => "from_s",
            Part::To => "to_s",
        };
        invalid(name, w.reason)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROV: [&str; 3] = ["motor1", "motor2", "motor3"];

    #[test]
    fn the_examples_parse_to_what_they_say() {
        let f = parse_fault("motor3:fail@20:40", &ROV).unwrap();
        assert_eq!(
            (f.effect, f.from_us, f.to_us),
            (
                FaultEffect::Actuator {
                    index: 2,
                    fault: ActuatorFault::Fail
                },
                20_000_000,
                40_000_000
            )
        );
        let f = parse_fault("motor1:efficiency=0.5@10", &ROV).unwrap();
        assert_eq!(f.to_us, FOREVER_US);
        assert_eq!(
            f.effect,
            FaultEffect::Actuator {
                index: 0,
                fault: ActuatorFault::Efficiency(0.5)
            }
        );
        let f = parse_fault("gps:loss@30:60", &ROV).unwrap();
        assert_eq!(f.effect, FaultEffect::Sensor(SensorFault::GpsLoss));
        let f = parse_fault("link:drop=0.1@0:100", &ROV).unwrap();
        assert_eq!(
            (f.effect, f.from_us),
            (FaultEffect::Link(LinkFault::Drop { fraction: 0.1 }), 0)
        );
        let f = parse_fault("imu:bias_z=-0.2@1.5:2.25", &ROV).unwrap();
        assert_eq!(
            (f.effect, f.from_us, f.to_us),
            (
                FaultEffect::Sensor(SensorFault::ImuBias {
                    axis: Some(2),
                    m_s2: -0.2
                }),
                1_500_000,
                2_250_000
            )
        );
        assert_eq!(f.spec(), "imu:bias_z=-0.2");
    }

    fn error(text: &str) -> String {
        parse_fault(text, &ROV).unwrap_err()
    }

    #[test]
    fn bad_faults_say_what_is_wrong() {
        let e = error("motor9:fail@20");
        assert!(
            e.starts_with("--fault motor9:fail@20: no actuator named `motor9`")
                && e.contains("this vehicle has: motor1, motor2, motor3")
                && e.contains("gps, compass"),
            "{e}"
        );
        let e = error("motor1:explode@20");
        assert!(
            e.contains("`motor1` has no fault `explode`")
                && e.contains("fail, efficiency=F, stuck, reversed, offset=X"),
            "{e}"
        );
        assert!(error("gps:fail@1").contains("gps's are: loss, jump=METRES, noise=METRES"));
        assert!(error("motor1:efficiency@1").contains("`efficiency` needs a value"));
        assert!(error("motor1:efficiency=1.5@1").contains("F must be within 0..1"));
        assert!(error("motor1:efficiency=abc@1").contains("VALUE `abc` is not a number"));
        assert!(error("motor1:fail=1@1").contains("`fail` takes no value"));
        assert!(error("link:drop=1@1").contains("below 1"));
        assert!(error("motor1:fail@40:20").contains("TO 20 s must be after FROM 40 s"));
        assert!(error("motor1:fail@20:20").contains("must be after"));
        assert!(error("motor1:fail@-1").contains("must be zero or positive"));
        assert!(error("motor1:fail").contains("no `@FROM`"));
        assert!(error("motor1@3").contains("no `:` between TARGET and KIND"));
        assert!(error(":fail@3").contains("no TARGET"));
        assert!(error("motor1:fail@inf").contains("must be zero or positive"));
        assert!(error("motor1:fail@1:x").contains("TO `x` is not a number"));
    }

    #[test]
    fn scenario_tables_name_the_file_line_and_key() {
        let text = "title = \"x\"\n\n[[fault]]\ntarget = \"motor2\"\nkind = \"stuck\"\nfrom_s = 5\n\n[[fault]]\ntarget = \"link\"\nkind = \"drop\"\nvalue = 2.0\nfrom_s = 1.0\nto_s = 3\n";
        let path = Path::new("scenarios/a.toml");
        let e = faults_from_toml(text, path, &ROV).unwrap_err().to_string();
        assert!(
            e.starts_with("scenarios/a.toml:11: fault.value: drop=2: FRACTION must be"),
            "{e}"
        );
        let good = text.replace("value = 2.0", "value = 0.25");
        let faults = faults_from_toml(&good, path, &ROV).unwrap();
        assert_eq!(faults.len(), 2);
        assert_eq!(
            (faults[0].effect, faults[0].from_us, faults[0].to_us),
            (
                FaultEffect::Actuator {
                    index: 1,
                    fault: ActuatorFault::Stuck
                },
                5_000_000,
                FOREVER_US
            )
        );
        assert_eq!(faults[1].to_us, 3_000_000);
        let e = faults_from_toml(&good.replace("motor2", "motor7"), path, &ROV)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("scenarios/a.toml:4: fault.target: no actuator named `motor7`"));
        let e = faults_from_toml(&good.replace("to_s = 3", "to_s = 0.5"), path, &ROV)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("scenarios/a.toml:13: fault.to_s:"), "{e}");
        // Wrong types and unknown keys: the parser's own message, with its line.
        let e = faults_from_toml(&good.replace("from_s = 5", "from_s = \"5\""), path, &ROV)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 6") && e.contains("from_s"), "{e}");
        let e = faults_from_toml(
            &good.replace("kind = \"stuck\"", "knd = \"stuck\""),
            path,
            &ROV,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("knd"), "{e}");
    }

    #[test]
    fn parsed_tables_name_the_file_and_key() {
        let doc: toml::Table = toml::from_str(
            "[[fault]]\ntarget = \"gps\"\nkind = \"loss\"\nfrom_s = 30\nto_s = 60\n",
        )
        .unwrap();
        let table = doc["fault"].as_array().unwrap()[0].as_table().unwrap();
        let path = Path::new("s.toml");
        let f = fault_from_table(table, "fault[0]", path, &ROV).unwrap();
        assert_eq!(
            (f.effect, f.from_us, f.to_us),
            (
                FaultEffect::Sensor(SensorFault::GpsLoss),
                30_000_000,
                60_000_000
            )
        );
        let mut bad = table.clone();
        bad.insert("to_s".into(), toml::Value::Integer(10));
        let e = fault_from_table(&bad, "fault[0]", path, &ROV)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "s.toml: fault[0].to_s: TO 10 s must be after FROM 30 s");
        bad.insert("colour".into(), toml::Value::Integer(1));
        let e = fault_from_table(&bad, "fault[0]", path, &ROV)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fault[0].colour: unknown key"), "{e}");
        let mut bad = table.clone();
        bad.insert("kind".into(), toml::Value::Integer(1));
        let e = fault_from_table(&bad, "fault[0]", path, &ROV)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fault[0].kind: expected a string, got integer"),
            "{e}"
        );
    }
}
