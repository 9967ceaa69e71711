//! Campaigns: the file's errors at their line, the numbered product, an open-loop campaign run
//! locally with two cases at a time, again as three shards, and as a real Slurm job array on a
//! one-node cluster this test brings up itself (skipped, saying so, where Slurm cannot be
//! installed) — the three giving the same results case by case; the report in a real headless
//! Chromium. With ARDUPILOT_DIR, a small sea-state sweep with the real ArduPilot, locally and
//! as a Slurm array, with the same verdicts.

mod common;
use common::*;
#[path = "common/fake_ardupilot.rs"]
mod fake_ardupilot;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One Slurm cluster at a time on this machine.
static SLURM: Mutex<()> = Mutex::new(());

fn marine_sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .output()
        .unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "marine-sitl-campaign-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Each case's verdict and measures, keyed by id (the parts that do not depend on the machine).
fn verdicts(dir: &Path) -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir.join("cases")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "json") {
            continue;
        }
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        out.push((
            r["id"].as_str().unwrap().to_string(),
            r["verdict"].as_str().unwrap().to_string(),
            r["measures"].to_string(),
        ));
    }
    out.sort();
    out
}

const OPEN_LOOP: &str = "campaigns/otter_open_loop_seakeeping.toml";

/// The scripted ArduPilot of tests/common/fake_ardupilot.rs, started by the cases' launch.
#[test]
#[ignore = "the scripted autopilot that the campaign tests' cases start; not a test of its own"]
fn fake_autopilot() {
    fake_ardupilot::run();
}

#[test]
fn cases_that_hang_crash_or_cannot_be_flown_are_errors_and_the_campaign_goes_on() {
    let dir = scratch("errors");
    let tree = fake_ardupilot::fake_tree(&dir);
    let campaign = dir.join("c.toml");
    std::fs::write(
        &campaign,
        "name = \"errors\"\n[[vehicle]]\nfile = \"bluerov2\"\nautopilot = \"ardupilot\"\n\
         [seeds]\ncount = 2\n[mission]\nmode = \"MANUAL\"\nphases = [\"hold:1:0,0,0,0\"]\ntime_limit_s = 6\n",
    )
    .unwrap();
    // How each kind of trouble is worded, by the scripted autopilot's mode.
    for (mode, says) in [
        (
            "never-ready",
            "stopped at its time limit (6 s) before the autopilot was ready",
        ),
        ("die-once", "launch failed before the autopilot was ready"),
        // Ready on its SERIAL2, but it answers no pilot on SERIAL0.
        (
            "",
            "the pilot could not fly: no heartbeat from the autopilot",
        ),
    ] {
        let out = dir.join(format!("out-{mode}"));
        let started = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args(["campaign", "run"])
            .arg(&campaign)
            .arg("--out")
            .arg(&out)
            .args(["-j", "2", "--quiet"])
            .env("ARDUPILOT_DIR", &tree)
            .env("XDG_CONFIG_HOME", dir.join("config"))
            .env(fake_ardupilot::MODE, mode)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{mode}: {err}");
        assert!(
            err.contains("2 of 2 cases could not be judged"),
            "{mode}: {err}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "{mode}: the time limit held"
        );
        for id in ["0000", "0001"] {
            let r: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(out.join(format!("cases/{id}.json"))).unwrap(),
            )
            .unwrap();
            assert_eq!(r["verdict"], "error", "{mode}");
            let e = r["error"].as_str().unwrap();
            assert!(e.contains(says), "{mode}: {e}");
        }
    }
    // Nothing of the scripted autopilot is left running: no process of this binary's
    // `fake_autopilot`.
    let exe = std::env::current_exe().unwrap().display().to_string();
    let o = Command::new("pgrep")
        .args(["-f", &format!("{exe} --exact fake_autopilot")])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&o.stdout).trim().is_empty(),
        "left running: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_campaign_files_are_refused_at_their_line_with_their_key() {
    let dir = scratch("bad");
    let cases = [
        ("name = \"x\"\n[[vehicle]]\nfile = \"otter\"\nautopilot = \"none\"\n[mission]\nduration_s = 10\n[sea]\nhs_m = [0.5, -1.0]\ntp_s = [5]\n", ":8: sea.hs_m: must be zero or positive, got -1"),
        ("name = \"x\"\n[[vehicle]]\nfile = \"titanic\"\n[mission]\nmode = \"MANUAL\"\n", ":3: vehicle[0].file:"),
        ("name = \"x\"\n[[vehicle]]\nfile = \"otter\"\n[mission]\nmode = \"MANUAL\"\nwaypoints_ne_m = [[1, 2]]\n[faults]\nsets = [[\"propeller:fail@3\"]]\n", ":8: faults.sets[0]: otter (ArduPilot): --fault propeller:fail@3"),
        ("name = \"x\"\n[[vehicle]]\nfile = \"otter\"\n[mission]\nmode = \"FLY\"\nwaypoints_ne_m = [[1, 2]]\n", ":5: mission.mode: otter (ArduPilot): unknown mode `FLY`"),
        ("name = \"x\"\n[[vehicle]]\nfile = \"otter\"\nautopilot = \"none\"\n[mission]\nduration_s = 10\n[criteria]\ncross_track_max_m = 2\n", ":8: criteria.cross_track_max_m: a route criterion without a route"),
        ("name = \"x\"\n[[vehicle]]\nfile = \"otter\"\nspeed = 3\n", "unknown field `speed`"),
        ("name = \"x\"\n[[vehicle]]\nfile = \"otter\"\ndvl = true\n[mission]\nmode = \"MANUAL\"\nphases = [\"a:1:0,0,0,0\"]\n", ":3: vehicle[0].dvl: needs an autopilot and a vehicle file with [sensors.dvl]"),
    ];
    for (i, (text, says)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let o = marine_sitl(&["campaign", "plan", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{text}");
        assert!(
            err.contains(&format!("bad{i}.toml")) && err.contains(says),
            "{text}\n→ {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_product_is_numbered_the_same_way_every_time() {
    let o = marine_sitl(&["campaign", "plan", repo().join(OPEN_LOOP).to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        text.starts_with("otter_open_loop_seakeeping: 18 cases"),
        "{text}"
    );
    // Seeds vary fastest, then wave directions, then Hs.
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[2].starts_with("0000") && lines[2].contains("Hs 0 m") && lines[2].ends_with(" 1")
    );
    assert!(lines[3].starts_with("0001") && lines[3].ends_with(" 2"));
    assert!(lines[4].contains("waves from 90°"));
    assert!(
        lines[19].starts_with("0017")
            && lines[19].contains("Hs 1 m")
            && lines[19].contains("from 180°")
    );
    // By name from the catalogue, anywhere.
    let o = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["campaign", "plan", "otter_sea_state_sweep"])
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("otter_sea_state_sweep: 60 cases"));
    // Every shipped campaign is valid.
    for f in std::fs::read_dir(repo().join("campaigns")).unwrap() {
        let p = f.unwrap().path();
        let o = marine_sitl(&["campaign", "plan", p.to_str().unwrap()]);
        assert!(
            o.status.success(),
            "{}: {}",
            p.display(),
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

/// A one-node Slurm cluster (`slurm-wlm` and munge as Debian packages them, daemons started by
/// hand as on these machines: there is no systemd), torn down when dropped — or the one that
/// already runs here, left as it was.
struct Slurm {
    started: Vec<PathBuf>,
}

impl Slurm {
    fn up() -> Result<Slurm, String> {
        let ok = |c: &mut Command| c.output().map(|o| o.status.success()).unwrap_or(false);
        if ok(Command::new("sinfo").arg("-h")) {
            return Ok(Slurm {
                started: Vec::new(),
            });
        }
        if !ok(Command::new("which").arg("sbatch")) {
            // SAFETY: geteuid has no effects.
            if unsafe { libc::geteuid() } != 0 {
                return Err("Slurm is not installed and this is not root".into());
            }
            let o = Command::new("apt-get")
                .args([
                    "install",
                    "-y",
                    "--no-install-recommends",
                    "slurm-wlm",
                    "munge",
                ])
                .env("DEBIAN_FRONTEND", "noninteractive")
                .output()
                .map_err(|e| format!("apt-get: {e}"))?;
            if !o.status.success() {
                return Err(format!(
                    "apt-get install slurm-wlm munge failed: {}",
                    String::from_utf8_lossy(&o.stderr)
                        .lines()
                        .last()
                        .unwrap_or("")
                ));
            }
        }
        let sh = |script: &str| -> Result<(), String> {
            let o = Command::new("bash")
                .args(["-c", script])
                .output()
                .map_err(|e| e.to_string())?;
            if o.status.success() {
                Ok(())
            } else {
                Err(format!("{script}: {}", String::from_utf8_lossy(&o.stderr)))
            }
        };
        sh("install -d -o munge -g munge -m 0755 /run/munge && (pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged)")?;
        sh(
            r#"H=$(hostname -s); MEM=$(( $(awk '/MemTotal/{print $2}' /proc/meminfo) / 1024 * 85 / 100 ))
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=test
SlurmctldHost=$H
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
NodeName=$H CPUs=$(nproc) RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
install -d -m 0755 /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
slurmctld && slurmd"#,
        )?;
        let s = Slurm {
            started: vec![
                PathBuf::from("/run/slurmd.pid"),
                PathBuf::from("/run/slurmctld.pid"),
                PathBuf::from("/run/munge/munged.pid"),
            ],
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let o = Command::new("bash")
                .args(["-c", "sinfo -h -n \"$(hostname -s)\" -o %T"])
                .output()
                .map_err(|e| e.to_string())?;
            if String::from_utf8_lossy(&o.stdout).trim() == "idle" {
                return Ok(s);
            }
            if Instant::now() > deadline {
                return Err("the Slurm node did not come up idle in 60 s".into());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Waits until the queue is empty.
    fn drain(&self, limit: Duration) {
        let deadline = Instant::now() + limit;
        loop {
            let o = Command::new("squeue").arg("-h").output().unwrap();
            if String::from_utf8_lossy(&o.stdout).trim().is_empty() {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "Slurm jobs still queued after {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        for pid in &self.started {
            if let Ok(text) = std::fs::read_to_string(pid) {
                if let Ok(p) = text.trim().parse::<i32>() {
                    // SAFETY: kill has no memory effects.
                    unsafe {
                        libc::kill(p, libc::SIGTERM);
                    }
                }
            }
        }
    }
}

/// `deploy/slurm/submit.sh` with this binary on the PATH; waits for the array and its report.
fn run_on_slurm(slurm: &Slurm, campaign: &Path, out: &Path, shards: usize, jobs: usize) {
    let bin = out.parent().unwrap().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let _ = std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_marine-sitl"), bin.join("marine-sitl"));
    let o = Command::new(repo().join("deploy/slurm/submit.sh"))
        .arg(campaign)
        .arg(out)
        .args([shards.to_string(), jobs.to_string()])
        .env(
            "PATH",
            format!(
                "{}:{}",
                bin.display(),
                std::env::var("PATH").unwrap_or_default()
            ),
        )
        .current_dir(out.parent().unwrap())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "submit.sh: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    slurm.drain(Duration::from_secs(1800));
}

#[test]
fn an_open_loop_campaign_gives_the_same_results_locally_sharded_and_on_slurm() {
    let dir = scratch("open-loop");
    let campaign = repo().join(OPEN_LOOP);
    let c = campaign.to_str().unwrap();
    // Locally, two at a time; then again, which skips every case.
    let local = dir.join("local");
    let o = marine_sitl(&[
        "campaign",
        "run",
        c,
        "--out",
        local.to_str().unwrap(),
        "-j",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let reference = verdicts(&local);
    assert_eq!(reference.len(), 18);
    let o = marine_sitl(&["campaign", "run", c, "--out", local.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("18 cases in this share, 18 already done"));
    // The calm cases pass, the beam seas of Hs 1 m set it more than 3 m off its course.
    let by_id = |id: &str| reference.iter().find(|r| r.0 == id).unwrap().1.clone();
    assert_eq!(by_id("0000"), "pass");
    assert_eq!(by_id("0014"), "fail");
    // Three shards, run one after the other into one directory.
    let sharded = dir.join("sharded");
    for i in 0..3 {
        let shard = format!("{i}/3");
        let o = marine_sitl(&[
            "campaign",
            "run",
            c,
            "--out",
            sharded.to_str().unwrap(),
            "--shard",
            &shard,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stderr).contains("6 cases in this share"));
    }
    assert_eq!(
        verdicts(&sharded),
        reference,
        "the shards together are the unsharded run"
    );
    // The report merges them.
    let o = marine_sitl(&["campaign", "report", local.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(local.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["summary"]["cases"], 18);
    let failed = summary["summary"]["failed"].as_u64().unwrap();
    assert_eq!(
        failed as usize,
        reference.iter().filter(|r| r.1 == "fail").count()
    );
    // Against a baseline: the shards' run is the same, case by case.
    let o = marine_sitl(&[
        "campaign",
        "report",
        local.to_str().unwrap(),
        "--baseline",
        sharded.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let html = std::fs::read_to_string(local.join("report.html")).unwrap();
    assert!(
        html.contains("18 cases in both; 0 changed verdict."),
        "the baseline section"
    );
    let csv = std::fs::read_to_string(local.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 19);
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .contains("cross_track_max_m,cross_track_max_m_pass"));

    // On Slurm: three array tasks and the report after them.
    let _one = SLURM.lock().unwrap_or_else(|e| e.into_inner());
    let slurm = match Slurm::up() {
        Ok(s) => s,
        Err(why) => {
            eprintln!("skipped the Slurm part: {why}");
            let _ = std::fs::remove_dir_all(&dir);
            return;
        }
    };
    let on_slurm = dir.join("slurm");
    run_on_slurm(&slurm, &campaign, &on_slurm, 3, 1);
    assert_eq!(
        verdicts(&on_slurm),
        reference,
        "the Slurm array's results are the local run's"
    );
    let merged: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(on_slurm.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(merged["summary"]["passed"], summary["summary"]["passed"]);
    assert_eq!(
        merged["summary"]["by_vehicle_sea"],
        summary["summary"]["by_vehicle_sea"]
    );
    assert!(
        on_slurm.join("report.html").exists(),
        "the report job ran after the array"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_report_draws_its_charts_in_a_real_browser() {
    let chromium = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .find(|p| Path::new(p).exists());
    let Some(chromium) = chromium else {
        eprintln!("skipped: no Chromium (apt-get install chromium) to render the report in");
        return;
    };
    if !python_modules_available(&["PIL"], "the report's screenshot check") {
        return;
    }
    let dir = scratch("browser");
    let out = dir.join("run");
    let c = repo().join(OPEN_LOOP);
    let o = marine_sitl(&[
        "campaign",
        "run",
        c.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-j",
        "2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = marine_sitl(&["campaign", "report", out.to_str().unwrap()]);
    assert!(o.status.success());
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        !html.contains("<script") && !html.contains("http://") && !html.contains("https://"),
        "self-contained"
    );
    let png = dir.join("report.png");
    let o = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1300,1400",
        ])
        .arg(format!(
            "--user-data-dir={}",
            dir.join("chromium").display()
        ))
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", out.join("report.html").display()))
        .output()
        .unwrap();
    assert!(
        png.exists(),
        "no screenshot: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The charts are there: the verdicts' green and red dots, the pass-rate cells, the blue
    // tracks, counted in the rendered page.
    let count = Command::new("python3")
        .arg("-c")
        .arg(
            "import sys; from PIL import Image\n\
             im = Image.open(sys.argv[1]).convert('RGB'); px = im.load(); w, h = im.size\n\
             c = {'green': 0, 'red': 0, 'blue': 0}\n\
             for y in range(0, h, 2):\n\
             \x20   for x in range(0, w, 2):\n\
             \x20       r, g, b = px[x, y]\n\
             \x20       if g > 90 and g > r + 30 and g > b + 30: c['green'] += 1\n\
             \x20       if r > 150 and r > g + 60 and r > b + 60: c['red'] += 1\n\
             \x20       if b > 120 and b > r + 60 and b > g + 20: c['blue'] += 1\n\
             print(c['green'], c['red'], c['blue'])",
        )
        .arg(&png)
        .output()
        .unwrap();
    let counts: Vec<u64> = String::from_utf8_lossy(&count.stdout)
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    assert_eq!(
        counts.len(),
        3,
        "{}",
        String::from_utf8_lossy(&count.stderr)
    );
    assert!(
        counts[0] > 200 && counts[1] > 20 && counts[2] > 100,
        "green, red, blue pixels: {counts:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The sea-state sweep's shape, small: Hs 0 and 2 m from two directions, one seed; with the
/// real ArduPilot, locally two at a time and as a two-task Slurm array.
#[test]
fn a_small_sea_state_sweep_with_the_real_ardupilot_locally_and_on_slurm() {
    if std::env::var_os("ARDUPILOT_DIR").is_none() {
        eprintln!("skipped: set ARDUPILOT_DIR to an ArduPilot tree built for SITL");
        return;
    }
    let dir = scratch("sweep");
    let text = std::fs::read_to_string(repo().join("campaigns/otter_sea_state_sweep.toml"))
        .unwrap()
        .replace("hs_m = [0.0, 0.5, 1.0, 2.0]", "hs_m = [0.0, 2.0]")
        .replace(
            "waves_from_deg = [0.0, 120.0, 240.0]",
            "waves_from_deg = [0.0, 120.0]",
        )
        .replace("count = 5", "count = 1");
    let campaign = dir.join("sweep.toml");
    std::fs::write(&campaign, text).unwrap();
    let local = dir.join("local");
    let o = marine_sitl(&[
        "campaign",
        "run",
        campaign.to_str().unwrap(),
        "--out",
        local.to_str().unwrap(),
        "-j",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let reference = verdicts(&local);
    assert_eq!(reference.len(), 4);
    for (id, verdict, measures) in &reference {
        println!("CAMPAIGN|{id}|{verdict}|{measures}");
    }
    let _one = SLURM.lock().unwrap_or_else(|e| e.into_inner());
    let slurm = match Slurm::up() {
        Ok(s) => s,
        Err(why) => {
            eprintln!("skipped the Slurm part: {why}");
            return;
        }
    };
    let on_slurm = dir.join("slurm");
    run_on_slurm(&slurm, &campaign, &on_slurm, 2, 1);
    let slurm_verdicts: Vec<(String, String)> = verdicts(&on_slurm)
        .into_iter()
        .map(|(i, v, _)| (i, v))
        .collect();
    let local_verdicts: Vec<(String, String)> =
        reference.into_iter().map(|(i, v, _)| (i, v)).collect();
    assert_eq!(slurm_verdicts, local_verdicts, "the same verdicts on Slurm");
    let _ = std::fs::remove_dir_all(&dir);
}
