//! `marine-sitl bench`: how fast the physics steps and the ArduPilot lockstep turns over on
//! this machine. Build with `--release`; compare with the floors in `tools/bench_vs_floor.sh`.

use super::CliError;
use crate::config::load_vehicle;
use crate::link::ardupilot::{encode_servo_packet, ArduPilotServer};
use crate::sim::Simulation;
use clap::Args;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Vehicle files to time (default: every file in params/vehicles/).
    pub vehicles: Vec<PathBuf>,
    /// Simulated seconds per vehicle.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// ArduPilot lockstep frames to exchange over loopback (0 to skip).
    #[arg(long, default_value_t = 20_000)]
    pub frames: u32,
}

pub fn run(args: BenchArgs) -> Result<(), CliError> {
    let mut files = args.vehicles.clone();
    if files.is_empty() {
        let dir = PathBuf::from("params/vehicles");
        let entries = std::fs::read_dir(&dir).map_err(|source| CliError::Io {
            path: dir.clone(),
            source,
        })?;
        files = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
    }
    if cfg!(debug_assertions) {
        println!(
            "note: a debug build; run `cargo run --release -- bench` for numbers worth comparing"
        );
    }
    println!(
        "{:<22} {:>12} {:>12} {:>14}",
        "vehicle", "steps/s", "µs/step", "× real time"
    );
    for f in &files {
        let vehicle = load_vehicle(f)?;
        let mut sim = Simulation::new(vehicle, 1000);
        for i in 0..sim.vehicle.actuators.len() {
            sim.set_command(i, 0.5);
        }
        let steps = (args.seconds * 1000.0).round().max(1.0) as u64;
        let start = Instant::now();
        for _ in 0..steps {
            sim.step();
        }
        let el = start.elapsed().as_secs_f64();
        println!(
            "{:<22} {:>12.0} {:>12.3} {:>14.0}",
            sim.vehicle.name,
            steps as f64 / el,
            el * 1e6 / steps as f64,
            args.seconds / el
        );
    }
    sea_cost(&files, args.seconds)?;
    if args.frames > 0 {
        let path = files
            .iter()
            .find(|p| p.ends_with("bluerov2.toml"))
            .cloned()
            .unwrap_or_else(|| files[0].clone());
        let frames = lockstep_frames_per_second(&path, args.frames)?;
        println!(
            "\nArduPilot JSON lockstep over loopback ({}): {frames:.0} frames/s",
            path.display()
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
    let steps = (seconds * 1000.0).round().max(1.0) as u64;
    let time = |sim: &mut Simulation| {
        for i in 0..sim.vehicle.actuators.len() {
            sim.set_command(i, 0.5);
        }
        let start = Instant::now();
        for _ in 0..steps {
            sim.step();
        }
        start.elapsed().as_secs_f64() * 1e6 / steps as f64
    };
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
        let mut calm = Simulation::new(vehicle.clone(), 1000);
        let mut wavy = Simulation::new(vehicle, 1000);
        let mut spec = sea.clone();
        if name.starts_with("bluerov2") {
            spec.wind = None;
        }
        wavy.set_sea(spec);
        let (c, w) = (time(&mut calm), time(&mut wavy));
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

/// Plays ArduPilot's side against an in-process server: one packet, wait for its reply.
fn lockstep_frames_per_second(path: &std::path::Path, frames: u32) -> Result<f64, CliError> {
    let io = |source| CliError::Io {
        path: PathBuf::from("127.0.0.1"),
        source,
    };
    let mut sim = Simulation::new(load_vehicle(path)?, 1000);
    let mut server = ArduPilotServer::bind("127.0.0.1:0").map_err(io)?;
    let addr = server.local_addr().map_err(io)?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let handle = std::thread::spawn(move || server.serve_until(&mut sim, &flag));
    let client = UdpSocket::bind("127.0.0.1:0").map_err(io)?;
    client
        .set_read_timeout(Some(Duration::from_secs(2)))
        .map_err(io)?;
    let mut buf = [0u8; 2048];
    let pwm = [1500u16; 16];
    let warmup = 100;
    let mut start = Instant::now();
    for f in 0..frames + warmup {
        if f == warmup {
            start = Instant::now();
        }
        client
            .send_to(&encode_servo_packet(1200, f, &pwm), addr)
            .map_err(io)?;
        client.recv_from(&mut buf).map_err(io)?;
    }
    let rate = f64::from(frames) / start.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let _ = handle.join();
    Ok(rate)
}
