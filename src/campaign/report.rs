//! `campaign report DIR`: whatever case results exist, merged into `summary.csv`,
//! `summary.json` and `report.html` — one self-contained page (inline SVG, no script, no
//! network) with the pass rates by vehicle × sea, every criterion against each swept variable,
//! the worst cases drawn over their route, and, given a baseline, what changed case by case.

use super::runner::{CaseResult, Verdict};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

/// Every `cases/*.json` of a campaign's output directory, in case order.
pub fn load(dir: &Path) -> Result<Vec<CaseResult>, String> {
    let cases = dir.join("cases");
    let entries = std::fs::read_dir(&cases).map_err(|e| format!("{}: {e}", cases.display()))?;
    let mut out = Vec::new();
    for e in entries.flatten() {
        let p = e.path();
        if p.extension().is_none_or(|x| x != "json") {
            continue;
        }
        let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        let r: CaseResult =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
        out.push(r);
    }
    out.sort_by_key(|r| r.index);
    Ok(out)
}

/// The numbers the report and `summary.json` give.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    pub campaign: String,
    pub cases: usize,
    pub passed: usize,
    pub failed: usize,
    pub errors: usize,
    /// Of the cases judged (pass + fail).
    pub pass_rate: f64,
    /// (vehicle, sea) → (passed, of).
    pub by_vehicle_sea: Vec<(String, String, usize, usize)>,
    /// CPU seconds by part, and marine-sitl's share (simulator + pilot) of the total.
    pub cpu_s: BTreeMap<String, f64>,
    pub marine_sitl_cpu_share: Option<f64>,
    /// Median start-up (launch to the autopilot's ready), s.
    pub startup_median_s: Option<f64>,
    /// The cases' wall time summed, and the simulated time summed (s).
    pub wall_s: f64,
    pub sim_s: f64,
}

pub fn summarise(results: &[CaseResult]) -> Summary {
    let count = |v: Verdict| results.iter().filter(|r| r.verdict == v).count();
    let (passed, failed, errors) = (
        count(Verdict::Pass),
        count(Verdict::Fail),
        count(Verdict::Error),
    );
    let mut groups: BTreeMap<(String, String), (usize, usize)> = BTreeMap::new();
    for r in results.iter().filter(|r| r.verdict != Verdict::Error) {
        let g = groups
            .entry((r.vehicle.clone(), r.sea.describe()))
            .or_default();
        g.1 += 1;
        g.0 += usize::from(r.verdict == Verdict::Pass);
    }
    let mut cpu: BTreeMap<String, f64> = BTreeMap::new();
    for r in results {
        for (k, v) in &r.cpu_s {
            if v.is_finite() {
                *cpu.entry(k.clone()).or_default() += v;
            }
        }
    }
    let total: f64 = cpu.values().sum();
    let ours =
        cpu.get("simulator").copied().unwrap_or(0.0) + cpu.get("pilot").copied().unwrap_or(0.0);
    let mut startups: Vec<f64> = results.iter().filter_map(|r| r.startup_s).collect();
    startups.sort_by(f64::total_cmp);
    Summary {
        campaign: results
            .first()
            .map_or(String::new(), |r| r.campaign.clone()),
        cases: results.len(),
        passed,
        failed,
        errors,
        pass_rate: if passed + failed > 0 {
            passed as f64 / (passed + failed) as f64
        } else {
            0.0
        },
        by_vehicle_sea: groups
            .into_iter()
            .map(|((v, s), (p, n))| (v, s, p, n))
            .collect(),
        marine_sitl_cpu_share: (total > 0.0 && cpu.contains_key("autopilot")).then(|| ours / total),
        cpu_s: cpu,
        startup_median_s: startups.get(startups.len() / 2).copied(),
        wall_s: results.iter().map(|r| r.wall_s).sum(),
        sim_s: results.iter().map(|r| r.sim_s).sum(),
    }
}

/// Every criterion's name, in the order they first appear.
fn criteria_names(results: &[CaseResult]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for r in results {
        for m in &r.measures {
            if !names.contains(&m.name) {
                names.push(m.name.clone());
            }
        }
    }
    names
}

/// `summary.csv`: a row a case, its sea's axes, verdict, times and every criterion's number.
pub fn csv(results: &[CaseResult]) -> String {
    let names = criteria_names(results);
    let mut out = String::from(
        "id,vehicle,autopilot,scenario,hs_m,tp_s,waves_from_deg,wind_m_s,wind_from_deg,current_m_s,current_toward_deg,faults,seed,verdict,error,wall_s,startup_s,sim_s,cpu_simulator_s,cpu_autopilot_s,cpu_pilot_s",
    );
    for n in &names {
        let _ = write!(out, ",{n},{n}_pass");
    }
    let efforts = effort_names(results);
    for n in &efforts {
        let _ = write!(out, ",effort_{n}");
    }
    out.push('\n');
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    let quote = |s: &str| {
        if s.contains([',', '"', '\n']) {
            format!("\"{}\"", s.replace('"', "\"\""))
        } else {
            s.to_string()
        }
    };
    for r in results {
        let s = &r.sea;
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{:?},{},{:.3},{},{:.3},{},{},{}",
            r.id,
            quote(&r.vehicle),
            r.autopilot,
            quote(s.scenario.as_deref().unwrap_or("")),
            opt(s.hs_m),
            opt(s.tp_s),
            opt(s.waves_from_deg),
            opt(s.wind_m_s),
            opt(s.wind_from_deg),
            opt(s.current_m_s),
            opt(s.current_toward_deg),
            quote(&r.faults.join(";")),
            r.seed,
            r.verdict,
            quote(
                r.error
                    .as_deref()
                    .unwrap_or("")
                    .lines()
                    .next()
                    .unwrap_or("")
            ),
            r.wall_s,
            r.startup_s.map_or(String::new(), |x| format!("{x:.3}")),
            r.sim_s,
            opt(r.cpu_s.get("simulator").copied()),
            opt(r.cpu_s.get("autopilot").copied()),
            opt(r.cpu_s.get("pilot").copied()),
        );
        for n in &names {
            match r.measures.iter().find(|m| &m.name == n) {
                Some(m) => {
                    let _ = write!(out, ",{},{}", opt(m.value), m.pass);
                }
                None => out.push_str(",,"),
            }
        }
        for n in &efforts {
            let _ = write!(out, ",{}", opt(r.effort.get(n).copied()));
        }
        out.push('\n');
    }
    out
}

/// The actuators (and tether) any case has an effort for.
fn effort_names(results: &[CaseResult]) -> Vec<String> {
    let set: BTreeSet<&String> = results.iter().flat_map(|r| r.effort.keys()).collect();
    set.into_iter().cloned().collect()
}

/// A numeric axis of the matrix: its label, and its value in a case.
type Axis = (&'static str, fn(&CaseResult) -> Option<f64>);

/// The swept numeric axes: those with more than one value among the cases.
fn swept_axes(results: &[CaseResult]) -> Vec<Axis> {
    let axes: [Axis; 8] = [
        ("Hs (m)", |r| r.sea.hs_m),
        ("Tp (s)", |r| r.sea.tp_s),
        ("waves from (°)", |r| r.sea.waves_from_deg),
        ("wind (m/s)", |r| r.sea.wind_m_s),
        ("wind from (°)", |r| r.sea.wind_from_deg),
        ("current (m/s)", |r| r.sea.current_m_s),
        ("current toward (°)", |r| r.sea.current_toward_deg),
        ("seed", |r| Some(r.seed as f64)),
    ];
    axes.into_iter()
        .filter(|(_, f)| {
            let vals: BTreeSet<u64> = results.iter().filter_map(f).map(f64::to_bits).collect();
            vals.len() > 1
        })
        .collect()
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

const PASS: &str = "#2e7d32";
const FAIL: &str = "#c62828";
const ERROR: &str = "#9e9e9e";

fn colour(v: Verdict) -> &'static str {
    match v {
        Verdict::Pass => PASS,
        Verdict::Fail => FAIL,
        Verdict::Error => ERROR,
    }
}

/// A scatter of one criterion against one axis, the limit dashed across.
fn scatter(results: &[CaseResult], criterion: &str, axis: Axis) -> String {
    let pts: Vec<(f64, f64, Verdict, &str)> = results
        .iter()
        .filter_map(|r| {
            let m = r.measures.iter().find(|m| m.name == criterion)?;
            Some(((axis.1)(r)?, m.value?, r.verdict, r.id.as_str()))
        })
        .collect();
    let limit = results
        .iter()
        .flat_map(|r| r.measures.iter())
        .find(|m| m.name == criterion)
        .and_then(|m| m.limit);
    let unit = results
        .iter()
        .flat_map(|r| r.measures.iter())
        .find(|m| m.name == criterion)
        .map_or("", |m| m.unit.as_str());
    let (w, h, l, b) = (420.0, 260.0, 56.0, 40.0);
    let (x0, x1) = range(pts.iter().map(|p| p.0));
    let ys = pts.iter().map(|p| p.1).chain(limit);
    let (y0, y1) = range(ys);
    let y0 = y0.min(0.0);
    let sx = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - 12.0);
    let sy = |y: f64| h - b - (y - y0) / (y1 - y0) * (h - b - 16.0);
    let mut s = format!(
        r#"<svg class="chart" width="{w}" height="{h}" viewBox="0 0 {w} {h}" role="img"><title>{} against {}</title>"#,
        esc(criterion),
        esc(axis.0)
    );
    let _ = write!(
        s,
        r##"<rect x="{l}" y="8" width="{}" height="{}" fill="#fafafa" stroke="#ccc"/>"##,
        w - l - 12.0 + 4.0,
        h - b - 8.0
    );
    for k in 0..=4 {
        let y = y0 + (y1 - y0) * k as f64 / 4.0;
        let _ = write!(
            s,
            r##"<text x="{}" y="{}" font-size="10" text-anchor="end" fill="#555">{}</text>"##,
            l - 4.0,
            sy(y) + 3.0,
            short(y)
        );
        let x = x0 + (x1 - x0) * k as f64 / 4.0;
        let _ = write!(
            s,
            r##"<text x="{}" y="{}" font-size="10" text-anchor="middle" fill="#555">{}</text>"##,
            sx(x),
            h - b + 14.0,
            short(x)
        );
    }
    if let Some(lim) = limit {
        let _ = write!(
            s,
            r##"<line x1="{l}" x2="{}" y1="{y}" y2="{y}" stroke="#c62828" stroke-dasharray="5,4"/><text x="{}" y="{}" font-size="10" fill="#c62828" text-anchor="end">limit {}</text>"##,
            w - 8.0,
            w - 10.0,
            sy(lim) - 4.0,
            short(lim),
            y = sy(lim)
        );
    }
    for (x, y, v, id) in &pts {
        let _ = write!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="4" fill="{}" fill-opacity="0.75"><title>case {id}: {}</title></circle>"#,
            sx(*x),
            sy(*y),
            colour(*v),
            short(*y)
        );
    }
    let _ = write!(
        s,
        r##"<text x="{}" y="{}" font-size="11" text-anchor="middle" fill="#222">{}</text><text x="12" y="{}" font-size="11" fill="#222" transform="rotate(-90 12 {})" text-anchor="middle">{} {}</text></svg>"##,
        (l + w) / 2.0,
        h - 6.0,
        esc(axis.0),
        h / 2.0,
        h / 2.0,
        esc(criterion),
        esc(unit)
    );
    s
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = (hi - lo) * 0.05;
    (lo - pad, hi + pad)
}

fn short(x: f64) -> String {
    if x.abs() >= 100.0 {
        format!("{x:.0}")
    } else if x.abs() >= 10.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.2}")
    }
}

/// A case's track (blue) over its route (grey, dashed), east across and north up.
fn track_svg(r: &CaseResult) -> String {
    let (w, h) = (300.0, 300.0);
    let all = r.track.iter().chain(r.route.iter());
    let (mut n0, mut n1, mut e0, mut e1) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for [n, e] in all {
        n0 = n0.min(*n);
        n1 = n1.max(*n);
        e0 = e0.min(*e);
        e1 = e1.max(*e);
    }
    let span = (n1 - n0).max(e1 - e0).max(1.0) * 1.1;
    let (nc, ec) = ((n0 + n1) / 2.0, (e0 + e1) / 2.0);
    let px = |e: f64| w / 2.0 + (e - ec) / span * (w - 20.0);
    let py = |n: f64| h / 2.0 - (n - nc) / span * (h - 20.0);
    let path = |pts: &[[f64; 2]]| {
        pts.iter()
            .map(|[n, e]| format!("{:.1},{:.1}", px(*e), py(*n)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut route = vec![[0.0, 0.0]];
    route.extend(r.route.iter().copied());
    format!(
        r##"<svg class="track" width="{w}" height="{h}" viewBox="0 0 {w} {h}" role="img"><title>case {} track</title><rect width="{w}" height="{h}" fill="#f4f8fb" stroke="#ccc"/><polyline points="{}" fill="none" stroke="#888" stroke-width="2" stroke-dasharray="6,4"/><polyline points="{}" fill="none" stroke="#1565c0" stroke-width="2"/><text x="8" y="16" font-size="11" fill="#333">N↑ E→ {:.0} m across</text></svg>"##,
        esc(&r.id),
        path(&route),
        path(&r.track),
        span
    )
}

/// The worst cases: failures and errors first, then the largest value over its limit.
fn worst(results: &[CaseResult], n: usize) -> Vec<&CaseResult> {
    let margin = |r: &CaseResult| {
        r.measures
            .iter()
            .filter_map(|m| Some(m.value? / m.limit.filter(|l| *l > 0.0)?))
            .fold(0.0, f64::max)
    };
    let mut v: Vec<&CaseResult> = results.iter().collect();
    v.sort_by(|a, b| {
        let rank = |r: &CaseResult| match r.verdict {
            Verdict::Fail => 0,
            Verdict::Error => 1,
            Verdict::Pass => 2,
        };
        rank(a).cmp(&rank(b)).then(margin(b).total_cmp(&margin(a)))
    });
    v.truncate(n);
    v
}

/// The page.
pub fn html(results: &[CaseResult], baseline: Option<&[CaseResult]>) -> String {
    let s = summarise(results);
    let mut h = String::new();
    let _ = write!(
        h,
        r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{name} — marine-sitl campaign</title>
<style>body{{font-family:system-ui,sans-serif;margin:24px;color:#222;max-width:1400px}}h1{{margin-bottom:4px}}
table{{border-collapse:collapse;margin:8px 0 20px}}td,th{{border:1px solid #ddd;padding:4px 8px;font-size:13px;text-align:left}}
th{{background:#f0f0f0}}.pass{{color:{PASS}}}.fail{{color:{FAIL}}}.error{{color:#777}}.charts{{display:flex;flex-wrap:wrap;gap:12px}}
.case{{display:inline-block;margin:6px;vertical-align:top;font-size:12px;max-width:310px}}.big{{font-size:22px;font-weight:600}}</style></head><body>
<h1>{name}</h1><p>{cases} cases: <span class="pass big">{passed} passed</span>, <span class="fail big">{failed} failed</span>, <span class="error big">{errors} errors</span> — pass rate {rate:.0} % of the cases judged.</p>"#,
        name = esc(&s.campaign),
        cases = s.cases,
        passed = s.passed,
        failed = s.failed,
        errors = s.errors,
        rate = s.pass_rate * 100.0
    );
    let mut facts = Vec::new();
    if let Some(share) = s.marine_sitl_cpu_share {
        facts.push(format!(
            "marine-sitl (simulator and pilot) took {:.1} % of the CPU time, the autopilots the rest",
            share * 100.0
        ));
    }
    if let Some(m) = s.startup_median_s {
        facts.push(format!(
            "a case's start-up (launch to the autopilot's ready): median {m:.1} s"
        ));
    }
    facts.push(format!(
        "{:.0} s of cases' wall time, {:.0} s simulated",
        s.wall_s, s.sim_s
    ));
    let _ = write!(h, "<p>{}.</p>", esc(&facts.join("; ")));

    // Pass rates, vehicle × sea.
    let seas: BTreeSet<&str> = s.by_vehicle_sea.iter().map(|g| g.1.as_str()).collect();
    let vehicles: BTreeSet<&str> = s.by_vehicle_sea.iter().map(|g| g.0.as_str()).collect();
    h.push_str("<h2>Pass rates by vehicle and sea</h2><table><tr><th>vehicle \\ sea</th>");
    for sea in &seas {
        let _ = write!(h, "<th>{}</th>", esc(sea));
    }
    h.push_str("</tr>");
    for v in &vehicles {
        let _ = write!(h, "<tr><th>{}</th>", esc(v));
        for sea in &seas {
            match s.by_vehicle_sea.iter().find(|g| g.0 == *v && g.1 == *sea) {
                Some((_, _, p, n)) => {
                    let frac = *p as f64 / *n as f64;
                    let bg = format!(
                        "rgb({},{},{})",
                        (255.0 - 80.0 * frac) as u8,
                        (200.0 + 40.0 * frac) as u8,
                        (200.0 - 40.0 * frac) as u8
                    );
                    let _ = write!(h, r#"<td style="background:{bg}">{p}/{n}</td>"#);
                }
                None => h.push_str("<td>—</td>"),
            }
        }
        h.push_str("</tr>");
    }
    h.push_str("</table>");

    // Every criterion against each swept variable.
    let axes = swept_axes(results);
    let names = criteria_names(results);
    if !axes.is_empty() {
        h.push_str("<h2>Criteria against the swept variables</h2>");
        for n in names
            .iter()
            .filter(|n| !matches!(n.as_str(), "flown" | "no_blow_up" | "no_failsafe"))
        {
            let _ = write!(h, "<h3>{}</h3><div class=\"charts\">", esc(n));
            for a in &axes {
                h.push_str(&scatter(results, n, *a));
            }
            h.push_str("</div>");
        }
    }

    // The worst cases, drawn.
    let w = worst(results, 6);
    if !w.is_empty() {
        h.push_str("<h2>The worst cases</h2><div>");
        for r in w {
            let failed: Vec<String> = r
                .measures
                .iter()
                .filter(|m| !m.pass)
                .map(|m| format!("{}: {}", m.name, m.detail))
                .collect();
            let _ = write!(
                h,
                r#"<div class="case">{}<br><b class="{}">case {} {:?}</b> — {}, {}, seed {}<br>{}</div>"#,
                if r.track.is_empty() {
                    String::new()
                } else {
                    track_svg(r)
                },
                format!("{:?}", r.verdict).to_lowercase(),
                esc(&r.id),
                r.verdict,
                esc(&r.vehicle),
                esc(&r.sea.describe()),
                r.seed,
                esc(r
                    .error
                    .clone()
                    .unwrap_or_else(|| failed.join("; "))
                    .lines()
                    .next()
                    .unwrap_or(""))
            );
        }
        h.push_str("</div>");
    }

    if let Some(base) = baseline {
        h.push_str("<h2>Against the baseline</h2>");
        let changed: Vec<(&CaseResult, &CaseResult)> = results
            .iter()
            .filter_map(|r| base.iter().find(|b| b.id == r.id).map(|b| (r, b)))
            .filter(|(r, b)| r.verdict != b.verdict)
            .collect();
        let _ = write!(
            h,
            "<p>{} cases in both; {} changed verdict.</p><table><tr><th>case</th><th>vehicle</th><th>sea</th><th>seed</th><th>was</th><th>now</th><th>criteria then → now</th></tr>",
            results.iter().filter(|r| base.iter().any(|b| b.id == r.id)).count(),
            changed.len()
        );
        for (r, b) in &changed {
            let deltas: Vec<String> = r
                .measures
                .iter()
                .filter_map(|m| {
                    let old = b.measures.iter().find(|x| x.name == m.name)?;
                    Some(format!(
                        "{} {} → {}",
                        m.name,
                        old.value.map_or("—".into(), short),
                        m.value.map_or("—".into(), short)
                    ))
                })
                .collect();
            let _ = write!(
                h,
                r#"<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class="{}">{:?}</td><td class="{}">{:?}</td><td>{}</td></tr>"#,
                esc(&r.id),
                esc(&r.vehicle),
                esc(&r.sea.describe()),
                r.seed,
                format!("{:?}", b.verdict).to_lowercase(),
                b.verdict,
                format!("{:?}", r.verdict).to_lowercase(),
                r.verdict,
                esc(&deltas.join("; "))
            );
        }
        h.push_str("</table>");
    }

    // Every case.
    h.push_str("<h2>Every case</h2><table><tr><th>case</th><th>vehicle</th><th>sea</th><th>faults</th><th>seed</th><th>verdict</th>");
    for n in &names {
        let _ = write!(h, "<th>{}</th>", esc(n));
    }
    h.push_str("<th>wall s</th></tr>");
    for r in results {
        let _ = write!(
            h,
            r#"<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class="{}">{:?}</td>"#,
            esc(&r.id),
            esc(&r.vehicle),
            esc(&r.sea.describe()),
            esc(&r.faults.join("; ")),
            r.seed,
            format!("{:?}", r.verdict).to_lowercase(),
            r.verdict
        );
        for n in &names {
            match r.measures.iter().find(|m| &m.name == n) {
                Some(m) => {
                    let _ = write!(
                        h,
                        r#"<td class="{}">{}</td>"#,
                        if m.pass { "pass" } else { "fail" },
                        m.value.map_or("—".into(), short)
                    );
                }
                None => h.push_str("<td></td>"),
            }
        }
        let _ = write!(h, "<td>{:.1}</td></tr>", r.wall_s);
    }
    h.push_str("</table><p style=\"color:#777;font-size:12px\">marine-sitl campaign report</p></body></html>\n");
    h
}

/// Writes `summary.csv`, `summary.json` and `report.html` into `dir`.
pub fn write(dir: &Path, baseline: Option<&Path>) -> Result<Summary, String> {
    let results = load(dir)?;
    if results.is_empty() {
        return Err(format!(
            "{}: no case results yet (cases/*.json)",
            dir.display()
        ));
    }
    let base = baseline.map(load).transpose()?;
    let summary = summarise(&results);
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| format!("{}: {e}", p.display())
    };
    let p = dir.join("summary.csv");
    std::fs::write(&p, csv(&results)).map_err(io(&p))?;
    let p = dir.join("summary.json");
    let json = serde_json::json!({
        "summary": summary,
        "cases": results.iter().map(|r| serde_json::json!({
            "id": r.id, "vehicle": r.vehicle, "sea": r.sea, "faults": r.faults, "seed": r.seed,
            "verdict": r.verdict, "error": r.error, "measures": r.measures,
        })).collect::<Vec<_>>(),
    });
    std::fs::write(
        &p,
        serde_json::to_string_pretty(&json).map_err(|e| e.to_string())? + "\n",
    )
    .map_err(io(&p))?;
    let p = dir.join("report.html");
    std::fs::write(&p, html(&results, base.as_deref())).map_err(io(&p))?;
    Ok(summary)
}
