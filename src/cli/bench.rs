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
}

pub fn run(args: BenchArgs) -> Result<(), CliError> {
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
