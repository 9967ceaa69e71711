//! The criteria of a pass, measured on the simulator's truth (and, with an autopilot, the
//! pilot's flight in the autopilot's clock): each gives a number beside its verdict, so that a
//! report can draw its distribution against the swept variable.

use super::file::CriteriaSection;
use crate::pilot::Flight;
use nalgebra::Vector2;
use serde::Serialize;
use std::path::Path;

/// The truth CSV's columns a verdict needs (`simulate --out`, `run --log`, a run's truth.csv).
#[derive(Debug, Clone, Default)]
pub struct Truth {
    pub t: Vec<f64>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub psi: Vec<f64>,
    /// Battery energy drawn so far (Wh), where the file has the column.
    pub energy_wh: Option<Vec<f64>>,
}

impl Truth {
    /// Reads the columns by name; a last row cut short (a run stopped mid-write) is left out.
    pub fn read(path: &Path) -> Result<Truth, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn parse(text: &str) -> Result<Truth, String> {
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name);
        let need = |name: &str| col(name).ok_or_else(|| format!("no `{name}` column"));
        let (ct, cx, cy, cz, cpsi) = (need("t")?, need("x")?, need("y")?, need("z")?, need("psi")?);
        let ce = col("energy_wh");
        let mut out = Truth {
            energy_wh: ce.map(|_| Vec::new()),
            ..Truth::default()
        };
        for line in lines {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != header.len() {
                continue;
            }
            let num = |c: usize| f[c].parse::<f64>().ok();
            let (Some(t), Some(x), Some(y), Some(z), Some(psi)) =
                (num(ct), num(cx), num(cy), num(cz), num(cpsi))
            else {
                continue;
            };
            out.t.push(t);
            out.x.push(x);
            out.y.push(y);
            out.z.push(z);
            out.psi.push(psi);
            if let (Some(e), Some(c)) = (out.energy_wh.as_mut(), ce) {
                e.push(num(c).unwrap_or(f64::NAN));
            }
        }
        Ok(out)
    }

    /// Each named column's mean absolute value over t in [from, to] (s): how hard the
    /// actuators worked (their commands, −1..1) and how hard a tether pulled (N). Columns the
    /// file lacks are left out.
    pub fn column_means(text: &str, names: &[&str], from: f64, to: f64) -> Vec<(String, f64)> {
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let Some(ct) = header.iter().position(|h| *h == "t") else {
            return Vec::new();
        };
        let cols: Vec<(usize, &str)> = names
            .iter()
            .filter_map(|n| header.iter().position(|h| h == n).map(|c| (c, *n)))
            .collect();
        let mut sums = vec![0.0; cols.len()];
        let mut n = 0usize;
        for line in lines {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != header.len() {
                continue;
            }
            let Ok(t) = f[ct].parse::<f64>() else {
                continue;
            };
            if t < from || t > to {
                continue;
            }
            n += 1;
            for (k, (c, _)) in cols.iter().enumerate() {
                sums[k] += f[*c].parse::<f64>().map_or(0.0, f64::abs);
            }
        }
        cols.iter()
            .zip(sums)
            .filter(|_| n > 0)
            .map(|((_, name), s)| (name.to_string(), s / n as f64))
            .collect()
    }

    /// Row indices with t in [from, to] (s).
    pub fn window(&self, from: f64, to: f64) -> Vec<usize> {
        (0..self.t.len())
            .filter(|&i| self.t[i] >= from && self.t[i] <= to)
            .collect()
    }

    fn xy(&self, i: usize) -> Vector2<f64> {
        Vector2::new(self.x[i], self.y[i])
    }

    /// Every `step`-th point of the track (north, east), for drawing.
    pub fn track(&self, max_points: usize) -> Vec<[f64; 2]> {
        let step = (self.t.len() / max_points.max(1)).max(1);
        (0..self.t.len())
            .step_by(step)
            .map(|i| [round2(self.x[i]), round2(self.y[i])])
            .collect()
    }
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// One criterion's number and verdict.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Measure {
    /// Its key in the campaign file's `[criteria]`.
    pub name: String,
    /// What it measured (NaN is written as null: nothing to measure, a fail).
    pub value: Option<f64>,
    pub limit: Option<f64>,
    pub unit: String,
    pub pass: bool,
    /// In words, for the report.
    pub detail: String,
}

impl Measure {
    fn new(
        name: &str,
        value: Option<f64>,
        limit: Option<f64>,
        unit: &str,
        pass: bool,
        detail: String,
    ) -> Measure {
        Measure {
            name: name.to_string(),
            value: value.filter(|v| v.is_finite()),
            limit,
            unit: unit.to_string(),
            pass,
            detail,
        }
    }
}

/// What a case's verdict is judged on.
pub struct Evidence<'a> {
    pub truth: &'a Truth,
    /// The route, north and east of home (m); empty without one.
    pub route_ne_m: &'a [[f64; 2]],
    /// The pilot's flight (none open loop).
    pub flight: Option<&'a Flight>,
    /// The simulation's blow-up, if it had one.
    pub blow_up: Option<String>,
}

/// The window a case is judged over (s): the hold's (from 5 s into its phase, `hold_for_s`
/// long) where there is one, else the mission's, else the whole run.
pub fn judged_window(c: &CriteriaSection, truth: &Truth, flight: Option<&Flight>) -> (f64, f64) {
    let whole = (
        truth.t.first().copied().unwrap_or(0.0),
        truth.t.last().copied().unwrap_or(0.0),
    );
    if let (Some(for_s), Some(f)) = (c.hold_for_s.as_ref().map(|x| *x.get_ref()), flight) {
        let phase = c.hold_phase.as_ref().map(|p| p.get_ref().as_str());
        let start = match phase {
            Some(name) => f.phase(name).map(|(a, _)| a),
            None => f.phases.last().map(|(_, a, _)| *a),
        };
        if let Some(a) = start {
            return (a + 5.0, a + 5.0 + for_s);
        }
    }
    match flight.and_then(|f| f.mission) {
        Some((a, b)) => (a, b),
        None => whole,
    }
}

/// Every criterion the campaign names, measured.
pub fn evaluate(c: &CriteriaSection, e: &Evidence) -> Vec<Measure> {
    let mut out = Vec::new();
    let val = |v: &Option<toml::Spanned<f64>>| v.as_ref().map(|x| *x.get_ref());
    // The mission's window: from its start to 5 s after its end (open loop: the whole run).
    let window = match e.flight.and_then(|f| f.mission) {
        Some((a, b)) => e.truth.window(a, b + 5.0),
        None => (0..e.truth.t.len()).collect(),
    };
    if !e.route_ne_m.is_empty() {
        let track = route_track(e.truth, &window, e.route_ne_m);
        if let Some(r) = val(&c.waypoints_within_m) {
            let reached = e.flight.map(|f| f.reached.len());
            // ArduPilot also reports its home item 0: the last n reports are the route's.
            let reported = e
                .flight
                .is_none_or(|f| f.reached.len() >= e.route_ne_m.len());
            let worst = track.closest.iter().cloned().fold(0.0, f64::max);
            out.push(Measure::new(
                "waypoints_within_m",
                Some(worst),
                Some(r),
                "m",
                reported && worst <= r && !window.is_empty(),
                format!(
                    "closest pass {} m{}",
                    join(&track.closest, 1),
                    reached.map_or(String::new(), |n| format!("; {n} reported reached"))
                ),
            ));
        }
        if let Some(r) = val(&c.cross_track_max_m) {
            out.push(Measure::new(
                "cross_track_max_m",
                Some(track.max),
                Some(r),
                "m",
                track.max <= r && !window.is_empty(),
                format!("worst {:.2} m off the route", track.max),
            ));
        }
        if let Some(r) = val(&c.cross_track_rms_m) {
            out.push(Measure::new(
                "cross_track_rms_m",
                Some(track.rms),
                Some(r),
                "m",
                track.rms <= r && !window.is_empty(),
                format!("rms {:.2} m off the route", track.rms),
            ));
        }
        if let Some(r) = val(&c.heading_rms_deg) {
            let worst = track.heading_rms.iter().cloned().fold(0.0, f64::max);
            out.push(Measure::new(
                "heading_rms_deg",
                Some(worst),
                Some(r),
                "°",
                worst <= r && track.heading_rms.iter().all(|h| h.is_finite()),
                format!("rms per leg {}°", join(&track.heading_rms, 1)),
            ));
        }
    }
    if let (Some(band), Some(for_s)) = (&c.depth_band_m, val(&c.depth_band_for_s)) {
        let [lo, hi] = *band.get_ref();
        let held = longest_run(e.truth, |i| e.truth.z[i] >= lo && e.truth.z[i] <= hi);
        out.push(Measure::new(
            "depth_band_for_s",
            Some(held),
            Some(for_s),
            "s",
            held >= for_s,
            format!("{held:.1} s in a row between {lo} and {hi} m deep"),
        ));
    }
    if let (Some(r), Some(for_s)) = (val(&c.hold_within_m), val(&c.hold_for_s)) {
        let phase = c.hold_phase.as_ref().map(|p| p.get_ref().as_str());
        let start = match (e.flight, phase) {
            (Some(f), Some(name)) => f.phase(name).map(|(a, _)| a),
            (Some(f), None) => f.phases.last().map(|(_, a, _)| *a),
            (None, _) => e.truth.t.first().copied(),
        };
        let m = match start {
            None => Measure::new(
                "hold_within_m",
                None,
                Some(r),
                "m",
                false,
                format!("the phase {} was not flown", phase.unwrap_or("(last)")),
            ),
            Some(a) => {
                let w = e.truth.window(a + 5.0, a + 5.0 + for_s);
                let span = w.last().map_or(0.0, |&j| e.truth.t[j] - e.truth.t[w[0]]);
                let n = w.len().max(1) as f64;
                let mean = w.iter().map(|&i| e.truth.xy(i)).sum::<Vector2<f64>>() / n;
                let worst = w
                    .iter()
                    .map(|&i| (e.truth.xy(i) - mean).norm())
                    .fold(0.0, f64::max);
                Measure::new(
                    "hold_within_m",
                    Some(worst),
                    Some(r),
                    "m",
                    !w.is_empty() && span >= for_s - 1.0 && worst <= r,
                    format!("within {worst:.2} m of its mean for {span:.0} s"),
                )
            }
        };
        out.push(m);
    }
    if let Some(limit) = val(&c.mission_time_limit_s) {
        let took = e.flight.and_then(|f| f.mission).map(|(a, b)| b - a);
        out.push(Measure::new(
            "mission_time_limit_s",
            took,
            Some(limit),
            "s",
            took.is_some_and(|t| t <= limit),
            match took {
                Some(t) => format!("the mission took {t:.0} s"),
                None => "the mission did not finish".into(),
            },
        ));
    }
    if let Some(limit) = val(&c.energy_wh_max) {
        let drawn = e
            .truth
            .energy_wh
            .as_ref()
            .and_then(|v| v.iter().rev().find(|x| x.is_finite()).copied());
        out.push(Measure::new(
            "energy_wh_max",
            drawn,
            Some(limit),
            "Wh",
            drawn.is_some_and(|d| d <= limit),
            match drawn {
                Some(d) => format!("{d:.2} Wh drawn from the battery"),
                None => {
                    "no battery energy in the truth (the vehicle has no [battery] capacity)".into()
                }
            },
        ));
    }
    if c.no_blow_up.unwrap_or(true) {
        out.push(Measure::new(
            "no_blow_up",
            Some(f64::from(u8::from(e.blow_up.is_some()))),
            Some(0.0),
            "",
            e.blow_up.is_none(),
            e.blow_up
                .clone()
                .unwrap_or_else(|| "finite throughout".into()),
        ));
    }
    if c.no_failsafe.unwrap_or(true) {
        if let Some(f) = e.flight {
            let fs = f.failsafes();
            out.push(Measure::new(
                "no_failsafe",
                Some(fs.len() as f64),
                Some(0.0),
                "",
                fs.is_empty(),
                if fs.is_empty() {
                    "no failsafe".into()
                } else {
                    fs.join("; ")
                },
            ));
        }
    }
    out
}

fn join(v: &[f64], decimals: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.decimals$}"))
        .collect::<Vec<_>>()
        .join("/")
}

/// The longest time (s) the condition holds in a row.
fn longest_run(truth: &Truth, ok: impl Fn(usize) -> bool) -> f64 {
    let mut best: f64 = 0.0;
    let mut from: Option<f64> = None;
    for i in 0..truth.t.len() {
        if ok(i) {
            let a = *from.get_or_insert(truth.t[i]);
            best = best.max(truth.t[i] - a);
        } else {
            from = None;
        }
    }
    best
}

/// The track against the route: the closest pass at each waypoint, the largest and rms
/// distance from the route (the legs as a polyline from where the mission started, so a corner
/// the autopilot cuts by turning early is on it), and the heading's rms error from each leg's
/// bearing over its straight part (5 m past the corner to 5 m before the next, where autopilots
/// turn).
struct RouteTrack {
    closest: Vec<f64>,
    max: f64,
    rms: f64,
    heading_rms: Vec<f64>,
}

fn route_track(truth: &Truth, window: &[usize], route: &[[f64; 2]]) -> RouteTrack {
    let n = route.len();
    let start = window.first().map_or(Vector2::zeros(), |&i| truth.xy(i));
    let mut corners = vec![start];
    corners.extend(route.iter().map(|[a, b]| Vector2::new(*a, *b)));
    let legs: Vec<(Vector2<f64>, Vector2<f64>, f64)> = corners
        .windows(2)
        .map(|c| {
            let len = (c[1] - c[0]).norm().max(1e-9);
            (c[0], (c[1] - c[0]) / len, len)
        })
        .collect();
    let mut worst: f64 = 0.0;
    let mut sum_sq = 0.0;
    let mut closest = vec![f64::INFINITY; n];
    let mut heading = vec![(0.0, 0usize); n];
    for &i in window {
        let p = truth.xy(i);
        for (k, c) in closest.iter_mut().enumerate() {
            *c = c.min((p - corners[k + 1]).norm());
        }
        let (k, off, along) = legs
            .iter()
            .enumerate()
            .map(|(k, (s, dir, len))| {
                let along = (p - s).dot(dir).clamp(0.0, *len);
                (k, (p - (s + dir * along)).norm(), along)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("at least one leg");
        worst = worst.max(off);
        sum_sq += off * off;
        let (_, dir, len) = legs[k];
        if along > 5.0 && along < len - 5.0 {
            let err = crate::math::unwrap_angle(0.0, truth.psi[i] - dir.y.atan2(dir.x));
            heading[k].0 += err * err;
            heading[k].1 += 1;
        }
    }
    RouteTrack {
        closest,
        max: worst,
        rms: (sum_sq / window.len().max(1) as f64).sqrt(),
        heading_rms: heading
            .iter()
            .map(|(s, c)| {
                if *c > 0 {
                    (s / *c as f64).sqrt().to_degrees()
                } else {
                    f64::NAN
                }
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vehicle running the square at 1 m/s, a metre to the right of it on the second leg.
    fn square_truth() -> Truth {
        let mut t = Truth::default();
        let mut push = |time: f64, x: f64, y: f64, psi: f64| {
            t.t.push(time);
            t.x.push(x);
            t.y.push(y);
            t.z.push(0.0);
            t.psi.push(psi);
        };
        let mut time = 0.0;
        for i in 0..=20 {
            push(time, i as f64, 0.0, 0.0);
            time += 1.0;
        }
        for i in 1..=20 {
            push(time, 21.0, i as f64, std::f64::consts::FRAC_PI_2);
            time += 1.0;
        }
        t
    }

    fn criteria(text: &str) -> CriteriaSection {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn the_route_criteria_measure_what_they_say() {
        let truth = square_truth();
        let route = [[20.0, 0.0], [20.0, 20.0]];
        let c =
            criteria("waypoints_within_m = 1.5\ncross_track_max_m = 0.5\nheading_rms_deg = 1\n");
        let m = evaluate(
            &c,
            &Evidence {
                truth: &truth,
                route_ne_m: &route,
                flight: None,
                blow_up: None,
            },
        );
        let by = |n: &str| m.iter().find(|x| x.name == n).unwrap().clone();
        let wp = by("waypoints_within_m");
        assert!(wp.pass && (wp.value.unwrap() - 1.0).abs() < 1e-9, "{wp:?}");
        // A metre off the second leg: the largest distance is 1 m, over 0.5.
        let xt = by("cross_track_max_m");
        assert!(!xt.pass && (xt.value.unwrap() - 1.0).abs() < 1e-9, "{xt:?}");
        assert!(by("heading_rms_deg").pass);
        assert!(by("no_blow_up").pass);
        assert!(
            m.iter().all(|x| x.name != "no_failsafe"),
            "no flight, no failsafe check"
        );
    }

    #[test]
    fn held_and_banded_runs_are_measured_in_time() {
        let mut t = Truth::default();
        for i in 0..100 {
            t.t.push(i as f64);
            t.x.push(if i < 50 { 0.0 } else { 3.0 });
            t.y.push(0.0);
            t.z.push(if (20..70).contains(&i) { 4.5 } else { 1.0 });
            t.psi.push(0.0);
        }
        let c = criteria("depth_band_m = [4.0, 5.0]\ndepth_band_for_s = 40\nhold_within_m = 1\nhold_for_s = 30\n");
        let m = evaluate(
            &c,
            &Evidence {
                truth: &t,
                route_ne_m: &[],
                flight: None,
                blow_up: Some("numerical blow-up at step 3".into()),
            },
        );
        let band = m.iter().find(|x| x.name == "depth_band_for_s").unwrap();
        assert!(band.pass && band.value == Some(49.0), "{band:?}");
        // Held from 5 s to 35 s: at x = 0 throughout.
        let hold = m.iter().find(|x| x.name == "hold_within_m").unwrap();
        assert!(hold.pass && hold.value == Some(0.0), "{hold:?}");
        assert!(!m.iter().find(|x| x.name == "no_blow_up").unwrap().pass);
    }
}
