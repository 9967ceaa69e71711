//! `marine-sitl launch VEHICLE`: the whole SITL in one command. The simulator's link opens
//! first (on a thread of this process); then the autopilot starts in its own working directory
//! inside the run directory, with the parameter files the interop matrix proved for the
//! vehicle; when its pre-arm checks pass, the endpoints are printed. It runs until Ctrl-C,
//! SIGTERM, SIGHUP or `--exit-after`, and then stops the autopilot by its pid (SIGTERM, SIGKILL
//! after 2 s) and the simulator, whatever the way out; `run.json` says what ran.
//!
//! With `--signing-key` (or a scenario's `[signing]`) the simulator signs its endpoints, and
//! launch gives ArduPilot the same key over its MAVLink (SETUP_SIGNING on SERIAL2), so a signed
//! run is one flag. PX4 v1.16 has no MAVLink signing: launch refuses the key for it.

use super::error::CliError;
use super::load::load_vehicle;
use super::run::{self, RunArgs};
use crate::launch::autopilot::{
    self, ardupilot_param_files, ardupilot_spec, find_ardupilot, find_px4, parse_param,
    px4_param_env, px4_spec, Ports, Remembered, Search,
};
use crate::launch::process::{shell_quote, Ended, ProcessSpec, Supervised};
use crate::launch::readiness::{Readiness, Stage};
use crate::launch::run_record::{
    default_run_dir, iso8601, sha256_hex, AutopilotRecord, Build, ProcessRecord, RunRecord,
    SimulatorRecord, VehicleRecord,
};
use crate::link::peer_socket::{PeerAddr, PeerSocket};
use clap::Args;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

/// Why a signing key and PX4 do not go together.
const PX4_UNSIGNED: &str = "signing: PX4 v1.16 has no MAVLink 2 signing (no MAV_SIGN_CFG, no SETUP_SIGNING, and its simulator link sends HIL_ACTUATOR_CONTROLS unsigned, which a signed HIL link drops): run PX4 without a key";

/// How long the autopilot has to stop after SIGTERM before SIGKILL.
const GRACE: Duration = Duration::from_secs(2);
/// Lines of the autopilot's output shown when it dies.
const TAIL: usize = 20;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AutopilotChoice {
    Ardupilot,
    Px4,
    /// The simulator alone (a script drives it over MAVLink HIL).
    None,
}

#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// The vehicle: a catalogue name (bluerov2, bluerov2_heavy, otter, asv_twin, …) or a
    /// vehicle file; a file on disk wins over the catalogue.
    #[arg(required_unless_present = "world_file")]
    pub vehicle: Option<PathBuf>,
    /// A world (worlds/*.toml, or a catalogue name) instead of one vehicle: each of its
    /// vehicles with a link gets its autopilot (its `link`: ardupilot:N, px4:N), all in one
    /// run directory with a sub-directory each, on one clock in one sea. Flags given here
    /// (--speedup, --ready-timeout, --exit-after, --gcs-out, --foxglove, …) go to every
    /// vehicle.
    #[arg(long = "world", value_name = "FILE", conflicts_with_all = ["vehicle", "instance", "start", "autopilot", "autopilot_bin", "link", "dvl", "current", "fault", "restart"])]
    pub world_file: Option<PathBuf>,
    /// `launch --world`: this vehicle's seat in the world; not a flag.
    #[arg(skip)]
    pub world: Option<LaunchSeat>,
    /// Which autopilot: `ardupilot` (the default where the vehicle file's [ardupilot] names a
    /// binary), `px4` (its [px4] airframe), or `none`.
    #[arg(long, value_enum)]
    pub autopilot: Option<AutopilotChoice>,
    /// The ArduPilot tree (with build/sitl/bin/ardusub, ardurover); default $ARDUPILOT_DIR,
    /// then what `marine-sitl setup ardupilot` remembered.
    #[arg(long, value_name = "DIR")]
    pub ardupilot: Option<PathBuf>,
    /// The PX4 build (…/build/px4_sitl_default, or the PX4 tree); default $PX4_BUILD_DIR, then
    /// what `marine-sitl setup px4` remembered.
    #[arg(long, value_name = "DIR")]
    pub px4: Option<PathBuf>,
    /// The autopilot's binary itself, instead of finding it.
    #[arg(long, value_name = "PATH")]
    pub autopilot_bin: Option<PathBuf>,
    /// One more argument for the autopilot's command line (repeat for several).
    #[arg(long = "autopilot-arg", value_name = "ARG", allow_hyphen_values = true)]
    pub autopilot_args: Vec<String>,
    /// An autopilot parameter set at boot, after the vehicle's own files (repeat).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// Instance number: every port moves with it (ArduPilot -I N: 5760 + 10·N, JSON 9002 +
    /// 10·N; PX4 -i N: 4560 + N; Foxglove 8765 + 10·N).
    #[arg(long, default_value_t = 0)]
    pub instance: u16,
    /// The run directory (default runs/YYYYmmdd-HHMMSS-VEHICLE/, in UTC).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Stop after this many seconds of wall-clock time (default: until Ctrl-C or SIGTERM).
    #[arg(long, value_name = "S")]
    pub exit_after: Option<f64>,
    /// Give up (exit non-zero) if the vehicle is not ready after this many seconds.
    #[arg(long, value_name = "S")]
    pub ready_timeout: Option<f64>,
    /// Start the autopilot again when it exits, instead of stopping everything.
    #[arg(long)]
    pub restart: bool,
    /// Real time × X: ArduPilot's --speedup, the simulator's pace with PX4.
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    pub speedup: f64,
    /// ArduSub navigates on the vehicle file's DVL and acoustic positioning instead of GPS
    /// (the side channel to its SERIAL1, and params/ardupilot/sub-dvl-ugps.parm); PX4 fuses
    /// the DVL's ODOMETRY (params/px4/uuv-dvl.env).
    #[arg(long)]
    pub dvl: bool,
    /// Also send the autopilot's MAVLink to a ground station listening on UDP HOST:PORT
    /// (QGroundControl listens on 127.0.0.1:14550, the default). PX4 always does.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = "127.0.0.1:14550")]
    pub gcs_out: Option<String>,
    /// `--autopilot none`: the simulator's link (default mavlink:udpin:127.0.0.1:14560 + N,
    /// where tools/drive.py sends).
    #[arg(long, value_name = "LINK")]
    pub link: Option<String>,
    /// Start the vehicle at N,E,D metres from home, heading YAW_DEG, at rest.
    #[arg(long, value_name = "N,E,D[,YAW_DEG]", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// A constant current instead of the file's: SPEED (m/s), flowing toward DIR_DEG.
    #[arg(long, value_name = "SPEED,DIR_DEG")]
    pub current: Option<String>,
    #[command(flatten)]
    pub sea: super::load::SeaArgs,
    /// A fault on the timeline (as `run --fault`); repeat for several.
    #[arg(long, value_name = "TARGET:KIND[=VALUE]@FROM[:TO]")]
    pub fault: Vec<String>,
    /// Serve the run live to Foxglove on HOST:PORT (default 127.0.0.1:8765 + 10·instance).
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, value_parser = super::load::parse_listen)]
    pub foxglove: Option<Option<SocketAddr>>,
    /// Record the Foxglove channels to an MCAP file (default run.mcap in the run directory).
    #[arg(long, value_name = "FILE.mcap", num_args = 0..=1)]
    pub record: Option<Option<PathBuf>>,
    /// The simulator's truth as a vehicle of its own on ground stations (as `run --gcs`).
    #[arg(long, value_name = "ADDR")]
    pub gcs: Vec<String>,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Exact sensor readings, no noise or bias.
    #[arg(long)]
    pub no_noise: bool,
    /// Sign the simulator's MAVLink with this key (as `run --signing-key`) and set the same key
    /// up on ArduPilot (SETUP_SIGNING), which then takes only signed frames on its ports but
    /// SERIAL0.
    #[arg(long, value_name = "FILE", conflicts_with = "signing_passphrase_file")]
    pub signing_key: Option<PathBuf>,
    /// As --signing-key, the key made from the passphrase in FILE (SHA-256, as MAVProxy).
    #[arg(long, value_name = "FILE")]
    pub signing_passphrase_file: Option<PathBuf>,
    /// No progress or status line (the endpoints are still printed on stdout).
    #[arg(long)]
    pub quiet: bool,
}

/// The autopilot, ready to start.
struct AutopilotPlan {
    /// `ardusub`, `ardurover`, `px4`.
    name: String,
    /// `ArduSub (vectored_6dof)`, `PX4 airframe 1070`.
    label: String,
    spec: ProcessSpec,
    log: PathBuf,
    /// Where its readiness is read, and how that is worded.
    monitor: PeerAddr,
    monitor_text: String,
    /// Dropped once it is ready: the port belongs to the user's tools after that (PX4's
    /// onboard port is MAVSDK's).
    release_monitor: bool,
}

/// Which signal stopped us (0: none yet).
#[derive(Clone)]
pub(crate) struct Signals(Arc<AtomicUsize>);

impl Signals {
    pub(crate) fn register() -> Result<Signals, CliError> {
        let flag = Arc::new(AtomicUsize::new(0));
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            signal_hook::flag::register_usize(sig, flag.clone(), sig as usize).map_err(
                |source| CliError::Io {
                    path: PathBuf::from("signal handler"),
                    source,
                },
            )?;
        }
        Ok(Signals(flag))
    }

    pub(crate) fn received(&self) -> Option<&'static str> {
        match self.0.load(Ordering::Relaxed) as i32 {
            0 => None,
            signal_hook::consts::SIGINT => Some("SIGINT"),
            signal_hook::consts::SIGTERM => Some("SIGTERM"),
            _ => Some("SIGHUP"),
        }
    }
}

pub fn run(args: LaunchArgs) -> Result<(), CliError> {
    // First, so that no way out leaves an autopilot behind.
    let signals = Signals::register()?;
    launch_with(args, signals)
}

/// One vehicle's launch, under signals already registered (a world's vehicles share them).
pub(crate) fn launch_with(args: LaunchArgs, signals: Signals) -> Result<(), CliError> {
    if !(args.speedup.is_finite() && args.speedup > 0.0) {
        return Err(CliError::Usage(format!(
            "--speedup {}: must be positive",
            args.speedup
        )));
    }
    let vehicle_arg = args.vehicle.clone().unwrap_or_default();
    let vehicle_path = crate::catalogue::vehicle(&vehicle_arg);
    let mut vehicle = load_vehicle(&vehicle_arg)?;
    if let Some(w) = &args.world {
        // Every autopilot of a world is told the same home.
        vehicle.home = w.seat.home;
    }
    let vehicle_text = crate::catalogue::read(&vehicle_path).map_err(|source| CliError::Io {
        path: vehicle_path.clone(),
        source,
    })?;
    let choice = args
        .autopilot
        .unwrap_or(if vehicle.autopilots.ardupilot.is_some() {
            AutopilotChoice::Ardupilot
        } else if vehicle.autopilots.px4.is_some() {
            AutopilotChoice::Px4
        } else {
            AutopilotChoice::None
        });
    let overrides = args
        .params
        .iter()
        .map(|p| parse_param(p))
        .collect::<Result<Vec<_>, _>>()
        .map_err(CliError::Usage)?;
    let ports = Ports {
        instance: args.instance,
    };
    let remembered = Remembered::load(&autopilot::remembered_file()).map_err(CliError::Usage)?;
    let stem = vehicle_path
        .file_stem()
        .map_or("vehicle".into(), |s| s.to_string_lossy().into_owned());

    // Everything that can be refused is refused before the run directory exists.
    let found = match choice {
        AutopilotChoice::Ardupilot => {
            let setup = vehicle.autopilots.ardupilot.as_ref().ok_or_else(|| {
                CliError::Usage(format!(
                    "{}: its [ardupilot] section names no binary (binary = \"ardusub\" or \"ardurover\"), so launch does not know how to start ArduPilot for it",
                    vehicle_path.display()
                ))
            })?;
            let search = Search {
                binary: args.autopilot_bin.clone(),
                flag: args.ardupilot.clone(),
                env: std::env::var_os("ARDUPILOT_DIR").map(PathBuf::from),
                remembered: remembered.ardupilot.clone(),
            };
            Found::ArduPilot(
                setup.clone(),
                find_ardupilot(setup.binary, &search).map_err(CliError::Launch)?,
            )
        }
        AutopilotChoice::Px4 => {
            let setup = vehicle.autopilots.px4.as_ref().ok_or_else(|| {
                CliError::Usage(format!(
                    "{}: its [px4] section names no airframe, so launch does not know how to start PX4 for it",
                    vehicle_path.display()
                ))
            })?;
            let search = Search {
                binary: args.autopilot_bin.clone(),
                flag: args.px4.clone(),
                env: std::env::var_os("PX4_BUILD_DIR").map(PathBuf::from),
                remembered: remembered.px4.clone(),
            };
            Found::Px4(setup.clone(), find_px4(&search).map_err(CliError::Launch)?)
        }
        AutopilotChoice::None => Found::None,
    };
    if args.dvl {
        if vehicle.sensors.dvl.is_none() {
            return Err(CliError::Usage(format!(
                "--dvl: {} has no [sensors.dvl]",
                vehicle_path.display()
            )));
        }
        if matches!(found, Found::None) {
            return Err(CliError::Usage(
                "--dvl needs an autopilot to navigate".into(),
            ));
        }
    }
    if matches!(found, Found::Px4(..))
        && (args.signing_key.is_some() || args.signing_passphrase_file.is_some())
    {
        return Err(CliError::Usage(PX4_UNSIGNED.into()));
    }
    if let (Found::Px4(..), Some(addr)) = (&found, &args.gcs_out) {
        if addr != "127.0.0.1:14550" {
            return Err(CliError::Usage(format!(
                "--gcs-out {addr}: PX4 sends its ground-station link to UDP 14550 by itself, and only there"
            )));
        }
    }

    let started_at = SystemTime::now();
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| default_run_dir(&stem, started_at));
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CliError::Io { path, source }
    };
    std::fs::create_dir_all(&run_dir).map_err(io(&run_dir))?;
    let run_dir = run_dir.canonicalize().map_err(io(&run_dir))?;

    let mut ports_record = BTreeMap::new();
    let mut files = BTreeMap::new();
    let mut endpoints: Vec<(String, String)> = Vec::new();
    let mut sim_args: Vec<String> = vec![
        "run".into(),
        vehicle_path.display().to_string(),
        "--instance".into(),
        args.instance.to_string(),
        "--log".into(),
        run_dir.join("truth.csv").display().to_string(),
        "--tlog".into(),
        run_dir.join("mavlink.tlog").display().to_string(),
        "--seed".into(),
        args.seed.to_string(),
    ];
    files.insert("truth".into(), "truth.csv".into());
    files.insert("telemetry log".into(), "mavlink.tlog".into());
    files.insert("simulator events".into(), "simulator.log".into());

    let plan = match &found {
        Found::ArduPilot(setup, build) => {
            let dir = run_dir.join("ardupilot");
            std::fs::create_dir_all(&dir).map_err(io(&dir))?;
            let mut extra = Vec::new();
            let mut own = Vec::new();
            let mut serial: Vec<(u8, String)> = vec![(2, "tcp:3".into())];
            if args.dvl {
                extra.push(crate::catalogue::path("params/ardupilot/sub-dvl-ugps.parm"));
                sim_args.push("--ardupilot-mavlink".into());
                sim_args.push(format!("tcp:127.0.0.1:{}", ports.ardupilot_serial(2)));
                endpoints.push((
                    "side channel".into(),
                    format!(
                        "SERIAL1 tcp:127.0.0.1:{}: the DVL and acoustic fixes",
                        ports.ardupilot_serial(2)
                    ),
                ));
            }
            if let Some(addr) = &args.gcs_out {
                // SERIAL5 is unused in SITL (its protocol is None by default).
                serial.push((5, format!("udpclient:{addr}")));
                own.push("SERIAL5_PROTOCOL 2".to_string());
                endpoints.push((
                    "udp out".into(),
                    format!("{addr}  (ArduPilot's SERIAL5 sends there: QGroundControl listens on 14550)"),
                ));
                ports_record.insert("gcs_out".into(), format!("udp {addr}"));
            }
            let param_files = ardupilot_param_files(setup, build, &extra, &own, &overrides)
                .map_err(CliError::Launch)?;
            let params_dir = run_dir.join("params");
            std::fs::create_dir_all(&params_dir).map_err(io(&params_dir))?;
            let mut defaults = Vec::new();
            for f in &param_files {
                let path = params_dir.join(&f.name);
                std::fs::write(&path, &f.text).map_err(io(&path))?;
                defaults.push(path);
            }
            let spec = ardupilot_spec(
                build,
                ports,
                &vehicle.home,
                args.speedup,
                &defaults,
                &serial,
                &args.autopilot_args,
                &dir,
            );
            let gcs_port = ports.ardupilot_serial(0);
            endpoints.insert(
                0,
                (
                    "ground station".into(),
                    format!(
                        "tcp:127.0.0.1:{gcs_port}  (QGroundControl: a TCP link to 127.0.0.1:{gcs_port}; mavproxy.py --master tcp:127.0.0.1:{gcs_port})"
                    ),
                ),
            );
            ports_record.insert("ground_station".into(), format!("tcp 127.0.0.1:{gcs_port}"));
            ports_record.insert(
                "json".into(),
                format!("udp 127.0.0.1:{}", ports.ardupilot_json()),
            );
            let monitor_port = ports.ardupilot_serial(3);
            ports_record.insert(
                "launch_monitor".into(),
                format!("tcp 127.0.0.1:{monitor_port} (SERIAL2)"),
            );
            files.insert("params".into(), "params/".into());
            files.insert(
                "autopilot".into(),
                "ardupilot/ (eeprom.bin, logs/*.BIN, output.log)".into(),
            );
            let frame = if setup.frame.is_empty() {
                String::new()
            } else {
                format!(" ({})", setup.frame)
            };
            Some((
                AutopilotPlan {
                    name: setup.binary.as_str().to_string(),
                    label: format!("{}{frame}", setup.binary.label()),
                    log: dir.join("output.log"),
                    spec,
                    monitor: PeerAddr::Tcp(format!("127.0.0.1:{monitor_port}")),
                    monitor_text: format!("its SERIAL2, tcp 127.0.0.1:{monitor_port}"),
                    release_monitor: false,
                },
                AutopilotRecord {
                    name: setup.binary.label().to_string(),
                    frame: setup.frame.clone(),
                    binary: build.binary.display().to_string(),
                    parameter_files: param_files
                        .iter()
                        .map(|f| (format!("params/{}", f.name), f.source.clone()))
                        .collect(),
                },
            ))
        }
        Found::Px4(setup, build) => {
            let dir = run_dir.join("px4");
            std::fs::create_dir_all(&dir).map_err(io(&dir))?;
            let extra = if args.dvl {
                vec![crate::catalogue::path("params/px4/uuv-dvl.env")]
            } else {
                Vec::new()
            };
            let env = px4_param_env(setup, &extra, &overrides).map_err(CliError::Launch)?;
            let spec = px4_spec(
                build,
                ports,
                setup.airframe,
                &vehicle.home,
                &env,
                &args.autopilot_args,
                &dir,
            );
            sim_args.extend([
                "--link".into(),
                format!("mavlink:tcpin:127.0.0.1:{}", ports.px4_simulator()),
                // Real time × X: in lockstep PX4 runs as fast as we answer, and a ground
                // station paced by the wall clock would look lost to it.
                "--speedup".into(),
                args.speedup.to_string(),
            ]);
            endpoints.insert(
                0,
                (
                    "ground station".into(),
                    format!(
                        "PX4 sends to UDP 127.0.0.1:14550, where QGroundControl listens; mavproxy.py --master udpout:127.0.0.1:{}",
                        ports.px4_gcs()
                    ),
                ),
            );
            endpoints.push((
                "MAVSDK".into(),
                format!(
                    "udpin://0.0.0.0:{} (PX4's onboard link)",
                    ports.px4_onboard_remote()
                ),
            ));
            ports_record.insert(
                "simulator".into(),
                format!("tcp 127.0.0.1:{}", ports.px4_simulator()),
            );
            ports_record.insert(
                "ground_station".into(),
                format!("udp 127.0.0.1:{} → 14550", ports.px4_gcs()),
            );
            files.insert(
                "autopilot".into(),
                "px4/ (parameters, log/**/*.ulg, output.log)".into(),
            );
            let monitor_port = ports.px4_onboard_remote();
            Some((
                AutopilotPlan {
                    name: "px4".into(),
                    label: format!("PX4 airframe {}", setup.airframe),
                    log: dir.join("output.log"),
                    spec,
                    monitor: PeerAddr::UdpIn(format!("127.0.0.1:{monitor_port}")),
                    monitor_text: format!("its onboard link, udp 127.0.0.1:{monitor_port}"),
                    release_monitor: true,
                },
                AutopilotRecord {
                    name: "PX4".into(),
                    frame: format!("airframe {}", setup.airframe),
                    binary: build.binary.display().to_string(),
                    parameter_files: setup
                        .params
                        .iter()
                        .chain(&extra)
                        .map(|p| (p.display().to_string(), "environment".to_string()))
                        .collect(),
                },
            ))
        }
        Found::None => {
            let link = args
                .link
                .clone()
                .unwrap_or_else(|| format!("mavlink:udpin:127.0.0.1:{}", 14560 + args.instance));
            sim_args.extend([
                "--link".into(),
                link,
                "--speedup".into(),
                args.speedup.to_string(),
            ]);
            None
        }
    };
    if args.link.is_some() && plan.is_some() {
        return Err(CliError::Usage(
            "--link goes with --autopilot none (the autopilot decides the link)".into(),
        ));
    }
    if let Some(s) = &args.start {
        sim_args.push(format!("--start={s}"));
    }
    if let Some(c) = &args.current {
        sim_args.push(format!("--current={c}"));
    }
    if let Some(s) = &args.sea.scenario {
        sim_args.extend(["--scenario".into(), s.display().to_string()]);
    }
    if let Some(w) = &args.sea.waves {
        sim_args.extend(["--waves".into(), w.clone()]);
    }
    if let Some(w) = &args.sea.wind {
        sim_args.push(format!("--wind={w}"));
    }
    for f in &args.fault {
        sim_args.extend(["--fault".into(), f.clone()]);
    }
    if let Some(addr) = &args.foxglove {
        sim_args.push(match addr {
            Some(a) => format!("--foxglove={a}"),
            None => "--foxglove".into(),
        });
    }
    if let Some(file) = &args.record {
        let path = file.clone().unwrap_or_else(|| run_dir.join("run.mcap"));
        files.insert("recording".into(), path.display().to_string());
        sim_args.extend(["--record".into(), path.display().to_string()]);
    }
    for g in &args.gcs {
        sim_args.extend(["--gcs".into(), g.clone()]);
    }
    if args.no_noise {
        sim_args.push("--no-noise".into());
    }
    if let Some(k) = &args.signing_key {
        sim_args.extend(["--signing-key".into(), k.display().to_string()]);
    }
    if let Some(p) = &args.signing_passphrase_file {
        sim_args.extend(["--signing-passphrase-file".into(), p.display().to_string()]);
    }
    if args.quiet {
        sim_args.push("--quiet".into());
    }
    if let Some(w) = &args.world {
        sim_args.push(format!("--gcs-sysid={}", w.system_id));
    }

    // The simulator: its link is open before the autopilot starts.
    let sim_line = format!(
        "marine-sitl {}",
        sim_args
            .iter()
            .map(|a| shell_quote(a))
            .collect::<Vec<_>>()
            .join(" ")
    );
    let mut parsed = RunArgs::parse_line(&sim_args)
        .map_err(|e| CliError::Launch(format!("the simulator's options: {e}")))?;
    parsed.world = args.world.as_ref().map(|w| w.seat.clone());
    let mut server = run::open(&parsed)?;
    // The key every endpoint has unless the scenario gives it its own: the autopilot's.
    let signing = server.signing().default.clone();
    if signing.is_some() && matches!(found, Found::Px4(..)) {
        return Err(CliError::Usage(PX4_UNSIGNED.into()));
    }
    let listening = server.describe();
    ports_record.insert("simulator_link".into(), listening.clone());
    endpoints.extend(server.endpoints());
    endpoints.push(("run directory".into(), run_dir.display().to_string()));
    let shown = Arc::new(AtomicBool::new(plan.is_none()));
    let events = std::fs::File::create(run_dir.join("simulator.log")).ok();
    server.share_terminal(shown.clone(), events);

    let (plan, autopilot_record) = match plan {
        Some((p, r)) => (Some(p), Some(r)),
        None => (None, None),
    };
    let mut seeds = BTreeMap::new();
    seeds.insert("sensor_noise".to_string(), args.seed);
    let mut record = RunRecord {
        marine_sitl: Build::this(),
        vehicle: VehicleRecord {
            name: vehicle.name.clone(),
            file: vehicle_path.display().to_string(),
            sha256: sha256_hex(&vehicle_text),
        },
        autopilot: autopilot_record,
        simulator: SimulatorRecord {
            command_line: sim_line,
            listening,
        },
        processes: Vec::new(),
        seeds,
        ports: ports_record,
        files,
        signing: signing.as_ref().map(|(_, source)| match &plan {
            Some(p) => format!(
                "{source}; set up on {} over {} (SETUP_SIGNING)",
                p.name, p.monitor_text
            ),
            None => source.clone(),
        }),
        started: iso8601(started_at),
        ready: None,
        ended: None,
        exit_reason: None,
        cpu_s: BTreeMap::new(),
    };
    let write_record = |r: &RunRecord| {
        if let Err(e) = r.write(&run_dir) {
            eprintln!(
                "marine-sitl launch: {}: {e}",
                run_dir.join("run.json").display()
            );
        }
    };
    write_record(&record);

    let stop = Arc::new(AtomicBool::new(false));
    let sim_stop = stop.clone();
    let sim = std::thread::Builder::new()
        .name("simulator".into())
        .spawn(move || server.serve(&sim_stop))
        .map_err(|source| CliError::Io {
            path: PathBuf::from("simulator thread"),
            source,
        })?;

    let title = match &plan {
        Some(p) => format!("{} on {}", vehicle.name, p.label),
        None => format!("{} with no autopilot", vehicle.name),
    };
    let title = match &args.world {
        Some(w) => format!("{}: {title}", w.seat.name),
        None => title,
    };
    let mut progress = Progress::new(args.quiet);
    progress.line(&format!(
        "marine-sitl launch: {title}, instance {}, in {}",
        args.instance,
        run_dir.display()
    ));
    let supervisor = Supervisor {
        args: &args,
        signing: signing.map(|(key, _)| key),
        plan,
        endpoints,
        shown,
        title,
    };
    let outcome = supervisor.supervise(&signals, &sim, &mut record, &mut progress, &write_record);

    // Whatever the way out: the simulator stops after the autopilot it serves.
    stop.store(true, Ordering::Relaxed);
    let sim_result = join_within(sim, Duration::from_secs(5));
    record.ended = Some(iso8601(SystemTime::now()));
    let (reason, result) = match (outcome, sim_result) {
        (Outcome::Stopped(reason), Ok(())) => (reason, Ok(())),
        (Outcome::Stopped(_), Err(e)) | (Outcome::SimulatorFailed(e), _) => {
            (format!("the simulator failed: {e}"), Err(e))
        }
        (Outcome::Failed(text), _) => (text.clone(), Err(CliError::Launch(text))),
    };
    record.exit_reason = Some(reason.clone());
    record.cpu_s.insert(
        "simulator".into(),
        crate::launch::run_record::cpu_seconds(false),
    );
    if !record.processes.is_empty() {
        record.cpu_s.insert(
            "autopilot".into(),
            crate::launch::run_record::cpu_seconds(true),
        );
    }
    write_record(&record);
    progress.line(&format!(
        "marine-sitl launch: stopped ({reason}); the run is in {}",
        run_dir.display()
    ));
    result
}

enum Found {
    ArduPilot(crate::vehicle::ArduPilotSetup, autopilot::ArduPilotBuild),
    Px4(crate::vehicle::Px4Setup, autopilot::Px4Build),
    None,
}

/// How the supervising loop ended.
enum Outcome {
    /// Asked to (a signal, `--exit-after`).
    Stopped(String),
    /// The autopilot died (and was not to be restarted), or never got ready in time.
    Failed(String),
    SimulatorFailed(CliError),
}

struct Supervisor<'a> {
    args: &'a LaunchArgs,
    /// The key to set up on the autopilot each time it starts.
    signing: Option<crate::link::signing::SigningKey>,
    plan: Option<AutopilotPlan>,
    endpoints: Vec<(String, String)>,
    /// The simulator's status line is drawn once this is set.
    shown: Arc<AtomicBool>,
    title: String,
}

impl Supervisor<'_> {
    /// Starts the autopilot, waits for it to be ready, says where to connect, and watches
    /// everything until it is time to stop. The autopilot is stopped before this returns.
    fn supervise(
        self,
        signals: &Signals,
        sim: &std::thread::JoinHandle<Result<(), CliError>>,
        record: &mut RunRecord,
        progress: &mut Progress,
        write_record: &dyn Fn(&RunRecord),
    ) -> Outcome {
        let started = Instant::now();
        let exit_after = self.args.exit_after.map(Duration::from_secs_f64);
        let ready_timeout = self.args.ready_timeout.map(Duration::from_secs_f64);
        let mut child: Option<Supervised> = None;
        let mut watch: Option<Watch> = None;
        let mut ready = self.plan.is_none();
        if ready {
            self.announce(started, record, progress, write_record);
        }
        let outcome = loop {
            if let Some(sig) = signals.received() {
                break Outcome::Stopped(sig.to_string());
            }
            if let Some(w) = self
                .args
                .world
                .as_ref()
                .filter(|w| w.stop.load(Ordering::Relaxed))
            {
                break Outcome::Stopped(w.why_stopped());
            }
            if exit_after.is_some_and(|d| started.elapsed() >= d) {
                break Outcome::Stopped(format!(
                    "--exit-after {}",
                    self.args.exit_after.unwrap_or_default()
                ));
            }
            if sim.is_finished() {
                // It only returns by itself on an error (the stop flag is not set yet).
                break Outcome::SimulatorFailed(CliError::Launch(
                    "the simulator stopped serving".into(),
                ));
            }
            if let Some(plan) = &self.plan {
                if child.is_none() {
                    match Supervised::spawn(&plan.spec, &plan.log) {
                        Ok(c) => {
                            record
                                .processes
                                .push(process_record(&plan.name, &plan.spec, c.pid()));
                            write_record(record);
                            child = Some(c);
                            watch = Watch::open(plan, self.signing.clone(), progress);
                            ready = false;
                            self.shown.store(false, Ordering::Relaxed);
                        }
                        Err(e) => break Outcome::Failed(e.to_string()),
                    }
                }
                let c = child.as_mut().expect("started above");
                if let Some(status) = c.exited() {
                    let text = died(&plan.name, c, status);
                    if let Some(p) = record.processes.last_mut() {
                        p.ended = Some(iso8601(SystemTime::now()));
                        p.exit = Some(status.to_string());
                    }
                    write_record(record);
                    if self.args.restart {
                        progress.line(&format!(
                            "{text}\nmarine-sitl launch: --restart: starting {} again",
                            plan.name
                        ));
                        child = None;
                        std::thread::sleep(Duration::from_millis(500));
                        continue;
                    }
                    break Outcome::Failed(text);
                }
                if !ready {
                    let stage = match watch.as_mut() {
                        Some(w) => w.poll(&plan.log),
                        // Nothing to read readiness from (the port was taken): do not wait.
                        None => Stage::Ready,
                    };
                    if stage == Stage::Ready {
                        ready = true;
                        if plan.release_monitor {
                            watch = None;
                        }
                        self.announce(started, record, progress, write_record);
                    } else {
                        if ready_timeout.is_some_and(|d| started.elapsed() >= d) {
                            break Outcome::Failed(format!(
                                "{} was not ready after {:.0} s ({})",
                                plan.name,
                                started.elapsed().as_secs_f64(),
                                waiting_for(&stage, &plan.monitor_text)
                            ));
                        }
                        progress.waiting(
                            &format!(
                                "{}: {}",
                                self.title,
                                waiting_for(&stage, &plan.monitor_text)
                            ),
                            c.uptime(),
                        );
                    }
                } else if let Some(w) = watch.as_mut() {
                    // Still read, so that its STATUSTEXTs reach the run's log.
                    w.poll(&plan.log);
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        if let (Some(plan), Some(c)) = (&self.plan, child.as_mut()) {
            let ended = c.stop(GRACE);
            if let Some(p) = record.processes.last_mut() {
                if p.ended.is_none() {
                    p.ended = Some(iso8601(SystemTime::now()));
                    p.exit = Some(ended.to_string());
                }
            }
            if !matches!(ended, Ended::Exited(_)) {
                progress.line(&format!(
                    "marine-sitl launch: {} (pid {}) {ended}",
                    plan.name,
                    c.pid()
                ));
            }
        }
        outcome
    }

    /// The endpoints, on stdout, once the vehicle is ready; then the simulator's status line.
    fn announce(
        &self,
        started: Instant,
        record: &mut RunRecord,
        progress: &mut Progress,
        write_record: &dyn Fn(&RunRecord),
    ) {
        progress.clear();
        let mut out = String::new();
        out.push_str(&format!(
            "ready after {:.1} s: {}\n",
            started.elapsed().as_secs_f64(),
            self.title
        ));
        let width = self
            .endpoints
            .iter()
            .map(|(k, _)| k.len())
            .max()
            .unwrap_or(0);
        for (what, where_) in &self.endpoints {
            out.push_str(&format!("  {what:<width$}  {where_}\n"));
        }
        out.push_str("Ctrl-C stops everything.\n");
        let mut stdout = std::io::stdout().lock();
        let _ = stdout.write_all(out.as_bytes());
        let _ = stdout.flush();
        if record.ready.is_none() {
            record.ready = Some(iso8601(SystemTime::now()));
            write_record(record);
        }
        self.shown.store(true, Ordering::Relaxed);
    }
}

/// The autopilot's MAVLink, read for its readiness (and its STATUSTEXTs, kept in the run).
struct Watch {
    socket: PeerSocket,
    readiness: Readiness,
    incoming: Vec<u8>,
    outgoing: Vec<u8>,
    clock: Instant,
}

impl Watch {
    fn open(
        plan: &AutopilotPlan,
        signing: Option<crate::link::signing::SigningKey>,
        progress: &mut Progress,
    ) -> Option<Watch> {
        let readiness = match signing {
            Some(key) => Readiness::new().with_signing(key),
            None => Readiness::new(),
        };
        match PeerSocket::open(&plan.monitor) {
            Ok(socket) => Some(Watch {
                readiness,
                socket: {
                    // launch's own socket, when it binds one (PX4's onboard link).
                    if let Some((kind, addr)) = socket.local_socket() {
                        progress.line(&format!(
                            "listening: {kind} {addr} (launch: {}'s MAVLink, read for its readiness)",
                            plan.name
                        ));
                    }
                    socket
                },
                incoming: Vec::with_capacity(4096),
                outgoing: Vec::with_capacity(512),
                clock: Instant::now(),
            }),
            Err(e) => {
                eprintln!(
                    "marine-sitl launch: cannot read {}'s readiness from {} ({e}): not waiting for its pre-arm checks",
                    plan.name, plan.monitor_text
                );
                None
            }
        }
    }

    fn poll(&mut self, log: &Path) -> Stage {
        self.outgoing.clear();
        self.readiness
            .requests(self.clock.elapsed().as_secs_f64(), &mut self.outgoing);
        self.incoming.clear();
        self.socket.exchange(&self.outgoing, &mut self.incoming);
        if !self.incoming.is_empty() {
            self.readiness.receive(&self.incoming);
        }
        let texts = self.readiness.take_texts();
        if !texts.is_empty() {
            let path = log.with_file_name("statustext.log");
            if let Ok(mut f) = std::fs::File::options()
                .create(true)
                .append(true)
                .open(path)
            {
                for t in texts {
                    let _ = writeln!(f, "{t}");
                }
            }
        }
        self.readiness.stage()
    }
}

fn waiting_for(stage: &Stage, monitor: &str) -> String {
    match stage {
        Stage::Booting => format!("booting; waiting for its heartbeat on {monitor}"),
        Stage::PreArm(None) => "waiting for its pre-arm checks".to_string(),
        Stage::PreArm(Some(reason)) => format!("waiting for its pre-arm checks ({reason})"),
        Stage::Ready => "ready".to_string(),
    }
}

fn died(name: &str, c: &Supervised, status: std::process::ExitStatus) -> String {
    let mut text = format!(
        "{name} (pid {}) exited after {:.1} s: {status}. Its last lines:",
        c.pid(),
        c.uptime().as_secs_f64()
    );
    for l in c.tail(TAIL) {
        text.push_str("\n  | ");
        text.push_str(&l);
    }
    text
}

fn process_record(name: &str, spec: &ProcessSpec, pid: u32) -> ProcessRecord {
    ProcessRecord {
        name: name.to_string(),
        command_line: spec.command_line(),
        program: spec.program.display().to_string(),
        args: spec.args.clone(),
        env: spec.env.iter().cloned().collect(),
        cwd: spec.cwd.display().to_string(),
        pid,
        started: iso8601(SystemTime::now()),
        ended: None,
        exit: None,
    }
}

/// Waits for the simulator's thread to finish what it writes (logs, recordings), at most
/// `limit`.
fn join_within(
    handle: std::thread::JoinHandle<Result<(), CliError>>,
    limit: Duration,
) -> Result<(), CliError> {
    let deadline = Instant::now() + limit;
    while !handle.is_finished() {
        if Instant::now() > deadline {
            return Err(CliError::Launch(
                "the simulator did not stop within 5 s".into(),
            ));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    handle
        .join()
        .unwrap_or_else(|_| Err(CliError::Launch("the simulator's thread panicked".into())))
}

/// The launcher's own line on stderr: a spinner while it waits (on a terminal), plain lines
/// otherwise.
struct Progress {
    quiet: bool,
    tty: bool,
    frame: usize,
    last_text: String,
    last_draw: Instant,
}

impl Progress {
    fn new(quiet: bool) -> Progress {
        Progress {
            quiet,
            tty: std::io::stderr().is_terminal(),
            frame: 0,
            last_text: String::new(),
            last_draw: Instant::now() - Duration::from_secs(1),
        }
    }

    /// A message on a line of its own.
    fn line(&mut self, text: &str) {
        if self.quiet {
            return;
        }
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[K");
        }
        let _ = writeln!(err, "{text}");
    }

    /// What it waits for, and for how long (redrawn on a terminal; told once a change
    /// otherwise).
    fn waiting(&mut self, text: &str, elapsed: Duration) {
        if self.quiet {
            return;
        }
        if !self.tty {
            if text != self.last_text {
                self.last_text = text.to_string();
                let _ = writeln!(std::io::stderr().lock(), "{text}");
            }
            return;
        }
        if self.last_draw.elapsed() < Duration::from_millis(100) {
            return;
        }
        self.last_draw = Instant::now();
        const SPIN: [char; 4] = ['|', '/', '-', '\\'];
        self.frame = (self.frame + 1) % SPIN.len();
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r\x1b[K{} {text}  {:.0} s",
            SPIN[self.frame],
            elapsed.as_secs_f64()
        );
        let _ = err.flush();
    }

    fn clear(&mut self) {
        if self.tty && !self.quiet {
            let _ = write!(std::io::stderr().lock(), "\r\x1b[K");
        }
    }
}

/// One vehicle's seat in a launched world: its place, its ground-station system id, and the
/// world's stop (one vehicle's autopilot that dies stops them all).
#[derive(Debug, Clone)]
pub struct LaunchSeat {
    pub seat: crate::world::shared::Seat,
    pub system_id: u8,
    pub stop: Arc<AtomicBool>,
    /// Why the world stopped, once it has.
    pub reason: Arc<std::sync::Mutex<String>>,
}

impl LaunchSeat {
    pub fn why_stopped(&self) -> String {
        let r = self.reason.lock().map(|r| r.clone()).unwrap_or_default();
        if r.is_empty() {
            "the world stopped".into()
        } else {
            format!("the world stopped: {r}")
        }
    }
}
