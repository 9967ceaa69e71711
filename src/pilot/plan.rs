//! What a pilot flies: stick phases (`NAME:SECONDS:FORWARD,LATERAL,VERTICAL,YAW`, as
//! `tools/pilot.py --phase`) and missions (inline `LAT,LON;…`, a QGroundControl `.plan`, or a
//! WPL 110 `.waypoints` file). Errors name the file, the item or line, and the reason.

use super::autopilot::Sticks;
use std::path::Path;

/// Sticks held for a time of the autopilot's clock, after switching to `mode` if given.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    pub name: String,
    pub seconds: f64,
    pub sticks: Sticks,
    /// A name `mode=ALT_HOLD` switches to that mode first.
    pub mode: Option<String>,
}

impl Phase {
    /// `NAME:SECONDS:F,L,V,Y` with each stick in −1..1; a NAME of `mode=X` switches mode.
    pub fn parse(text: &str) -> Result<Phase, String> {
        let bad = || format!("--phase {text}: expected NAME:SECONDS:F,L,V,Y with sticks in -1..1");
        let mut parts = text.splitn(3, ':');
        let (Some(name), Some(secs), Some(sticks)) = (parts.next(), parts.next(), parts.next())
        else {
            return Err(bad());
        };
        let seconds: f64 = secs.trim().parse().map_err(|_| bad())?;
        let v: Vec<f64> = sticks
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        if v.len() != 4 || v.iter().any(|x| !x.is_finite() || x.abs() > 1.0) {
            return Err(bad());
        }
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(bad());
        }
        Ok(Phase {
            name: name.to_string(),
            seconds,
            sticks: Sticks {
                forward: v[0],
                lateral: v[1],
                vertical: v[2],
                yaw: v[3],
            },
            mode: name.strip_prefix("mode=").map(str::to_string),
        })
    }
}

/// A mission waypoint (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

/// `LAT,LON;LAT,LON;…`.
pub fn parse_waypoints(text: &str) -> Result<Vec<Waypoint>, String> {
    let mut out = Vec::new();
    for (k, wp) in text.split(';').filter(|w| !w.trim().is_empty()).enumerate() {
        let v: Vec<f64> = wp
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("--mission: waypoint {}: `{wp}` is not LAT,LON", k + 1))?;
        match v.as_slice() {
            [lat, lon] if lat.abs() <= 90.0 && lon.abs() <= 180.0 => out.push(Waypoint {
                lat_deg: *lat,
                lon_deg: *lon,
            }),
            _ => {
                return Err(format!(
                    "--mission: waypoint {}: `{wp}` is not LAT,LON",
                    k + 1
                ))
            }
        }
    }
    if out.is_empty() {
        return Err("--mission: no waypoints".into());
    }
    Ok(out)
}

/// MAV_CMD_NAV_WAYPOINT.
const NAV_WAYPOINT: u64 = 16;

/// A mission file: QGroundControl's `.plan` (JSON) or WPL 110 `.waypoints`, by its first bytes.
/// Only waypoints (MAV_CMD_NAV_WAYPOINT) are taken; anything else is refused with its item.
pub fn read_mission(path: &Path) -> Result<Vec<Waypoint>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let name = path.display();
    let wps = if text.trim_start().starts_with('{') {
        parse_plan(&text).map_err(|e| format!("{name}: {e}"))?
    } else {
        parse_wpl(&text).map_err(|e| format!("{name}: {e}"))?
    };
    if wps.is_empty() {
        return Err(format!("{name}: no waypoints"));
    }
    Ok(wps)
}

/// QGroundControl's plan: `mission.items[]` of `SimpleItem`s, `params[4..6]` = lat, lon.
pub fn parse_plan(text: &str) -> Result<Vec<Waypoint>, String> {
    let plan: serde_json::Value =
        serde_json::from_str(text).map_err(|e| format!("not a QGroundControl plan: {e}"))?;
    let items = plan
        .pointer("/mission/items")
        .and_then(|v| v.as_array())
        .ok_or("no mission.items (a QGroundControl .plan has them)")?;
    let mut out = Vec::new();
    for (k, item) in items.iter().enumerate() {
        let kind = item.get("type").and_then(|t| t.as_str()).unwrap_or("");
        if kind != "SimpleItem" {
            return Err(format!(
                "mission.items[{k}]: a `{kind}` item; only waypoints (SimpleItem, command 16) are flown"
            ));
        }
        let command = item.get("command").and_then(|c| c.as_u64());
        if command != Some(NAV_WAYPOINT) {
            return Err(format!(
                "mission.items[{k}]: command {command:?}; only waypoints (command 16) are flown"
            ));
        }
        let p = item.get("params").and_then(|p| p.as_array());
        let coord = |i: usize| p.and_then(|p| p.get(i)).and_then(|v| v.as_f64());
        match (coord(4), coord(5)) {
            (Some(lat), Some(lon)) => out.push(Waypoint {
                lat_deg: lat,
                lon_deg: lon,
            }),
            _ => {
                return Err(format!(
                    "mission.items[{k}]: params[4] and [5] are not lat, lon"
                ))
            }
        }
    }
    Ok(out)
}

/// WPL 110: a header line, then `INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT
/// AUTOCONTINUE` (tabs); row 0 is home and is left to the autopilot.
pub fn parse_wpl(text: &str) -> Result<Vec<Waypoint>, String> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.trim().starts_with("QGC WPL 110") => {}
        _ => return Err("line 1: expected `QGC WPL 110`".into()),
    }
    let mut out = Vec::new();
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        let err = |what: &str| format!("line {}: {what}", n + 1);
        if f.len() != 12 {
            return Err(err(&format!("{} fields, expected 12", f.len())));
        }
        let index: u64 = f[0].parse().map_err(|_| err("the index is not a number"))?;
        if index == 0 {
            continue;
        }
        let command: u64 = f[3]
            .parse()
            .map_err(|_| err("the command is not a number"))?;
        if command != NAV_WAYPOINT {
            return Err(err(&format!(
                "command {command}; only waypoints (16) are flown"
            )));
        }
        let lat: f64 = f[8]
            .parse()
            .map_err(|_| err("the latitude is not a number"))?;
        let lon: f64 = f[9]
            .parse()
            .map_err(|_| err("the longitude is not a number"))?;
        out.push(Waypoint {
            lat_deg: lat,
            lon_deg: lon,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_parse_as_pilot_py_writes_them() {
        let p = Phase::parse("mode=ALT_HOLD:15:0,0,-0.6,0").unwrap();
        assert_eq!(p.mode.as_deref(), Some("ALT_HOLD"));
        assert_eq!(p.seconds, 15.0);
        assert_eq!(p.sticks.vertical, -0.6);
        assert!(Phase::parse("forward:8:1.5,0,0,0").is_err());
        assert!(Phase::parse("forward:8:0,0,0").is_err());
        assert!(Phase::parse("forward:-1:0,0,0,0").is_err());
    }

    #[test]
    fn missions_from_inline_plan_and_wpl() {
        let w = parse_waypoints("-35.36,149.16;-35.361,149.161").unwrap();
        assert_eq!(w.len(), 2);
        assert!(parse_waypoints("91,0").is_err());
        let plan = r#"{"fileType":"Plan","mission":{"items":[
            {"type":"SimpleItem","command":16,"params":[0,0,0,null,63.44,10.40,0]},
            {"type":"SimpleItem","command":16,"params":[0,0,0,null,63.45,10.41,0]}]}}"#;
        assert_eq!(parse_plan(plan).unwrap()[1].lon_deg, 10.41);
        let survey = r#"{"mission":{"items":[{"type":"ComplexItem","complexItemType":"survey"}]}}"#;
        assert!(parse_plan(survey).unwrap_err().contains("mission.items[0]"));
        let wpl = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t63.43\t10.39\t0\t1\n\
                   1\t0\t3\t16\t0\t0\t0\t0\t63.44\t10.40\t0\t1\n";
        assert_eq!(
            parse_wpl(wpl).unwrap(),
            vec![Waypoint {
                lat_deg: 63.44,
                lon_deg: 10.40
            }]
        );
        assert!(
            parse_wpl("QGC WPL 110\n1\t0\t3\t21\t0\t0\t0\t0\t1\t2\t0\t1\n")
                .unwrap_err()
                .contains("line 2: command 21")
        );
    }
}
