//! `marine-sitl bench`: how fast the physics steps and the links turn over on this machine,
//! each against its floor measured in the same run (shared machines are noisy: read the
//! ratios). The timed pieces are `crate::bench`'s, which the criterion benchmarks in
//! `benches/` time too. Build with `--release`.

use super::error::CliError;
use super::load::load_vehicle;
use crate::bench::floor::floor;
use crate::bench::loopback::{Echo, ScriptedArduPilot, ScriptedPx4};
use crate::bench::{
    ardupilot_lockstep, best_us, compare_infallible_us, compare_us, driven, floor_applies,
    hil_lockstep, mid_controls, mid_pwm, vehicle_files, ARDUPILOT_FRAME_RATE,
};
use clap::Args;
use std::io;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Vehicle files to time (default: every file in params/vehicles/, or the catalogue's).
    pub vehicles: Vec<PathBuf>,
    /// Simulated seconds per vehicle (and as many floor steps).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Round trips to time on each link and its floor over loopback (0 to skip).
    #[arg(long, default_value_t = 20_000)]
    pub frames: u32,
    /// Instead: the swarm table, for these counts of Otters (1,10,100,1000) in Hs 2 m, Tp 8 s,
    /// wind 10 m/s, each count by each --components and --threads: µs per vehicle-step,
    /// vehicle-steps per second, simulated seconds per wall second, resident memory.
    #[arg(long, value_name = "N,N,…", value_delimiter = ',')]
    pub swarm: Vec<usize>,
    /// With --swarm: the wave components (ASVLite's counts are odd: 15, 101, 261).
    #[arg(long, value_name = "C,C,…", value_delimiter = ',', default_values_t = [15, 101, 261])]
    pub components: Vec<usize>,
    /// With --swarm: the threads to step on (each row once per count).
    #[arg(long, value_name = "T,T,…", value_delimiter = ',', default_values_t = [1, 2])]
    pub threads: Vec<usize>,
    /// With --swarm: vehicle-steps per row (its simulated time is this over the count and
    /// the rate of steps).
    #[arg(long, default_value_t = 2_000_000)]
    pub vehicle_steps: u64,
    /// With --swarm: the step (s); 0.04 is ASVLite's, fixed in its code.
    #[arg(long, default_value_t = 0.04)]
    pub swarm_dt: f64,
}

pub fn run(args: BenchArgs) -> Result<(), CliError> {
    if !args.swarm.is_empty() {
        return swarm_table(&args);
    }
    let mut files = args.vehicles.clone();
    if files.is_empty() {
        let dir = PathBuf::from("params/vehicles");
        files = if dir.is_dir() {
            vehicle_files(&dir).map_err(|source| CliError::Io { path: dir, source })?
        } else {
            // Outside a checkout: the catalogue built into the binary.
            crate::catalogue::vehicles()
                .into_iter()
                .map(|name| crate::catalogue::vehicle(std::path::Path::new(name)))
                .collect()
        };
    }
    if files.is_empty() {
        return Err(CliError::Usage("no vehicle files to time".into()));
    }
    if cfg!(debug_assertions) {
        println!(
            "note: a debug build; run `cargo run --release -- bench` for numbers worth comparing"
        );
    }
    steps(&files, args.seconds)?;
    sea_cost(&files, args.seconds)?;
    tether_cost(&files, args.seconds)?;
    if args.frames > 0 {
        let path = files
            .iter()
            .find(|p| p.ends_with("bluerov2.toml"))
            .unwrap_or(&files[0]);
        round_trips(path, args.frames)?;
    }
    Ok(())
}

/// This process's resident memory (MB), from /proc.
fn resident_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// `bench --swarm`: one world per (count, components), stepped on each number of threads
/// from the same start (the same bits whatever the threads: the digest says so).
fn swarm_table(args: &BenchArgs) -> Result<(), CliError> {
    if cfg!(debug_assertions) {
        println!("note: a debug build; `cargo run --release -- bench --swarm …` for numbers worth comparing");
    }
    if !(args.swarm_dt.is_finite() && args.swarm_dt > 0.0) {
        return Err(CliError::Usage(format!(
            "--swarm-dt {}: must be positive",
            args.swarm_dt
        )));
    }
    let dt_us = ((args.swarm_dt * 1e6).round() as u64).max(1);
    println!(
        "{:>6} {:>5} {:>3} {:>9} {:>9} {:>14} {:>17} {:>12} {:>10} {:>10}  digest",
        "N",
        "comp",
        "thr",
        "sim s",
        "wall s",
        "µs/veh-step",
        "veh-steps/s",
        "× real time",
        "RSS MB",
        "RSS end"
    );
    for &n in &args.swarm {
        for &c in &args.components {
            let steps = (args.vehicle_steps / n.max(1) as u64).max(10);
            let end_us = steps * dt_us;
            for &t in &args.threads {
                let mut world = crate::bench::swarm::swarm(n.max(1), c.max(1), dt_us)?;
                // A tenth of the run first, untimed: caches, pages, the contacts' buffers.
                let warm = (end_us / 10).max(dt_us);
                world.run_to(warm, t, |_| true);
                let rss = resident_mb();
                let start = std::time::Instant::now();
                world.run_to(warm + end_us, t, |_| true);
                let wall = start.elapsed().as_secs_f64();
                let vs = steps as f64 * n as f64;
                println!(
                    "{:>6} {:>5} {:>3} {:>9.1} {:>9.2} {:>14.3} {:>17.0} {:>12.1} {:>10.1} {:>10.1}  {:016x}",
                    n,
                    c,
                    t,
                    end_us as f64 * 1e-6,
                    wall,
                    wall * 1e6 / vs,
                    vs / wall,
                    end_us as f64 * 1e-6 / wall,
                    rss,
                    resident_mb(),
                    world.digest()
                );
            }
        }
    }
    println!("(Otters at half thrust, 25 m apart, JONSWAP Hs 2 m Tp 8 s from 270° with the components given, wind 10 m/s gusting 1.5 m/s, current 0.3 m/s toward 045°; step {} ms)", dt_us as f64 * 1e-3);
    Ok(())
}

/// Rounds each timing is split into, alternating with its floor: see [`compare_us`].
const ROUNDS: u32 = 5;

/// Each vehicle's step under mid commands, alternating with the hand-written floor with as
/// many thrusters.
fn steps(files: &[PathBuf], seconds: f64) -> Result<(), CliError> {
    let steps = (seconds * 1000.0 / f64::from(ROUNDS)).round().max(1.0) as u64;
    let warmup = (steps / 10).max(1);
    println!(
        "{:<22} {:>10} {:>12} {:>16} {:>8}",
        "vehicle", "µs/step", "× real time", "floor µs (thr.)", "ratio"
    );
    for f in files {
        let mut sim = driven(load_vehicle(f)?);
        let n = sim.vehicle.actuators.len();
        let floor_for = floor_applies(&sim.vehicle).then(|| floor(n)).flatten();
        let (us, floor_us) = match floor_for {
            Some(mut fl) => {
                let (us, fl_us) =
                    compare_infallible_us(ROUNDS, warmup, steps, || sim.step(), || fl.step());
                (us, Some(fl_us))
            }
            None => (best_us(ROUNDS, warmup, steps, || sim.step()), None),
        };
        let (floor_col, ratio_col) = match floor_us {
            Some(fl) => (format!("{fl:.3} ({n})"), format!("{:.2}", us / fl)),
            None => ("—".to_string(), "—".to_string()),
        };
        println!(
            "{:<22} {:>10.3} {:>12.0} {:>16} {:>8}{}",
            sim.vehicle.name,
            us,
            1000.0 / us,
            floor_col,
            ratio_col,
            if sim.blow_up().is_some() {
                "  (blew up: not a step's time)"
            } else {
                ""
            }
        );
    }
    println!("(best of {ROUNDS} rounds, each alternating with its floor)");
    Ok(())
}

/// The two links' lockstep round trips with a scripted autopilot, each alternating with a
/// server that answers at once on the same transport.
fn round_trips(path: &Path, frames: u32) -> Result<(), CliError> {
    let io_err = |source: io::Error| CliError::Io {
        path: PathBuf::from("127.0.0.1"),
        source,
    };
    let vehicle = load_vehicle(path)?;
    let n = u64::from(frames / ROUNDS).max(1);
    let warmup = (n / 10).max(100);

    let echo = Echo::udp().map_err(io_err)?;
    let mut floor_client =
        ScriptedArduPilot::new(echo.addr, ARDUPILOT_FRAME_RATE, &mid_pwm(&vehicle))
            .map_err(io_err)?;
    let (server, mut client) = ardupilot_lockstep(vehicle.clone()).map_err(io_err)?;
    let (udp, udp_floor) = compare_us(
        ROUNDS,
        warmup,
        n,
        || client.round_trip().map(|_| ()),
        || floor_client.round_trip().map(|_| ()),
    )
    .map_err(io_err)?;
    drop(echo);
    server.finish().map_err(io_err)?;

    let echo = Echo::tcp_hil_sensor().map_err(io_err)?;
    let mut floor_client =
        ScriptedPx4::connect(echo.addr, mid_controls(&vehicle)).map_err(io_err)?;
    let (server, mut client) = hil_lockstep(vehicle.clone()).map_err(io_err)?;
    let (tcp, tcp_floor) = compare_us(
        ROUNDS,
        warmup,
        n,
        || client.round_trip().map(|_| ()),
        || floor_client.round_trip().map(|_| ()),
    )
    .map_err(io_err)?;
    drop((floor_client, echo, client));
    server.finish().map_err(io_err)?;

    println!(
        "\n{:<40} {:>10} {:>10} {:>10} {:>8}",
        format!("lockstep round trip ({})", vehicle.name),
        "µs/frame",
        "frames/s",
        "floor µs",
        "ratio"
    );
    for (name, us, floor_us) in [
        ("ArduPilot JSON over UDP (1 frame)", udp, udp_floor),
        ("MAVLink HIL over TCP (4 ms of steps)", tcp, tcp_floor),
    ] {
        println!(
            "{:<40} {:>10.2} {:>10.0} {:>10.2} {:>8.2}",
            name,
            us,
            1e6 / us,
            floor_us,
            us / floor_us
        );
    }
    println!(
        "(floors: an instant answer on the same transport to the same scripted autopilot; best of {ROUNDS} rounds, alternating)"
    );
    Ok(())
}

/// What a tether costs per step: the BlueROV2 alone and on scenarios/tether_rov.toml's 50 m
/// tether in 20 and in 50 segments, timed alternately.
fn tether_cost(files: &[PathBuf], seconds: f64) -> Result<(), CliError> {
    let Some(path) = files.iter().find(|p| p.ends_with("bluerov2.toml")) else {
        return Ok(());
    };
    let steps = (seconds * 1000.0 / f64::from(ROUNDS)).round().max(1.0) as u64;
    println!(
        "\n{:<22} {:>12} {:>12} {:>8} {:>10}  (scenarios/tether_rov.toml's tether, 1 ms steps)",
        "on a tether", "alone µs", "tethered µs", "ratio", "sub-steps"
    );
    for segments in [20, 50] {
        let vehicle = load_vehicle(path)?;
        let mut alone = driven(vehicle.clone());
        let mut on = crate::bench::tethered(vehicle, segments).map_err(CliError::Usage)?;
        let (a, t) = compare_infallible_us(
            ROUNDS,
            (steps / 10).max(1),
            steps,
            || alone.step(),
            || on.step(),
        );
        let substeps = on.tether().map_or(0, |t| t.substeps());
        println!(
            "{:<22} {:>12.3} {:>12.3} {:>8.2} {:>10}",
            format!("{}, {segments} segments", on.vehicle.name),
            a,
            t,
            t / a,
            substeps
        );
    }
    Ok(())
}

/// What a sea costs per step: the same vehicle calm and in a 100-component JONSWAP sea with
/// wind and a varying current, timed one after the other.
fn sea_cost(files: &[PathBuf], seconds: f64) -> Result<(), CliError> {
    use crate::sea::waves::{SeawaySpec, Spectrum};
    use crate::sea::{CurrentProfile, CurrentSpec, SeaSpec, Variation, WindSpec};
    let sea = SeaSpec {
        waves: Some(SeawaySpec {
            spectrum: Spectrum::Jonswap {
                hs: 0.9,
                tp: 4.5,
                gamma: 3.3,
            },
            from_deg: 45.0,
            spreading: 8.0,
            components: 100,
            seed: 1,
        }),
        wind: Some(WindSpec {
            speed_m_s: 6.0,
            from_deg: 45.0,
            gusts: Some(Variation {
                speed_sigma_m_s: 1.0,
                direction_sigma_deg: 10.0,
                time_constant_s: 10.0,
            }),
        }),
        current: Some(CurrentSpec {
            speed_m_s: 0.2,
            toward_deg: 0.0,
            profile: CurrentProfile::PowerLaw {
                exponent: 1.0 / 7.0,
            },
            variation: Some(Variation {
                speed_sigma_m_s: 0.02,
                direction_sigma_deg: 3.0,
                time_constant_s: 60.0,
            }),
        }),
        seed: 1,
    };
    let steps = (seconds * 1000.0 / f64::from(ROUNDS)).round().max(1.0) as u64;
    println!(
        "\n{:<22} {:>12} {:>12} {:>8}  (100 wave components, wind, current)",
        "in a sea", "calm µs", "sea µs", "ratio"
    );
    for name in ["otter.toml", "bluerov2_heavy.toml"] {
        let Some(path) = files.iter().find(|p| p.ends_with(name)) else {
            continue;
        };
        let mut vehicle = load_vehicle(path)?;
        if name.starts_with("bluerov2") {
            // Near the surface, where the waves reach it.
            let _ = vehicle.place(&crate::start::Start {
                north: 0.0,
                east: 0.0,
                down: 2.0,
                yaw_deg: None,
            });
        }
        let mut calm = driven(vehicle.clone());
        let mut wavy = driven(vehicle);
        let mut spec = sea.clone();
        if name.starts_with("bluerov2") {
            spec.wind = None;
        }
        wavy.set_sea(spec);
        let (c, w) = compare_infallible_us(
            ROUNDS,
            (steps / 10).max(1),
            steps,
            || calm.step(),
            || wavy.step(),
        );
        println!(
            "{:<22} {:>12.3} {:>12.3} {:>8.2}",
            calm.vehicle.name,
            c,
            w,
            w / c
        );
    }
    Ok(())
}
