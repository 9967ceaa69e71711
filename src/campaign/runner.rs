//! Running a campaign's cases: N at a time on this machine, each through `marine-sitl launch`
//! (or `simulate`, open loop) with an instance number of its own, flown by the Rust pilot and
//! judged on its truth; one result file a case (`cases/<id>.json`), written whole or not at
//! all, so that a run stopped half-way and started again skips what is done, and a shard's
//! results are exactly its share of the unsharded run's.

use super::criteria::{evaluate, judged_window, Evidence, Measure, Truth};
use super::matrix::{waypoints, AutopilotKind, Campaign, Case, Sea};
use crate::launch::run_record::rusage_seconds;
use crate::pilot::{self, Phase};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

/// The instance numbers campaign cases take (ports 9602–9992 and 6360–6753 for ArduPilot):
/// clear of the interop matrix's and of a user's instance 0.
const INSTANCES: std::ops::RangeInclusive<u16> = 60..=99;
/// Points of a case's track kept in its result (for the report's drawings).
const TRACK_POINTS: usize = 300;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Pass,
    Fail,
    /// The case could not be judged: it hung past its time limit, the autopilot crashed or
    /// never got ready, the pilot could not fly.
    Error,
}

/// A case's result file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseResult {
    pub id: String,
    pub index: usize,
    pub campaign: String,
    pub vehicle: String,
    pub vehicle_file: String,
    pub autopilot: String,
    pub sea: Sea,
    pub faults: Vec<String>,
    pub seed: u64,
    pub verdict: Verdict,
    /// Why it is an error.
    pub error: Option<String>,
    pub measures: Vec<Measure>,
    /// Wall-clock seconds of the case, and of its start-up (launch to the autopilot's ready).
    pub wall_s: f64,
    pub startup_s: Option<f64>,
    /// Simulated seconds (the truth's last time).
    pub sim_s: f64,
    /// CPU seconds of each part: `simulator` (marine-sitl), `autopilot`, `pilot`.
    pub cpu_s: std::collections::BTreeMap<String, f64>,
    /// marine-sitl's version and git description; the autopilot's binary.
    pub versions: std::collections::BTreeMap<String, String>,
    /// Over the judged window (the hold, the mission, or the whole run): each actuator's mean
    /// |command| (−1..1), and a tether's mean pull (N) as `tether_tension_n`.
    #[serde(default)]
    pub effort: std::collections::BTreeMap<String, f64>,
    /// The track, north and east (m), at most 300 points.
    pub track: Vec<[f64; 2]>,
    /// The route (north, east) it was judged against.
    pub route: Vec<[f64; 2]>,
    /// What was kept of the run (relative to the campaign's output directory).
    pub files: Vec<String>,
    pub finished: String,
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    pub jobs: usize,
    /// (index, count): this run's share, cases with `index % count == shard`.
    pub shard: Option<(usize, usize)>,
    /// The marine-sitl binary the cases run (this one).
    pub exe: PathBuf,
    pub quiet: bool,
}

/// What a run did.
#[derive(Debug, Default, Clone, Copy)]
pub struct Tally {
    pub total: usize,
    pub skipped: usize,
    pub passed: usize,
    pub failed: usize,
    pub errors: usize,
}

/// The cases of this run's share.
pub fn share(all: Vec<Case>, shard: Option<(usize, usize)>) -> Vec<Case> {
    match shard {
        None => all,
        Some((i, n)) => all.into_iter().filter(|c| c.index % n == i).collect(),
    }
}

pub fn result_path(out: &Path, id: &str) -> PathBuf {
    out.join("cases").join(format!("{id}.json"))
}

/// Every autopilot the campaign needs is there (found as `launch` finds it), before any case
/// starts: a missing build is one message, not an error in every case.
fn preflight(campaign: &Campaign) -> Result<(), String> {
    use crate::launch::autopilot::{find_ardupilot, find_px4, remembered_file, Remembered, Search};
    let remembered = Remembered::load(&remembered_file())?;
    for v in &campaign.vehicles {
        match v.autopilot {
            AutopilotKind::ArduPilot => {
                let binary = match v.flavour {
                    Some(crate::pilot::Flavour::ArduSub) => {
                        crate::config::schema::ArduPilotBinary::Ardusub
                    }
                    _ => crate::config::schema::ArduPilotBinary::Ardurover,
                };
                let search = Search {
                    env: std::env::var_os("ARDUPILOT_DIR").map(PathBuf::from),
                    remembered: remembered.ardupilot.clone(),
                    ..Search::default()
                };
                find_ardupilot(binary, &search).map_err(|e| format!("{}: {e}", v.label))?;
            }
            AutopilotKind::Px4 => {
                let search = Search {
                    env: std::env::var_os("PX4_BUILD_DIR").map(PathBuf::from),
                    remembered: remembered.px4.clone(),
                    ..Search::default()
                };
                find_px4(&search).map_err(|e| format!("{}: {e}", v.label))?;
            }
            AutopilotKind::None => {}
        }
    }
    Ok(())
}

/// Runs the share's cases whose result does not exist yet.
pub fn run(campaign: &Campaign, opts: &RunOptions) -> Result<Tally, String> {
    preflight(campaign)?;
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| format!("{}: {e}", p.display())
    };
    std::fs::create_dir_all(opts.out.join("cases")).map_err(io(&opts.out))?;
    std::fs::create_dir_all(opts.out.join("runs")).map_err(io(&opts.out))?;
    // The campaign as it was run, for the report and for whoever reads the directory.
    let copy = opts.out.join("campaign.toml");
    if !copy.exists() {
        std::fs::write(&copy, &campaign.source.text).map_err(io(&copy))?;
    }
    let mine = share(campaign.cases(), opts.shard);
    let mut tally = Tally {
        total: mine.len(),
        ..Tally::default()
    };
    let todo: VecDeque<Case> = mine
        .into_iter()
        .filter(|c| {
            let done = result_path(&opts.out, &c.id).exists();
            tally.skipped += usize::from(done);
            !done
        })
        .collect();
    let queue = Arc::new(Mutex::new(todo));
    let (tx, rx) = mpsc::channel::<CaseResult>();
    let started = Instant::now();
    let jobs = opts.jobs.max(1);
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            let queue = queue.clone();
            let tx = tx.clone();
            scope.spawn(move || loop {
                let Some(case) = queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front() else {
                    return;
                };
                let result = run_case(campaign, &case, opts);
                if tx.send(result).is_err() {
                    return;
                }
            });
        }
        drop(tx);
        let mut progress = Progress::new(opts.quiet, tally);
        for result in rx {
            let path = result_path(&opts.out, &result.id);
            match write_result(&path, &result) {
                Ok(()) => {}
                Err(e) => eprintln!("campaign: {e}"),
            }
            match result.verdict {
                Verdict::Pass => tally.passed += 1,
                Verdict::Fail => tally.failed += 1,
                Verdict::Error => tally.errors += 1,
            }
            progress.show(&tally, started.elapsed(), Some(&result));
        }
        progress.done(&tally, started.elapsed());
    });
    Ok(tally)
}

/// Whole or not at all: a run stopped mid-write leaves no half file to be taken as done.
fn write_result(path: &Path, r: &CaseResult) -> Result<(), String> {
    let text = serde_json::to_string_pretty(r).map_err(|e| e.to_string())?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n").map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// An instance number no other case on this machine holds (a lock file each, released when the
/// case ends, also by a killed process: the kernel drops its locks).
struct Instance {
    number: u16,
    _file: std::fs::File,
}

impl Instance {
    fn take() -> Instance {
        let dir = std::env::temp_dir().join("marine-sitl-instances");
        let _ = std::fs::create_dir_all(&dir);
        loop {
            for n in INSTANCES {
                let path = dir.join(format!("{n}.lock"));
                let Ok(file) = std::fs::OpenOptions::new()
                    .create(true)
                    .truncate(false)
                    .write(true)
                    .open(&path)
                else {
                    continue;
                };
                use std::os::fd::AsRawFd;
                // SAFETY: flock on a descriptor we own; it touches no memory of ours.
                if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
                    return Instance {
                        number: n,
                        _file: file,
                    };
                }
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

/// The simulator's options for a case's sea, faults and seed (as `launch` and `simulate` take
/// them).
fn sea_args(case: &Case) -> Vec<String> {
    let s = &case.sea;
    let mut a = Vec::new();
    if let Some(sc) = &s.scenario {
        a.extend(["--scenario".into(), sc.clone()]);
    }
    if let Some(hs) = s.hs_m.filter(|h| *h > 0.0) {
        let mut w = format!("hs={hs},tp={}", s.tp_s.unwrap_or(5.0));
        if let Some(d) = s.waves_from_deg {
            w.push_str(&format!(",dir={d}"));
        }
        w.push_str(&format!(",seed={}", case.seed));
        a.extend(["--waves".into(), w]);
    }
    if let Some(w) = s.wind_m_s.filter(|w| *w > 0.0) {
        // Without its own direction the wind blows from where the waves come from: a wind sea.
        let from = s.wind_from_deg.or(s.waves_from_deg).unwrap_or(0.0);
        a.push(format!("--wind={w},{from}"));
    }
    if let Some(c) = s.current_m_s {
        a.push(format!(
            "--current={c},{}",
            s.current_toward_deg.unwrap_or(0.0)
        ));
    }
    for f in &case.faults {
        a.extend(["--fault".into(), f.clone()]);
    }
    a
}

fn run_case(campaign: &Campaign, case: &Case, opts: &RunOptions) -> CaseResult {
    let v = &campaign.vehicles[case.vehicle];
    let dir = opts.out.join("runs").join(&case.id);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::create_dir_all(&dir);
    let started = Instant::now();
    let mut result = CaseResult {
        id: case.id.clone(),
        index: case.index,
        campaign: campaign.name.clone(),
        vehicle: v.label.clone(),
        vehicle_file: v.file.display().to_string(),
        autopilot: format!("{:?}", v.autopilot).to_lowercase(),
        sea: case.sea.clone(),
        faults: case.faults.clone(),
        seed: case.seed,
        verdict: Verdict::Error,
        error: None,
        measures: Vec::new(),
        wall_s: 0.0,
        startup_s: None,
        sim_s: 0.0,
        cpu_s: Default::default(),
        versions: Default::default(),
        effort: Default::default(),
        track: Vec::new(),
        route: campaign.mission.route_ne_m.clone(),
        files: Vec::new(),
        finished: String::new(),
    };
    result.versions.insert(
        "marine_sitl".into(),
        format!(
            "{} ({})",
            env!("CARGO_PKG_VERSION"),
            crate::catalogue::GIT_DESCRIPTION
        ),
    );
    let outcome = match v.autopilot {
        AutopilotKind::None => open_loop(campaign, case, &dir, opts, &mut result),
        _ => flown(campaign, case, &dir, opts, &mut result),
    };
    result.wall_s = started.elapsed().as_secs_f64();
    match outcome {
        Err(e) => {
            result.verdict = Verdict::Error;
            result.error = Some(e);
        }
        Ok(()) => {
            result.verdict = if result.measures.iter().all(|m| m.pass) {
                Verdict::Pass
            } else {
                Verdict::Fail
            };
        }
    }
    keep_what_matters(&dir, &opts.out, &mut result);
    result.finished = crate::launch::run_record::iso8601(SystemTime::now());
    result
}

/// A passed case keeps its small files; a failed or erroneous one also its truth and recording.
fn keep_what_matters(dir: &Path, out: &Path, r: &mut CaseResult) {
    let rel = |p: &Path| p.strip_prefix(out).unwrap_or(p).display().to_string();
    let big = ["truth.csv", "run.mcap", "mavlink.tlog"];
    for name in big {
        let p = dir.join(name);
        if !p.exists() {
            continue;
        }
        if r.verdict == Verdict::Pass {
            let _ = std::fs::remove_file(&p);
        } else {
            r.files.push(rel(&p));
        }
    }
    if r.verdict == Verdict::Pass {
        let _ = std::fs::remove_dir_all(dir.join("ardupilot/logs"));
        let _ = std::fs::remove_dir_all(dir.join("px4/log"));
    }
    if dir.join("run.json").exists() {
        r.files.push(rel(&dir.join("run.json")));
    }
}

/// A child process's end and its CPU time (wait4: the rusage of it and what it waited for).
fn wait_with_rusage(child: &mut Child, limit: Duration) -> Option<(std::process::ExitStatus, f64)> {
    let pid = child.id() as libc::pid_t;
    let deadline = Instant::now() + limit;
    loop {
        let mut status = 0;
        // SAFETY: wait4 writes the status and the rusage we give it.
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut ru) };
        if r == pid {
            use std::os::unix::process::ExitStatusExt;
            return Some((
                std::process::ExitStatus::from_raw(status),
                rusage_seconds(&ru),
            ));
        }
        if r < 0 || Instant::now() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: kill has no memory effects.
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig);
    }
}

/// CPU time of the calling thread (s).
fn thread_cpu_seconds() -> f64 {
    let mut ts: libc::timespec = unsafe { std::mem::zeroed() };
    // SAFETY: clock_gettime writes only the timespec.
    if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// How hard the actuators (and a tether) worked over the judged window.
fn effort(
    campaign: &Campaign,
    case: &Case,
    truth_path: &Path,
    window: (f64, f64),
) -> std::collections::BTreeMap<String, f64> {
    let v = &campaign.vehicles[case.vehicle];
    let Ok(vehicle) = crate::config::load_vehicle(&v.file) else {
        return Default::default();
    };
    let mut names: Vec<&str> = vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
    names.push("tether_tension_n");
    let text = std::fs::read_to_string(truth_path).unwrap_or_default();
    Truth::column_means(&text, &names, window.0, window.1)
        .into_iter()
        .collect()
}

/// Open loop: `marine-sitl simulate` with the mission's commands, judged on its truth.
fn open_loop(
    campaign: &Campaign,
    case: &Case,
    dir: &Path,
    opts: &RunOptions,
    result: &mut CaseResult,
) -> Result<(), String> {
    let v = &campaign.vehicles[case.vehicle];
    let m = &campaign.mission;
    let truth_path = dir.join("truth.csv");
    let mut args: Vec<String> = vec![
        "simulate".into(),
        v.file.display().to_string(),
        "--duration".into(),
        m.duration_s.unwrap_or(60.0).to_string(),
        "--every".into(),
        "0.1".into(),
        "--out".into(),
        truth_path.display().to_string(),
    ];
    if let Some(s) = &v.start {
        args.push(format!("--start={s}"));
    }
    for s in &m.set {
        args.extend(["--set".into(), s.clone()]);
    }
    args.extend(sea_args(case));
    let mut child = Command::new(&opts.exe)
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}: {e}", opts.exe.display()))?;
    let stderr = child.stderr.take();
    let err_text = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(mut e) = stderr {
            use std::io::Read;
            let _ = e.read_to_string(&mut s);
        }
        s
    });
    let limit = Duration::from_secs_f64(m.time_limit_s);
    let Some((status, cpu)) = wait_with_rusage(&mut child, limit) else {
        signal(&child, libc::SIGKILL);
        let _ = wait_with_rusage(&mut child, Duration::from_secs(5));
        return Err(format!("stopped at its time limit ({} s)", m.time_limit_s));
    };
    let stderr = err_text.join().unwrap_or_default();
    let _ = std::fs::write(dir.join("simulate.log"), &stderr);
    result.cpu_s.insert("simulator".into(), cpu);
    let blow_up = stderr
        .lines()
        .find(|l| l.contains("numerical blow-up"))
        .map(str::to_string);
    if !status.success() && blow_up.is_none() {
        return Err(format!(
            "simulate failed ({status}):\n{}",
            tail(&stderr, 20)
        ));
    }
    let truth = Truth::read(&truth_path)?;
    result.sim_s = truth.t.last().copied().unwrap_or(0.0);
    result.track = truth.track(TRACK_POINTS);
    let window = judged_window(&campaign.criteria, &truth, None);
    result.effort = effort(campaign, case, &truth_path, window);
    result.measures = evaluate(
        &campaign.criteria,
        &Evidence {
            truth: &truth,
            route_ne_m: &m.route_ne_m,
            flight: None,
            blow_up,
        },
    );
    Ok(())
}

/// With an autopilot: `marine-sitl launch`, the pilot once it is ready, SIGINT at the end.
fn flown(
    campaign: &Campaign,
    case: &Case,
    dir: &Path,
    opts: &RunOptions,
    result: &mut CaseResult,
) -> Result<(), String> {
    let v = &campaign.vehicles[case.vehicle];
    let m = &campaign.mission;
    let instance = Instance::take();
    let n = instance.number;
    let started = Instant::now();
    let limit = Duration::from_secs_f64(m.time_limit_s);
    let mut args: Vec<String> = vec![
        "launch".into(),
        v.file.display().to_string(),
        "--autopilot".into(),
        match v.autopilot {
            AutopilotKind::Px4 => "px4".into(),
            _ => "ardupilot".into(),
        },
        "--instance".into(),
        n.to_string(),
        "--run-dir".into(),
        dir.display().to_string(),
        "--quiet".into(),
        "--speedup".into(),
        v.speedup.to_string(),
        "--seed".into(),
        case.seed.to_string(),
        "--ready-timeout".into(),
        m.time_limit_s.to_string(),
        // A backstop: launch stops everything itself if this process is lost.
        "--exit-after".into(),
        (m.time_limit_s + 30.0).to_string(),
        "--record".into(),
    ];
    if let Some(s) = &v.start {
        args.push(format!("--start={s}"));
    }
    if v.dvl {
        args.push("--dvl".into());
    }
    for (k, val) in &v.params {
        args.extend(["--param".into(), format!("{k}={val}")]);
    }
    if v.autopilot == AutopilotKind::Px4 {
        // The pilot is a process on a shared machine: 2 s of PX4 time before it calls the
        // radio lost, as the interop matrix gives it.
        args.extend(["--param".into(), "COM_RC_LOSS_T=2".into()]);
    }
    args.extend(sea_args(case));
    let mut launch = Command::new(&opts.exe)
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}: {e}", opts.exe.display()))?;
    let stdout = launch.stdout.take().expect("piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    let stderr = launch.stderr.take().expect("piped");
    let err_text = std::thread::spawn(move || {
        let mut s = String::new();
        use std::io::Read;
        let mut e = stderr;
        let _ = e.read_to_string(&mut s);
        s
    });
    // Ready, or why not.
    let mut ready = false;
    while started.elapsed() < limit {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(l) if l.starts_with("ready after") => {
                ready = true;
                break;
            }
            Ok(_) | Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    if !ready {
        signal(&launch, libc::SIGINT);
        let _ = wait_with_rusage(&mut launch, Duration::from_secs(15));
        let text = err_text.join().unwrap_or_default();
        return Err(if started.elapsed() >= limit {
            format!(
                "stopped at its time limit ({} s) before the autopilot was ready",
                m.time_limit_s
            )
        } else {
            format!(
                "launch failed before the autopilot was ready:\n{}",
                tail(&text, 24)
            )
        });
    }
    result.startup_s = Some(started.elapsed().as_secs_f64());
    let flavour = v.flavour.expect("an autopilot's flavour");
    let connect = if flavour.is_px4() {
        format!("udpout:127.0.0.1:{}", 18570 + n)
    } else {
        format!("tcp:127.0.0.1:{}", 5760 + 10 * n)
    };
    let phases: Vec<Phase> = m
        .phases
        .iter()
        .filter_map(|p| Phase::parse(p).ok())
        .collect();
    let remaining = limit.saturating_sub(started.elapsed());
    let opts_pilot = pilot::Options {
        flavour,
        connect,
        mode: m.mode.clone().unwrap_or_else(|| "MANUAL".into()),
        phases,
        mission: (!m.route_ne_m.is_empty()).then(|| waypoints(&m.route_ne_m, &v.home)),
        mission_first: true,
        mission_at_s: m.mission_at_s,
        mission_timeout_s: m.mission_timeout_s,
        offboard: m.offboard,
        timeout: remaining,
    };
    let cpu0 = thread_cpu_seconds();
    let mut log = String::new();
    let flight = pilot::fly(&opts_pilot, &mut |l| {
        log.push_str(l);
        log.push('\n');
    });
    result
        .cpu_s
        .insert("pilot".into(), thread_cpu_seconds() - cpu0);
    let _ = std::fs::write(dir.join("pilot.log"), &log);
    signal(&launch, libc::SIGINT);
    let ended = wait_with_rusage(&mut launch, Duration::from_secs(15));
    let launch_err = err_text.join().unwrap_or_default();
    let _ = std::fs::write(dir.join("launch.log"), &launch_err);
    if ended.is_none() {
        signal(&launch, libc::SIGKILL);
        let _ = wait_with_rusage(&mut launch, Duration::from_secs(5));
    }
    drop(instance);
    // The CPU of each part, from launch's own record.
    if let Ok(text) = std::fs::read_to_string(dir.join("run.json")) {
        if let Ok(rec) = serde_json::from_str::<serde_json::Value>(&text) {
            for part in ["simulator", "autopilot"] {
                if let Some(x) = rec["cpu_s"][part].as_f64() {
                    result.cpu_s.insert(part.into(), x);
                }
            }
            if let Some(b) = rec["autopilot"]["binary"].as_str() {
                result.versions.insert("autopilot".into(), b.to_string());
            }
            if rec["processes"].as_array().is_some_and(|p| p.len() > 1) {
                return Err(format!(
                    "the autopilot restarted:\n{}",
                    tail(&launch_err, 24)
                ));
            }
            let reason = rec["exit_reason"].as_str().unwrap_or("");
            if reason.contains("exited after") {
                return Err(format!("the autopilot crashed:\n{}", tail(&launch_err, 24)));
            }
        }
    }
    // The pilot could not fly at all (never armed, no heartbeat): nothing to judge.
    if flight.armed_s.is_none() {
        return Err(format!(
            "the pilot could not fly: {}\n{}",
            flight.failure.clone().unwrap_or_default(),
            tail(&log, 10)
        ));
    }
    let truth_path = dir.join("truth.csv");
    let truth = Truth::read(&truth_path)?;
    result.sim_s = truth.t.last().copied().unwrap_or(0.0);
    result.track = truth.track(TRACK_POINTS);
    let window = judged_window(&campaign.criteria, &truth, Some(&flight));
    result.effort = effort(campaign, case, &truth_path, window);
    let blow_up = std::fs::read_to_string(dir.join("simulator.log"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.contains("numerical blow-up"))
                .map(str::to_string)
        });
    let mut measures = evaluate(
        &campaign.criteria,
        &Evidence {
            truth: &truth,
            route_ne_m: &m.route_ne_m,
            flight: Some(&flight),
            blow_up,
        },
    );
    // A flight the pilot could not finish (the mission not done in its time) is a fail.
    measures.insert(
        0,
        Measure {
            name: "flown".into(),
            value: Some(f64::from(u8::from(flight.ok))),
            limit: Some(1.0),
            unit: String::new(),
            pass: flight.ok,
            detail: flight
                .failure
                .clone()
                .unwrap_or_else(|| "flown to the end".into()),
        },
    );
    result.measures = measures;
    Ok(())
}

/// The progress line: done / passed / failed / errors, and the time left at this pace.
struct Progress {
    quiet: bool,
    tty: bool,
    base: Tally,
}

impl Progress {
    fn new(quiet: bool, base: Tally) -> Progress {
        use std::io::IsTerminal;
        let p = Progress {
            quiet,
            tty: std::io::stderr().is_terminal(),
            base,
        };
        if !quiet {
            eprintln!(
                "campaign: {} cases in this share, {} already done",
                base.total, base.skipped
            );
        }
        p
    }

    fn show(&mut self, t: &Tally, elapsed: Duration, last: Option<&CaseResult>) {
        if self.quiet {
            return;
        }
        let done = t.passed + t.failed + t.errors;
        let todo = t.total - t.skipped;
        let eta = if done > 0 {
            let per = elapsed.as_secs_f64() / done as f64;
            format!("{:.0} s left", per * (todo - done) as f64)
        } else {
            String::new()
        };
        let line = format!(
            "[{}/{}] passed {} failed {} errors {}  {eta}",
            done + self.base.skipped,
            t.total,
            t.passed,
            t.failed,
            t.errors
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[K{line}");
        } else if let Some(r) = last {
            let _ = writeln!(err, "{line}  (case {} {:?})", r.id, r.verdict);
        }
        let _ = err.flush();
    }

    fn done(&mut self, t: &Tally, elapsed: Duration) {
        if self.quiet {
            return;
        }
        if self.tty {
            eprintln!();
        }
        eprintln!(
            "campaign: {} passed, {} failed, {} errors ({} skipped, done before) in {:.0} s",
            t.passed,
            t.failed,
            t.errors,
            t.skipped,
            elapsed.as_secs_f64()
        );
    }
}
