//! Worlds of many vehicles (src/world/, `simulate --world`, `run --world`): world files read
//! and refused at their line; one clock whatever the threads (the same bits); hulls that meet
//! pushed apart and told; a fleet at rest stays at rest; the step loop allocates nothing; and
//! two scripted ArduPilots over real UDP sockets, held within a frame of each other, one of
//! them falling silent and freezing only its own vehicle.

mod common;
use common::*;
use marine_sitl::link::ardupilot::{encode_servo_packet, port_for_instance};
use marine_sitl::world::{file, World};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::counting;
#[global_allocator]
static GLOBAL: counting::Counting = counting::Counting;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("marine-sitl-world-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn world_of(path: &Path, dt_us: Option<u64>) -> World {
    let spec = file::read(path).unwrap();
    let sea = World::sea_of(&spec).unwrap();
    World::from_spec(&spec, &sea, dt_us).unwrap()
}

#[test]
fn world_files_are_refused_at_their_line_with_the_reason() {
    let d = scratch("refused");
    let cases = [
        ("name = \"w\"\n[[vehicle]]\nname = \"a\"\nfile = \"otter\"\nspeed = 3\n", "unknown field `speed`"),
        (
            "name = \"w\"\n[[vehicle]]\nname = \"a\"\nfile = \"otter\"\n[[vehicle]]\nname = \"a\"\nfile = \"otter\"\n",
            ":6: vehicle[1].name: `a`: two vehicles of the world share this name",
        ),
        (
            "name = \"w\"\n[[vehicle]]\nname = \"a\"\nfile = \"otter\"\nlink = \"ardupilot:x\"\n",
            ":5: vehicle[0].link: `ardupilot:x`: `x` is not an instance number",
        ),
        (
            "name = \"w\"\n[[vehicle]]\nname = \"a\"\nfile = \"otter\"\nstart = \"1,2\"\n",
            ":5: vehicle[0].start",
        ),
        (
            "name = \"w\"\n[[fleet]]\nname = \"f\"\nfile = \"otter\"\ncount = 0\nlayout = \"grid\"\nspacing_m = 5.0\n",
            ":5: fleet[0].count: from 1 to 100000",
        ),
        (
            "name = \"w\"\n[[fleet]]\nname = \"f\"\nfile = \"otter\"\ncount = 3\nlayout = \"spiral\"\n",
            ":6: fleet[0].layout: `spiral`: expected grid or random",
        ),
        (
            "name = \"w\"\n[[vehicle]]\nname = \"rov\"\nfile = \"bluerov2\"\nacoustic_topside = { vehicle = \"ship\" }\n",
            ":5: vehicle[0].acoustic_topside.vehicle: `ship`: no vehicle of this world has that name",
        ),
        ("name = \"w\"\n", "a world needs at least one [[vehicle]] or [[fleet]]"),
    ];
    for (k, (text, want)) in cases.iter().enumerate() {
        let p = write(&d, &format!("bad{k}.toml"), text);
        let e = file::read(&p)
            .err()
            .unwrap_or_else(|| panic!("{text}: accepted"))
            .to_string();
        assert!(
            e.contains(want) && e.contains(&p.display().to_string()),
            "{text}\n→ {e}"
        );
    }
    // The command says the same, and exits non-zero.
    let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["simulate", "--duration", "1", "--world"])
        .arg(d.join("bad1.toml"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("share this name"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_fleet_is_laid_out_as_asked_and_the_same_seed_lays_it_out_the_same() {
    let d = scratch("layout");
    let grid = write(
        &d,
        "grid.toml",
        "name = \"g\"\n[[fleet]]\nname = \"b\"\nfile = \"otter\"\ncount = 10\nlayout = \"grid\"\nspacing_m = 5.0\norigin_ne_m = [100.0, -50.0]\n",
    );
    let spec = file::read(&grid).unwrap();
    assert_eq!(spec.crafts.len(), 10);
    assert_eq!(spec.crafts[0].name, "b-0000");
    // Rows of ⌈√10⌉ = 4 along east.
    let s = spec.crafts[5].start.unwrap();
    assert_eq!((s.north, s.east), (105.0, -45.0));
    let random = "name = \"r\"\n[[fleet]]\nname = \"b\"\nfile = \"otter\"\ncount = 50\nlayout = \"random\"\narea_m = [200.0, 100.0]\nseed = 4\n";
    let (a, b) = (
        file::read(&write(&d, "r1.toml", random)).unwrap(),
        file::read(&write(&d, "r2.toml", random)).unwrap(),
    );
    for (x, y) in a.crafts.iter().zip(&b.crafts) {
        assert_eq!(x.start, y.start);
        let s = x.start.unwrap();
        assert!((0.0..200.0).contains(&s.north) && (0.0..100.0).contains(&s.east));
    }
    let other = file::read(&write(
        &d,
        "r3.toml",
        &random.replace("seed = 4", "seed = 5"),
    ))
    .unwrap();
    assert_ne!(a.crafts[0].start, other.crafts[0].start);
    // A random layout with a spacing keeps its members that far apart, or says it cannot.
    let spaced = file::read(&write(
        &d,
        "r4.toml",
        &random.replace("seed = 4", "seed = 4\nspacing_m = 12.0"),
    ))
    .unwrap();
    for (i, x) in spaced.crafts.iter().enumerate() {
        for y in &spaced.crafts[i + 1..] {
            let (p, q) = (x.start.unwrap(), y.start.unwrap());
            assert!((p.north - q.north).hypot(p.east - q.east) >= 12.0);
        }
    }
    let crowded = write(
        &d,
        "r5.toml",
        &random.replace("seed = 4", "seed = 4\nspacing_m = 40.0"),
    );
    let e = file::read(&crowded).unwrap_err().to_string();
    assert!(
        e.contains(":7: fleet[0].area_m: 50 vehicles 40 m apart do not fit in 200 × 100 m"),
        "{e}"
    );
    // Hulls that start inside each other are refused, by name, before anything steps.
    let overlapping = write(
        &d,
        "overlap.toml",
        "name = \"o\"\n[[vehicle]]\nname = \"a\"\nfile = \"otter\"\n[[vehicle]]\nname = \"b\"\nfile = \"otter\"\nstart = \"1,0,0\"\n",
    );
    for (command, end) in [("simulate", "--duration"), ("run", "--exit-after")] {
        let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args([command, end, "1", "--world"])
            .arg(&overlapping)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{command}: {err}");
        assert!(
            err.contains("a and b start 500 mm into each other"),
            "{command}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// One sea, many boats, 20 s: the final state of every one, bit for bit.
fn swarm_digest(threads: usize) -> u64 {
    let d = scratch(&format!("threads{threads}"));
    let p = write(
        &d,
        "swarm.toml",
        "name = \"s\"\nscenario = \"sea_state_3_boats\"\n[[fleet]]\nname = \"b\"\nfile = \"otter\"\ncount = 24\nlayout = \"random\"\narea_m = [60.0, 60.0]\nspacing_m = 4.0\nset = [\"port=0.6\", \"starboard=0.4@5:15\"]\n",
    );
    let mut w = world_of(&p, None);
    w.run_to(20_000_000, threads, |_| true);
    let _ = std::fs::remove_dir_all(&d);
    assert_eq!(w.time_us, 20_000_000);
    w.digest()
}

#[test]
fn the_same_world_gives_the_same_bits_on_one_two_or_three_threads() {
    let one = swarm_digest(1);
    assert_eq!(one, swarm_digest(2), "two threads");
    assert_eq!(one, swarm_digest(3), "three threads");
}

#[test]
fn the_command_line_says_the_same_digest_whatever_the_threads() {
    let run = |threads: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
            .args([
                "simulate",
                "--world",
                "two_boats_crossing",
                "--duration",
                "30",
                "--threads",
                threads,
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let digest = text
            .lines()
            .find(|l| l.starts_with("digest"))
            .unwrap()
            .to_string();
        (digest, String::from_utf8_lossy(&out.stderr).to_string())
    };
    let (a, stderr) = run("1");
    let (b, _) = run("2");
    assert_eq!(a, b);
    assert!(stderr.contains("north and west meet"), "{stderr}");
}

#[test]
fn boats_on_crossing_courses_collide_bounce_and_never_pass_through_each_other() {
    let mut w = world_of(&repo().join("worlds/two_boats_crossing.toml"), Some(20_000));
    let mut closest = f64::INFINITY;
    let mut deepest = 0.0f64;
    w.run_to(40_000_000, 1, |w| {
        let (a, b) = (&w.crafts[0].sim.state.body, &w.crafts[1].sim.state.body);
        closest = closest.min((a.position_ned - b.position_ned).norm());
        for t in w.touching() {
            deepest = deepest.max(t.depth);
        }
        true
    });
    let met = w.events.iter().filter(|e| e.started).count();
    let parted = w.events.iter().filter(|e| !e.started).count();
    assert!(met >= 1 && parted == met, "{:?}", w.events);
    // The Otter is 2 m long and 1.08 m wide: the centres stay at least about a beam apart,
    // and the hulls go at most a few centimetres into each other.
    assert!(closest > 0.9, "closest {closest}");
    assert!(deepest < 0.1, "deepest {deepest}");
    // Afterwards they go on, both still moving, and apart.
    let (a, b) = (w.crafts[0].sim.kinematics(), w.crafts[1].sim.kinematics());
    assert!(a.velocity_ned.norm() > 1.0 && b.velocity_ned.norm() > 1.0);
    assert!((a.position_ned - b.position_ned).norm() > 10.0);
    assert!(w.touching().is_empty());
}

#[test]
fn a_fleet_at_rest_in_calm_water_stays_at_rest_and_its_step_allocates_nothing() {
    let d = scratch("rest");
    let p = write(
        &d,
        "rest.toml",
        "name = \"r\"\n[[fleet]]\nname = \"b\"\nfile = \"otter\"\ncount = 9\nlayout = \"grid\"\nspacing_m = 3.0\n[[vehicle]]\nname = \"rov\"\nfile = \"bluerov2\"\nstart = \"-20,0,5\"\n",
    );
    let mut w = world_of(&p, None);
    let start: Vec<_> = w
        .crafts
        .iter()
        .map(|c| c.sim.state.body.position_ned)
        .collect();
    // Warm up (buffers grow to their size), then count.
    w.run_to(1_000_000, 1, |_| true);
    let before = counting::allocations();
    w.run_to(60_000_000, 1, |_| true);
    let allocated = counting::allocations() - before;
    assert_eq!(allocated, 0, "the world's step allocated");
    for (c, s) in w.crafts.iter().zip(&start) {
        let moved = (c.sim.state.body.position_ned - s).norm();
        // The BlueROV2 is a little buoyant: it rises at most a few centimetres a minute.
        assert!(
            moved < 0.05 || c.name == "rov",
            "{} moved {moved} m",
            c.name
        );
    }
    assert!(w.events.is_empty(), "{:?}", w.events);
    let _ = std::fs::remove_dir_all(&d);
}

/// A scripted ArduPilot: from `boot` seconds on, servo frames at `rate` Hz of its own clock,
/// each answered before the next (lockstep), until `seconds` of wall time; then silent.
/// Returns the state timestamps it was sent, with when each came.
fn scripted_ardupilot(
    port: u16,
    rate: u16,
    boot: f64,
    seconds: f64,
) -> std::thread::JoinHandle<Vec<(Instant, f64)>> {
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs_f64(boot));
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let target = format!("127.0.0.1:{port}");
        let mut buf = [0u8; 2048];
        let mut stamps = Vec::new();
        let started = Instant::now();
        let mut count = 0u32;
        while started.elapsed().as_secs_f64() + boot < seconds {
            let packet = encode_servo_packet(rate, count, &[1500; 16]);
            if socket.send_to(&packet, &target).is_err() {
                std::thread::sleep(Duration::from_millis(50));
                continue;
            }
            // No answer (the simulator not there yet, or holding this vehicle back): the
            // same frame again, as ArduPilot resends it.
            if let Ok((n, _)) = socket.recv_from(&mut buf) {
                {
                    let text = String::from_utf8_lossy(&buf[..n]).to_string();
                    if let Some(t) = text
                        .split("\"timestamp\":")
                        .nth(1)
                        .and_then(|r| r.split(',').next())
                        .and_then(|v| v.parse::<f64>().ok())
                    {
                        stamps.push((Instant::now(), t));
                    }
                    count += 1;
                }
            }
        }
        stamps
    })
}

#[test]
fn two_scripted_ardupilots_share_one_clock_and_a_silent_one_holds_no_one_back() {
    let d = scratch("lockstep");
    let (a, b) = (120u16, 121u16);
    let world = write(
        &d,
        "two.toml",
        &format!(
            "name = \"two\"\n\
             [[vehicle]]\nname = \"fast\"\nfile = \"otter\"\nlink = \"ardupilot:{a}\"\n\
             [[vehicle]]\nname = \"slow\"\nfile = \"otter\"\nstart = \"0,20,0\"\nlink = \"ardupilot:{b}\"\n\
             [[vehicle]]\nname = \"drifter\"\nfile = \"otter\"\nstart = \"30,0,0\"\nset = [\"port=0.5\", \"starboard=0.5\"]\n"
        ),
    );
    let out = d.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(["run", "--world"])
        .arg(&world)
        .arg("--out")
        .arg(&out)
        .args(["--exit-after", "10"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The fast one at 1200 Hz for 9 s; the slow one at 400 Hz, booting 2.5 s later (longer
    // than a silence that freezes: the world's clock waits for it all the same) and silent
    // after 5.5 s.
    let fast = scripted_ardupilot(port_for_instance(a), 1200, 0.0, 9.0);
    let slow = scripted_ardupilot(port_for_instance(b), 400, 2.5, 5.5);
    let (fast, slow) = (fast.join().unwrap(), slow.join().unwrap());
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stderr = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert!(status.is_some_and(|s| s.success()), "{stderr}");
    // While both were there, the world's record: never more than one frame ahead.
    let clock = stderr
        .lines()
        .find(|l| l.starts_with("world clock:"))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(clock.contains("less than its own frame"), "{clock}");
    // The slow one's last time, and the fast one's going on past it once the slow one froze.
    let slow_end = slow.last().unwrap().1;
    let fast_end = fast.last().unwrap().1;
    // Until the slow one came, the fast one was held at its first frame.
    let slow_came = slow[0].0;
    let fast_before = fast
        .iter()
        .filter(|(at, _)| *at < slow_came)
        .map(|(_, t)| *t)
        .fold(0.0, f64::max);
    assert!(
        fast_before <= 1.0 / 1200.0 + 1e-6,
        "the fast one ran to {fast_before} s before the slow one came"
    );
    assert!(slow_end > 0.1, "the slow one stepped: {slow_end}");
    assert!(
        fast_end > slow_end + 1.0,
        "fast {fast_end} s, slow froze at {slow_end} s"
    );
    assert!(
        stderr.contains("slow: nothing from its autopilot for 2 s: frozen"),
        "{stderr}"
    );
    // While the slow one was live, the fast one waited for it: the fast one's time at the
    // moment the slow one's last reply went out was within a frame of it.
    let fast_at_freeze = fast
        .iter()
        .map(|(_, t)| *t)
        .filter(|t| *t <= slow_end + 0.0026)
        .fold(0.0, f64::max);
    assert!(
        (fast_at_freeze - slow_end).abs() <= 0.0026,
        "fast {fast_at_freeze} slow {slow_end}"
    );
    // The open-loop vehicle followed the clock: its log ends near the others' time, moving.
    let drifter = std::fs::read_to_string(out.join("drifter.csv")).unwrap();
    let last: Vec<f64> = drifter
        .lines()
        .last()
        .unwrap()
        .split(',')
        .take(3)
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        (last[0] - fast_end).abs() < 0.1,
        "drifter at {} s, fast at {fast_end} s",
        last[0]
    );
    assert!(last[1] > 30.5, "the drifter went north: {last:?}");
    // Each linked vehicle's truth log is there.
    for n in ["fast", "slow"] {
        assert!(out.join(format!("{n}.csv")).is_file());
    }
    let _ = std::fs::remove_dir_all(&d);
}
