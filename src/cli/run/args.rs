//! `marine-sitl run`'s options.

use clap::Args;
use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The vehicle file (TOML), or a catalogue name.
    #[arg(required_unless_present = "world_file")]
    pub vehicle: Option<PathBuf>,
    /// A world (worlds/*.toml, or a catalogue name) instead of one vehicle: every vehicle of
    /// it served on its own link (its `link`: ArduPilot instance N, PX4 instance N, a MAVLink
    /// address), on one clock in one sea; open-loop ones follow the clock. Flags given here
    /// (--speedup, --gcs, --no-noise, …) go to every vehicle; each gets its own instance's
    /// ports and ground-station system id 250 + its index.
    #[arg(long = "world", value_name = "FILE", conflicts_with_all = ["vehicle", "start", "port", "log", "tlog"])]
    pub world_file: Option<PathBuf>,
    /// With --world: a directory for each vehicle's truth log (NAME.csv), telemetry log
    /// (NAME.tlog) and the world's contacts (contacts.csv).
    #[arg(long, value_name = "DIR", requires = "world_file")]
    pub out: Option<PathBuf>,
    /// The autopilot link: `ardupilot` (JSON SITL backend on UDP 9002), or MAVLink HIL:
    /// `mavlink:tcpin:HOST:PORT` (PX4 SITL connects to 4560), `mavlink:udpin:HOST:PORT`,
    /// `mavlink:udpout:HOST:PORT`, `mavlink:serial:DEVICE:BAUD` (HITL).
    #[arg(long, default_value = "ardupilot")]
    pub link: String,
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
    pub sea: crate::cli::load::SeaArgs,
    /// ArduPilot link: also connect to one of the same ArduPilot's MAVLink ports and send it
    /// what the vehicle file's DVL and acoustic positioning measure (VISION_POSITION_DELTA,
    /// DISTANCE_SENSOR, GPS_INPUT): `tcp:HOST:PORT` (SITL's SERIAL1 is tcp:127.0.0.1:5762),
    /// `udpin:HOST:PORT` (ArduPilot `--serial1 udpclient:HOST:PORT`) or `udpout:HOST:PORT`.
    #[arg(long, value_name = "ADDR")]
    pub ardupilot_mavlink: Option<String>,
    /// UDP port to bind (default 9002 + 10·instance).
    #[arg(long)]
    pub port: Option<u16>,
    /// Instance number, as ArduPilot's -I N: port 9002 + 10·N.
    #[arg(long, default_value_t = 0)]
    pub instance: u16,
    /// Address to bind. Loopback by default; 0.0.0.0 serves other machines.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// Physics step (s); each autopilot frame is sub-stepped at most this long.
    #[arg(long, default_value_t = 0.001)]
    pub dt: f64,
    /// No status line or event messages.
    #[arg(long)]
    pub quiet: bool,
    /// Write the truth and the commands received to this CSV (columns as `simulate`).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Interval between log rows (s of simulated time).
    #[arg(long, default_value_t = 0.02)]
    pub log_every: f64,
    /// Stop after this much wall-clock time (s); default: run until interrupted.
    #[arg(long)]
    pub exit_after: Option<f64>,
    /// MAVLink: run in real time × X instead of lockstep.
    #[arg(long)]
    pub speedup: Option<f64>,
    /// MAVLink: wall time without an actuator message (s) after which the actuators go
    /// neutral (thrusters 0, fins centred, wheels stopped), until messages come back. The
    /// ArduPilot JSON link is always lockstep: without ArduPilot the simulation waits.
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    pub autopilot_timeout: f64,
    /// MAVLink: longest wait for an actuator reply in lockstep (ms).
    #[arg(long, default_value_t = 10.0)]
    pub lockstep_timeout_ms: f64,
    /// MAVLink and the side channel: seed of the sensor noise (the same seed gives the same run).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// MAVLink and the side channel: exact sensor readings, no noise or bias.
    #[arg(long)]
    pub no_noise: bool,
    /// Show the simulator's truth as a vehicle of its own on ground stations (QGroundControl,
    /// MAVProxy), beside the autopilot: `udpout:127.0.0.1:14550` (QGroundControl listens
    /// there), `udpin:HOST:PORT` (the ground station sends first) or `tcpin:HOST:PORT` (it
    /// connects). Repeat for several.
    #[arg(long, value_name = "ADDR")]
    pub gcs: Vec<String>,
    /// The ground-station view's MAVLink system id.
    #[arg(long, default_value_t = crate::link::gcs::DEFAULT_SYSTEM_ID, value_name = "N")]
    pub gcs_sysid: u8,
    /// Write every MAVLink frame the simulator sends and receives (autopilot link, side
    /// channel, ground-station view) to this telemetry log (.tlog, as pymavlink reads it).
    #[arg(long, value_name = "FILE")]
    pub tlog: Option<PathBuf>,
    /// A fault on the timeline, in seconds of simulated time (no TO: to the end). TARGET is an
    /// actuator's name (fail, efficiency=F, stuck, reversed, offset=X), `gps` (loss,
    /// jump=METRES, noise=METRES), `compass` (bias=DEG), `baro` (drift=PA_PER_S, freeze),
    /// `imu` (bias=M_S2, bias_x/_y/_z=M_S2), `rangefinder` (off) — sensors on the MAVLink
    /// link only — or `link` (drop=FRACTION, latency=SECONDS). Repeat for several.
    #[arg(long, value_name = "TARGET:KIND[=VALUE]@FROM[:TO]")]
    pub fault: Vec<String>,
    /// Serve the run live to Foxglove (its WebSocket protocol) on HOST:PORT, by default
    /// 127.0.0.1:8765 + 10·instance: Foxglove → Open connection → Foxglove WebSocket.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, value_parser = crate::cli::load::parse_listen)]
    pub foxglove: Option<Option<SocketAddr>>,
    /// Sign every MAVLink frame the simulator sends (the HIL link, the ground-station view,
    /// the side channel) with this key and take only frames signed with it: 32 bytes, or 64
    /// hex digits, in a file only its owner may read. A scenario's `[signing]` may give an
    /// endpoint a key of its own.
    #[arg(long, value_name = "FILE", conflicts_with = "signing_passphrase_file")]
    pub signing_key: Option<PathBuf>,
    /// As --signing-key, with the key made from the passphrase in FILE (its first line) as
    /// MAVProxy's `signing setup` and QGroundControl make it (SHA-256).
    #[arg(long, value_name = "FILE")]
    pub signing_passphrase_file: Option<PathBuf>,
    /// Record what Foxglove is shown to this MCAP file (created or overwritten).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// `run --world`, `launch --world`: this vehicle's seat in a world it shares with others
    /// (one clock, one sea, contacts); not a flag.
    #[arg(skip)]
    pub world: Option<crate::world::shared::Seat>,
}

/// Foxglove's own default port, for instance 0 (`--foxglove` without HOST:PORT).
pub const FOXGLOVE_PORT: u16 = 8765;

/// `run`'s command line, parsed as the user would type it.
#[derive(Debug, clap::Parser)]
struct RunCommandLine {
    #[command(flatten)]
    run: RunArgs,
}

impl RunArgs {
    /// `run`'s options from a command line (`["run", VEHICLE, "--flag", …]`): how `launch`
    /// and the worlds make each vehicle's run, so that it is the run a user would type.
    pub fn parse_line(line: &[String]) -> Result<RunArgs, clap::Error> {
        use clap::Parser;
        RunCommandLine::try_parse_from(line).map(|c| c.run)
    }

    /// The vehicle argument (empty with --world, which names its own).
    pub fn vehicle(&self) -> &std::path::Path {
        self.vehicle.as_deref().unwrap_or(std::path::Path::new(""))
    }
}
