//! What `marine-sitl bench` and the criterion benchmarks (`benches/`) both time, written
//! once: the vehicles' steps under mid commands, the floors they are held against
//! ([`floor`]: the hand-written 6-DOF step of `tools/floors/floor6dof.c`; [`loopback`]: an
//! instant UDP echo), and the two links' round trips with a scripted autopilot on loopback.
//! In the library rather than in `benches/` because the command needs it too and a bench
//! target can use only the library. Speed is measured here, never asserted.

pub mod floor;
pub mod loopback;
pub mod swarm;

use crate::link::ardupilot::ArduPilotThread;
use crate::link::hil::HilSession;
use crate::link::hil_runner::{ClockOptions, HilThread};
use crate::link::transport::LinkSpec;
use crate::physics::Restoring;
use crate::sensors::SensorSuite;
use crate::sim::{Simulation, DEFAULT_DT_US};
use crate::start::Start;
use crate::vehicle::{Dynamics, Vehicle};
use loopback::{ScriptedArduPilot, ScriptedPx4};
use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The command every actuator is given: half way, so that thrusters spin, fins deflect and
/// wheels turn (a neutral command would time a vehicle whose actuators do nothing).
pub const MID_COMMAND: f64 = 0.5;

/// ArduPilot's frame rate in the lockstep bench (ArduSub's and Rover's SITL default).
pub const ARDUPILOT_FRAME_RATE: u16 = 1200;

/// The vehicle files in `dir` (`*.toml`), sorted.
pub fn vehicle_files(dir: &Path) -> io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    Ok(files)
}

/// Whether the vehicle has a floor to be held against: the floor is a marine body with
/// thrusters; a wheeled robot's step is a different thing.
pub fn floor_applies(vehicle: &Vehicle) -> bool {
    matches!(vehicle.dynamics, Dynamics::Marine(_)) && !vehicle.actuators.is_empty()
}

/// Where a marine craft is timed: in open water, as the floor is (a seafloor this deep that
/// no run of the bench reaches), and a submerged one this far down, where it works (at the
/// surface its thrusters' immersion is part of every evaluation; on the seafloor, the contact
/// points are).
pub const OPEN_WATER_DEPTH_M: f64 = 10_000.0;
pub const SUBMERGED_START_DEPTH_M: f64 = 10.0;

/// The vehicle at 1 kHz with every actuator at [`MID_COMMAND`]; a marine craft in open water,
/// a submerged one [`SUBMERGED_START_DEPTH_M`] down.
pub fn driven(vehicle: Vehicle) -> Simulation {
    commanded(Simulation::new(in_open_water(vehicle), DEFAULT_DT_US))
}

/// The scenario whose tether [`tethered`] puts on a vehicle.
pub const TETHER_SCENARIO: &str = "tether_rov";

/// [`driven`], on the tether of `scenarios/tether_rov.toml` cut into `segments` (its other
/// keys as the file gives them), in the file's still water: what a tether adds to a step.
pub fn tethered(vehicle: Vehicle, segments: usize) -> Result<Simulation, String> {
    let path = crate::catalogue::scenario(Path::new(TETHER_SCENARIO));
    let text = crate::catalogue::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let cut = text.replace("segments = 20 ", &format!("segments = {segments} "));
    if segments != 20 && cut == text {
        return Err(format!("{}: no `segments = 20` to change", path.display()));
    }
    let scenario = crate::scenario::parse(&cut, &path).map_err(|e| e.to_string())?;
    let mut vehicle = in_open_water(vehicle);
    scenario
        .apply_tether(&mut vehicle)
        .map_err(|e| e.to_string())?;
    Ok(commanded(Simulation::new(vehicle, DEFAULT_DT_US)))
}

fn commanded(mut sim: Simulation) -> Simulation {
    for i in 0..sim.vehicle.actuators.len() {
        sim.set_command(i, MID_COMMAND);
    }
    sim
}

/// A marine craft in open water ([`OPEN_WATER_DEPTH_M`]), a submerged one
/// [`SUBMERGED_START_DEPTH_M`] down.
fn in_open_water(mut vehicle: Vehicle) -> Vehicle {
    if let Dynamics::Marine(body) = &vehicle.dynamics {
        let submerged = matches!(body.restoring, Restoring::Submerged { .. });
        vehicle.environment.seafloor_depth = OPEN_WATER_DEPTH_M;
        if submerged {
            let start = Start {
                north: 0.0,
                east: 0.0,
                down: SUBMERGED_START_DEPTH_M,
                yaw_deg: None,
            };
            // Nothing refuses a start 10 m down in 10 km of water.
            let _ = vehicle.place(&start);
        }
    }
    vehicle
}

/// The servo pulses that give every mapped actuator [`MID_COMMAND`] (1500 µs elsewhere).
pub fn mid_pwm(vehicle: &Vehicle) -> [u16; 16] {
    let mut pwm = [1500u16; 16];
    for ch in &vehicle.ardupilot_channels {
        if let Some(p) = ch.channel.checked_sub(1).and_then(|i| pwm.get_mut(i)) {
            *p = ch.pwm.to_pwm(MID_COMMAND).round() as u16;
        }
    }
    pwm
}

/// HIL_ACTUATOR_CONTROLS that give every actuator [`MID_COMMAND`] (through the `[px4]` map,
/// or control i to actuator i without one, as the link reads them).
pub fn mid_controls(vehicle: &Vehicle) -> [f32; 16] {
    let mut controls = [0.0f32; 16];
    if vehicle.px4_controls.is_empty() {
        for c in controls.iter_mut().take(vehicle.actuators.len()) {
            *c = MID_COMMAND as f32;
        }
    }
    for m in &vehicle.px4_controls {
        if let Some(c) = controls.get_mut(m.index) {
            *c = if m.reversed {
                -MID_COMMAND
            } else {
                MID_COMMAND
            } as f32;
        }
    }
    controls
}

/// The ArduPilot JSON link serving `vehicle` (driven by [`mid_pwm`]) on a free loopback
/// port, and a scripted ArduPilot in lockstep with it.
pub fn ardupilot_lockstep(vehicle: Vehicle) -> io::Result<(ArduPilotThread, ScriptedArduPilot)> {
    let pwm = mid_pwm(&vehicle);
    let server = ArduPilotThread::start(Simulation::new(vehicle, DEFAULT_DT_US), "127.0.0.1:0")?;
    let client = ScriptedArduPilot::new(server.addr, ARDUPILOT_FRAME_RATE, &pwm)?;
    Ok((server, client))
}

/// The MAVLink HIL link serving `vehicle` over TCP on a free loopback port, without sensor
/// noise, and a scripted PX4 connected to it in lockstep (driving [`mid_controls`]). The
/// lockstep and autopilot timeouts are long, so that a pause on the bench's side (a
/// benchmark harness between its samples) is not taken for a lost reply and stepped over.
pub fn hil_lockstep(vehicle: Vehicle) -> io::Result<(HilThread, ScriptedPx4)> {
    let controls = mid_controls(&vehicle);
    let sim = Simulation::new(vehicle, DEFAULT_DT_US);
    let sensors = SensorSuite::for_vehicle(&sim.vehicle, None).map_err(io::Error::other)?;
    let session = HilSession::new(sensors, sim.vehicle.kind, 1_700_000_000_000_000);
    let clock = ClockOptions {
        speedup: None,
        lockstep_timeout: Duration::from_secs(1),
        autopilot_timeout: Duration::from_secs(3600),
    };
    let server = HilThread::start(sim, session, LinkSpec::TcpIn("127.0.0.1:0".into()), clock)?;
    let addr = server
        .addr
        .ok_or_else(|| io::Error::other("a TCP link without an address"))?;
    let client = ScriptedPx4::connect(addr, controls)?;
    Ok((server, client))
}

/// The mean wall time of one call of `f` (µs) over `n` calls, after `warmup` untimed ones;
/// the first error ends the timing.
pub fn try_mean_us<E>(warmup: u64, n: u64, mut f: impl FnMut() -> Result<(), E>) -> Result<f64, E> {
    for _ in 0..warmup {
        f()?;
    }
    let start = std::time::Instant::now();
    for _ in 0..n {
        f()?;
    }
    Ok(start.elapsed().as_secs_f64() * 1e6 / n.max(1) as f64)
}

/// Times `a` and `b` in `rounds` alternating rounds of `n` calls each (after `warmup` calls
/// of each) and gives each one's best round, as the mean of a call (µs). On a shared machine
/// the load changes within a run: alternating exposes both to the same load, so that their
/// ratio holds, and the best round is the least disturbed one.
pub fn compare_us<E>(
    rounds: u32,
    warmup: u64,
    n: u64,
    mut a: impl FnMut() -> Result<(), E>,
    mut b: impl FnMut() -> Result<(), E>,
) -> Result<(f64, f64), E> {
    let (mut best_a, mut best_b) = (f64::INFINITY, f64::INFINITY);
    for round in 0..rounds.max(1) {
        let w = if round == 0 { warmup } else { 0 };
        best_a = best_a.min(try_mean_us(w, n, &mut a)?);
        best_b = best_b.min(try_mean_us(w, n, &mut b)?);
    }
    Ok((best_a, best_b))
}

/// [`compare_us`] for calls that cannot fail.
pub fn compare_infallible_us(
    rounds: u32,
    warmup: u64,
    n: u64,
    mut a: impl FnMut(),
    mut b: impl FnMut(),
) -> (f64, f64) {
    compare_us(
        rounds,
        warmup,
        n,
        || {
            a();
            Ok::<(), std::convert::Infallible>(())
        },
        || {
            b();
            Ok(())
        },
    )
    .unwrap_or_else(|e| match e {})
}

/// The best of `rounds` rounds of `n` calls (after `warmup`), as the mean of a call (µs):
/// [`compare_us`] with nothing to compare with.
pub fn best_us(rounds: u32, warmup: u64, n: u64, mut f: impl FnMut()) -> f64 {
    compare_infallible_us(rounds, warmup, n, &mut f, || {}).0
}
