//! `marine-sitl simulate`: open loop, as fast as possible.

use super::error::CliError;
use crate::commands::{commands_at, parse_set, CommandWindow};
use crate::output::TrajectoryWriter;
use crate::sim::Simulation;
use crate::stability::{recommended_dt, step_text};
use crate::view::{FoxgloveView, ViewOptions};
use clap::Args;
use nalgebra::Vector6;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The vehicle file (TOML), or a catalogue name.
    #[arg(required_unless_present = "world")]
    pub vehicle: Option<PathBuf>,
    /// A world (worlds/*.toml, or a catalogue name) instead of one vehicle: its vehicles in
    /// one sea, on one clock, hulls that meet in contact. --set NAME.ACTUATOR=VALUE[@T0:T1]
    /// (NAME `*` for every vehicle) adds to a vehicle's commands; --out DIR writes a CSV per
    /// vehicle and contacts.csv.
    /// --record FILE.mcap records every vehicle in one scene, each under its name.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["vehicle", "start", "current", "force", "torque", "fault"])]
    pub world: Option<PathBuf>,
    /// With --world: the threads the vehicles are stepped on (default: one per core when a
    /// step is long enough to be worth sharing, else one). The trajectories are the same bit
    /// for bit whatever the number.
    #[arg(long, requires = "world")]
    pub threads: Option<usize>,
    /// Simulated time to run (s).
    #[arg(long)]
    pub duration: f64,
    /// Physics step (s), 1e-6..1. Without it, the step `check` recommends for the vehicle
    /// (a fraction of its stiffest mode's stable RK4 step and of its fastest actuator lag,
    /// e.g. 50 ms), made shorter with --record to divide --every. Steps also end where a
    /// --set window or a --fault starts or ends.
    #[arg(long)]
    pub dt: Option<f64>,
    /// Interval between output rows (s): rows at its multiples, whatever the step (those
    /// between steps from RK4's continuous extension of the step they fall in).
    #[arg(long, default_value_t = 0.02)]
    pub every: f64,
    /// Actuator command: NAME=VALUE with VALUE in −1..1, optionally only from T0 to T1 s
    /// (NAME=VALUE@T0:T1). Repeat for several actuators or windows; outside every window of
    /// an actuator its command is 0.
    #[arg(long = "set", value_name = "NAME=VALUE[@T0:T1]")]
    pub set: Vec<String>,
    /// Constant external force in body axes (N).
    #[arg(long, value_name = "FX,FY,FZ", allow_hyphen_values = true)]
    pub force: Option<String>,
    /// Constant external moment in body axes (N·m).
    #[arg(long, value_name = "MX,MY,MZ", allow_hyphen_values = true)]
    pub torque: Option<String>,
    /// Start the vehicle at N,E,D metres from home (NED), heading YAW_DEG (default the
    /// file's), at rest: a boat at its draft and trim (D = 0), a submerged body at the
    /// attitude its weight and buoyancy give it, a rover on the ground (D = 0).
    #[arg(long, value_name = "N,E,D[,YAW_DEG]", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// A constant current instead of the file's: SPEED (m/s), flowing toward DIR_DEG
    /// (0 north, 90 east).
    #[arg(long, value_name = "SPEED,DIR_DEG")]
    pub current: Option<String>,
    #[command(flatten)]
    pub sea: super::load::SeaArgs,
    /// Write the trajectory to this CSV instead of printing a summary.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// An actuator fault on the timeline, in seconds of simulated time (no TO: to the end):
    /// NAME:fail, NAME:efficiency=F, NAME:stuck, NAME:reversed, NAME:offset=X. Repeat for
    /// several. (Sensor and link faults need a link: `run`.)
    #[arg(long, value_name = "NAME:KIND[=VALUE]@FROM[:TO]")]
    pub fault: Vec<String>,
    /// Record the run for Foxglove to this MCAP file (created or overwritten): poses and
    /// time series every --every, the scene every 0.2 s or --every if longer.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

fn parse_triple(text: &str, flag: &str) -> Result<[f64; 3], CliError> {
    let parts: Vec<&str> = text.split(',').collect();
    let bad = || CliError::Usage(format!("{flag} {text}: expected three numbers X,Y,Z"));
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p.trim().parse::<f64>().map_err(|_| bad())?;
        if !o.is_finite() {
            return Err(bad());
        }
    }
    Ok(out)
}

/// The step `simulate` takes, and the line that says so on stderr.
#[derive(Debug, Clone, PartialEq)]
pub struct ChosenStep {
    pub dt_us: u64,
    pub note: String,
}

/// `--dt` if given, else the vehicle's recommended step (src/stability.rs). Rows need not
/// fall on steps (those between come from each step's own RK4 stages), but a Foxglove
/// recording publishes the simulation as it is after a step: with `divide_us`, the
/// recommended step is shortened to the longest whole-µs step not above it that divides it
/// (`divide_us / k` for the smallest k that divides it; from 50 ms: 20 ms for --every 0.02,
/// 40 ms for --every 0.12, --every itself when it is shorter).
pub fn choose_step(
    dt: Option<f64>,
    vehicle: &crate::Vehicle,
    divide_us: Option<u64>,
) -> ChosenStep {
    if let Some(dt) = dt {
        let dt_us = ((dt * 1e6).round() as u64).max(1);
        return ChosenStep {
            dt_us,
            note: format!("step {} (--dt)", step_text(dt_us)),
        };
    }
    let (recommended, why) = match recommended_dt(vehicle) {
        Ok(a) => (a.dt_us, a.reasons()),
        Err(e) => (
            crate::sim::DEFAULT_DT_US,
            format!("the default: no recommendation, {e}"),
        ),
    };
    let dt_us = match divide_us {
        None => recommended,
        Some(every_us) => divide_step(recommended, every_us),
    };
    let note = if dt_us == recommended {
        format!(
            "step {} recommended for this vehicle ({why}); --dt to choose another",
            step_text(dt_us)
        )
    } else {
        format!(
            "step {}: the recommended {} ({why}) shortened to divide --every {} for --record; --dt to choose another",
            step_text(dt_us),
            step_text(recommended),
            step_text(divide_us.unwrap_or(dt_us))
        )
    };
    ChosenStep { dt_us, note }
}

/// The longest whole-µs step not above `recommended_us` that divides `every_us`.
pub fn divide_step(recommended_us: u64, every_us: u64) -> u64 {
    let mut k = every_us.div_ceil(recommended_us.max(1)).max(1);
    while !every_us.is_multiple_of(k) {
        k += 1;
    }
    every_us / k
}

/// The times (µs, sorted, each once) at which a command window or a fault starts or ends:
/// steps end there, so that each takes effect when it was given, whatever the step.
fn event_times(windows: &[CommandWindow], faults: &crate::faults::FaultPlan) -> Vec<u64> {
    let mut times: Vec<u64> = crate::commands::window_edges(windows)
        .chain(
            faults
                .faults()
                .iter()
                .flat_map(|f| [f.from_us, f.to_us])
                .filter(|t| *t != crate::faults::FOREVER_US),
        )
        .collect();
    times.sort_unstable();
    times.dedup();
    times
}

/// The flags a vehicle's run and a world's share, checked.
pub(crate) fn check_times(args: &SimulateArgs) -> Result<(), CliError> {
    if !(args.duration.is_finite() && args.duration >= 0.0) {
        return Err(CliError::Usage(format!(
            "--duration {}: must be zero or positive",
            args.duration
        )));
    }
    if let Some(dt) = args.dt {
        if !(dt.is_finite() && (1e-6..=1.0).contains(&dt)) {
            return Err(CliError::Usage(format!(
                "--dt {dt}: must be between 1e-6 and 1 s"
            )));
        }
    }
    if !(args.every.is_finite() && args.every > 0.0) {
        return Err(CliError::Usage(format!(
            "--every {}: must be positive",
            args.every
        )));
    }
    Ok(())
}

pub fn run(args: SimulateArgs) -> Result<(), CliError> {
    check_times(&args)?;
    let Some(vehicle_arg) = &args.vehicle else {
        return Err(CliError::Usage("a vehicle file or --world".into()));
    };
    let (vehicle, sea, scenario_faults) = super::load::load_placed(
        vehicle_arg,
        args.start.as_deref(),
        args.current.as_deref(),
        &args.sea,
    )?;
    let names: Vec<&str> = vehicle.actuators.iter().map(|a| a.name.as_str()).collect();
    let windows = args
        .set
        .iter()
        .map(|s| parse_set(s, &names).map_err(|e| CliError::Usage(format!("--set {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let mut wrench = Vector6::zeros();
    if let Some(f) = &args.force {
        let f = parse_triple(f, "--force")?;
        wrench[0] = f[0];
        wrench[1] = f[1];
        wrench[2] = f[2];
    }
    if let Some(m) = &args.torque {
        let m = parse_triple(m, "--torque")?;
        wrench[3] = m[0];
        wrench[4] = m[1];
        wrench[5] = m[2];
    }
    let plan = super::load::fault_plan(&args.fault, scenario_faults, &vehicle, 1, |f| {
        if f.is_sensor() {
            Some("`simulate` has no sensors: sensor faults act on the MAVLink HIL link (`run --link mavlink:…`)")
        } else if f.is_link() {
            Some("`simulate` has no link: link faults act on `run`")
        } else {
            None
        }
    })?;
    let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    let n_act = names.len();

    let every_us = ((args.every * 1e6).round() as u64).max(1);
    let step = choose_step(args.dt, &vehicle, args.record.as_ref().map(|_| every_us));
    eprintln!("simulate: {}", step.note);
    let dt_us = step.dt_us;
    let mut sim = Simulation::new(vehicle, dt_us);
    sim.set_sea(sea);
    sim.external_wrench = wrench;
    let events = event_times(&windows, &plan);
    sim.set_faults(plan);
    let end_us = (args.duration * 1e6).round() as u64;
    // Rows at the multiples of --every, exactly: at a step's end from the simulation, inside
    // a step from its RK4 stages.
    let row_us = every_us;

    let mut writer = match &args.out {
        Some(path) => {
            let file = std::fs::File::create(path).map_err(|source| CliError::Io {
                path: path.clone(),
                source,
            })?;
            Some(
                TrajectoryWriter::for_run(BufWriter::new(file), &sim).map_err(|source| {
                    CliError::Io {
                        path: path.clone(),
                        source,
                    }
                })?,
            )
        }
        None => None,
    };
    let io_err = |source| CliError::Io {
        path: args.out.clone().unwrap_or_default(),
        source,
    };
    let mut view = match &args.record {
        None => None,
        Some(path) => {
            let options = ViewOptions {
                pose_period_us: row_us,
                scene_period_us: row_us.max(ViewOptions::default().scene_period_us),
            };
            Some(FoxgloveView::open_with(
                None,
                Some(path.as_path()),
                &sim,
                options,
            )?)
        }
    };

    let mut cmds = [0.0; crate::actuators::MAX_ACTUATORS];
    let start = Instant::now();
    let start_pos = sim.state.body.position_ned;
    let mut last_pos = start_pos;
    let mut path_length = 0.0;
    let mut next_row_us = 0;
    let mut next_event = 0;
    loop {
        // Divided, not multiplied by 1e-6: the quotient is correctly rounded, so a step at
        // 30.02 s is at the `30.02` a window was given as, whatever the step.
        commands_at(&windows, n_act, sim.time_us as f64 / 1e6, &mut cmds);
        for (i, c) in cmds.iter().enumerate().take(n_act) {
            sim.set_command(i, *c);
        }
        if next_row_us == sim.time_us {
            if let Some(w) = writer.as_mut() {
                w.write_row(&sim).map_err(io_err)?;
            }
            next_row_us += row_us;
        }
        if let Some(v) = view.as_mut() {
            v.publish(&sim);
        }
        if sim.time_us >= end_us {
            break;
        }
        // The step ends at the next command or fault event, or at --duration, if sooner.
        while events.get(next_event).is_some_and(|t| *t <= sim.time_us) {
            next_event += 1;
        }
        let until = events
            .get(next_event)
            .map_or(end_us, |t| (*t).min(end_us))
            .min(sim.time_us + dt_us);
        // One step of dt_us, or one shorter one.
        sim.advance(until - sim.time_us);
        if let Some(b) = sim.blow_up() {
            // The rows up to the last finite state stay in the CSV for a look at the growth.
            if let Some(w) = writer.as_mut() {
                w.flush().map_err(io_err)?;
            }
            return Err(CliError::BlowUp(Box::new(b.clone())));
        }
        if let Some(w) = writer.as_mut() {
            while next_row_us < sim.time_us {
                // Always inside: a step shorter than dt_us is one `advance` sub-step.
                let inside = sim.state_at(next_row_us);
                debug_assert!(inside.is_some(), "row at {next_row_us} µs outside the step");
                let inside = inside.unwrap_or(sim.state);
                w.write_row_at(&sim, next_row_us, &inside.body)
                    .map_err(io_err)?;
                next_row_us += row_us;
            }
        }
        let p = sim.state.body.position_ned;
        path_length += (p - last_pos).norm();
        last_pos = p;
    }
    let elapsed = start.elapsed().as_secs_f64();
    if let Some(mut w) = writer {
        w.flush().map_err(io_err)?;
    }
    if let Some(v) = view {
        v.finish()?;
    }

    if args.out.is_none() || std::env::var_os("MARINE_SITL_SUMMARY").is_some() {
        let k = sim.kinematics();
        let e = k.euler;
        println!("vehicle      {} ({} actuators)", sim.vehicle.name, n_act);
        println!(
            "time         {:.3} s in {} steps of {} µs",
            sim.time_us as f64 * 1e-6,
            sim.steps,
            sim.dt_us
        );
        println!(
            "position     x {:.3}  y {:.3}  z {:.3} m (NED)",
            k.position_ned.x, k.position_ned.y, k.position_ned.z
        );
        println!(
            "attitude     roll {:.2}°  pitch {:.2}°  yaw {:.2}°",
            e.roll.to_degrees(),
            e.pitch.to_degrees(),
            e.yaw.to_degrees()
        );
        println!(
            "velocity     u {:.4}  v {:.4}  w {:.4} m/s   p {:.4}  q {:.4}  r {:.4} rad/s",
            k.velocity_body.x,
            k.velocity_body.y,
            k.velocity_body.z,
            k.rates_body.x,
            k.rates_body.y,
            k.rates_body.z
        );
        println!(
            "distance     {:.3} m from the start, {:.3} m along the path",
            (k.position_ned - start_pos).norm(),
            path_length
        );
        println!(
            "speed        {:.0} steps/s, {:.0}× real time",
            sim.steps as f64 / elapsed.max(1e-9),
            sim.time_us as f64 * 1e-6 / elapsed.max(1e-9)
        );
        for f in sim.faults().faults() {
            println!("fault        {f}");
        }
        if let (Some(b), Some(soc)) = (
            sim.vehicle.battery,
            sim.vehicle
                .battery
                .and_then(|b| b.state_of_charge(sim.charge_used_ah)),
        ) {
            println!(
                "battery      {:.3} Ah drawn, {:.1} % left, open-circuit {:.2} V",
                sim.charge_used_ah,
                soc * 100.0,
                b.open_circuit_voltage_after(sim.charge_used_ah)
            );
        }
        let st = sim.input_stats;
        if st.commands_clamped + st.commands_not_finite > 0 {
            println!(
                "commands     {} clamped to −1..1, {} not finite (set to 0)",
                st.commands_clamped, st.commands_not_finite
            );
        }
    }
    Ok(())
}
