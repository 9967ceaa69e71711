//! The vehicle-file schema. Every table rejects unknown keys; units are in the key names.
//!
//! See `params/vehicles/*.toml` for commented examples of every section.

pub use super::actuator_schema::*;
pub use super::tether::TetherSection;
use super::{Mat3OrDiag, Mat6OrDiag};
use serde::Deserialize;

/// A whole vehicle file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    pub vehicle: VehicleSection,
    #[serde(default)]
    pub environment: EnvironmentSection,
    /// Rigid body and buoyancy (marine craft).
    pub body: Option<BodySection>,
    /// Wheels and steering (ground robots, kind = "ground").
    pub wheeled: Option<WheeledSection>,
    #[serde(default)]
    pub hydrodynamics: HydrodynamicsSection,
    /// Waterplane restoring, for surface craft.
    pub hydrostatics: Option<HydrostaticsSection>,
    #[serde(default)]
    pub initial: InitialSection,
    /// Each `[[actuators]]` table's kind, from the file's first reading.
    #[serde(default, rename = "actuators")]
    pub actuator_heads: Vec<ActuatorHead>,
    /// The actuators, from the second reading, which the kinds decide (see
    /// [`super::parse_vehicle_str`]).
    #[serde(skip)]
    pub actuators: Vec<ActuatorSection>,
    pub battery: Option<BatterySection>,
    /// Wind on the topsides (surface craft), for a scenario's wind.
    pub wind: Option<WindSection>,
    /// Servo channel map for ArduPilot's JSON backend, and how `launch` starts ArduPilot.
    pub ardupilot: Option<ArduPilotSection>,
    /// Servo channel map for PWM over MAVLink (SERVO_OUTPUT_RAW); defaults to `[ardupilot]`.
    pub mavlink_pwm: Option<ChannelMapSection>,
    /// PX4 HIL_ACTUATOR_CONTROLS index map.
    pub px4: Option<Px4Section>,
    #[serde(default)]
    pub sensors: SensorsSection,
    /// An umbilical from a fixed point topside to the vehicle (docs/tether.md).
    pub tether: Option<TetherSection>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSection {
    pub name: String,
    /// `surface` (hydrostatic restoring from the waterplane), `submerged` (weight at the CG,
    /// buoyancy at the CB, lost as the hull breaches the surface) or `ground` (a wheeled
    /// robot, simulated kinematically).
    pub kind: VehicleKind,
    #[serde(default)]
    pub description: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VehicleKind {
    Surface,
    Submerged,
    Ground,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSection {
    #[serde(default = "default_rho")]
    pub water_density_kg_m3: f64,
    #[serde(default = "default_g")]
    pub gravity_m_s2: f64,
    /// Constant ocean current, NED (m/s).
    #[serde(default)]
    pub current_ned_m_s: [f64; 3],
    /// Depth of a flat seafloor below the surface (m, positive down).
    #[serde(default = "default_seafloor")]
    pub seafloor_depth_m: f64,
    #[serde(default)]
    pub home: HomeSection,
    /// Air pressure at the surface (Pa).
    #[serde(default = "default_air_pressure")]
    pub air_pressure_pa: f64,
    #[serde(default = "default_water_temp")]
    pub water_temperature_c: f64,
    #[serde(default = "default_air_temp")]
    pub air_temperature_c: f64,
}

impl Default for EnvironmentSection {
    fn default() -> Self {
        Self {
            water_density_kg_m3: default_rho(),
            gravity_m_s2: default_g(),
            current_ned_m_s: [0.0; 3],
            seafloor_depth_m: default_seafloor(),
            home: HomeSection::default(),
            air_pressure_pa: default_air_pressure(),
            water_temperature_c: default_water_temp(),
            air_temperature_c: default_air_temp(),
        }
    }
}

fn default_rho() -> f64 {
    1025.0
}
fn default_g() -> f64 {
    9.81
}
fn default_seafloor() -> f64 {
    100.0
}
fn default_air_pressure() -> f64 {
    101_325.0
}
fn default_water_temp() -> f64 {
    15.0
}
fn default_air_temp() -> f64 {
    20.0
}

/// Home: the origin of the local NED frame. Default: a harbour basin near Trondheim, Norway.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HomeSection {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude of the water surface (m above the ellipsoid). ArduSub wants 0.
    #[serde(default)]
    pub alt_m: f64,
}

impl Default for HomeSection {
    fn default() -> Self {
        Self {
            lat_deg: 63.4389,
            lon_deg: 10.3990,
            alt_m: 0.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySection {
    pub mass_kg: f64,
    /// Inertia about the CG, body axes (kg·m²): diagonal or full 3×3.
    pub inertia_kg_m2: Mat3OrDiag,
    /// CG relative to the body origin CO (m, FRD).
    #[serde(default)]
    pub cg_m: [f64; 3],
    /// CB relative to CO (m, FRD).
    #[serde(default)]
    pub cb_m: [f64; 3],
    /// Displaced volume when fully submerged (m³); buoyancy is ρ·g·V.
    pub displaced_volume_m3: f64,
    /// Vertical extent of the hull (m): a submerged body loses buoyancy linearly as its CB
    /// rises within ±height/2 of the surface.
    pub height_m: Option<f64>,
    /// Points that touch the seafloor (m, FRD from CO). Default: one point height/2 below CO.
    pub contact_points_m: Option<Vec<[f64; 3]>>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HydrodynamicsSection {
    /// Added mass M_A: six positive magnitudes (−X_u̇, −Y_v̇, −Z_ẇ, −K_ṗ, −M_q̇, −N_ṙ) or 6×6.
    pub added_mass: Option<Mat6OrDiag>,
    /// Linear damping D (positive, N·s/m and N·m·s/rad): diagonal or 6×6.
    pub linear_damping: Option<Mat6OrDiag>,
    /// Quadratic damping magnitudes (N·s²/m², N·m·s²/rad²): force −d·|ν_r|·ν_r per DOF.
    #[serde(default)]
    pub quadratic_damping: [f64; 6],
    /// Per DOF, scales linear damping by exp(−k·U_r) (s/m), as Fossen's REMUS 100 does so that
    /// linear damping fades where quadratic drag takes over.
    #[serde(default)]
    pub linear_damping_decay_s_per_m: [f64; 6],
    /// Entries (row, column; 0-based) of C_A(ν_r) set to zero: reference models drop the Munk
    /// moments this way when their damping cannot balance them.
    #[serde(default)]
    pub added_mass_coriolis_zeroed: Vec<[usize; 2]>,
    pub cross_flow: Option<CrossFlowSection>,
    pub hull_lift_drag: Option<HullLiftDragSection>,
}

/// Strip-theory cross-flow drag in sway and yaw (Fossen 2021, §6.7).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrossFlowSection {
    pub length_m: f64,
    /// Beam of the section used for Hoerner's curve (m).
    pub beam_m: f64,
    /// Draft (m): the strip's lateral height.
    pub draft_m: f64,
    /// 2-D drag coefficient; default from Hoerner's curve at beam/(2·draft).
    pub drag_coefficient: Option<f64>,
    #[serde(default = "default_strips")]
    pub strips: usize,
    /// `trapezoid` (the integral over the length) or `node_sum` (PythonVehicleSimulator's
    /// sum of strips + 1 nodes, each a full strip wide).
    #[serde(default)]
    pub integration: StripIntegration,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StripIntegration {
    #[default]
    Trapezoid,
    NodeSum,
}

fn default_strips() -> usize {
    20
}

/// Lift and drag of the hull as a low-aspect wing (Beard & McLain 2012, used by Fossen for
/// torpedo AUVs): C_L = C_Lα·α, C_D = C_D0 + C_L²/(π·e·AR).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HullLiftDragSection {
    pub span_m: f64,
    pub area_m2: f64,
    pub cd0: f64,
    #[serde(default = "default_oswald")]
    pub oswald_efficiency: f64,
}

fn default_oswald() -> f64 {
    0.7
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HydrostaticsSection {
    /// Full restoring matrix G (about CO), applied to [x, y, z, φ, θ, ψ].
    pub restoring_matrix: Option<Mat6OrDiag>,
    /// Or: waterplane area (m²) and metacentric heights (m), from which G is built.
    pub waterplane_area_m2: Option<f64>,
    pub gm_transverse_m: Option<f64>,
    pub gm_longitudinal_m: Option<f64>,
    /// Centre of flotation (x, y) relative to CO (m).
    #[serde(default)]
    pub center_of_flotation_m: [f64; 2],
    /// Weights whose gravity acts on top of the hydrostatic equilibrium (a payload added to a
    /// hull trimmed without it): the craft sinks and trims until the restoring force carries
    /// them.
    #[serde(default)]
    pub unbalanced_weights: Vec<PointWeightSection>,
    /// `vertical` (default): the heave restoring force is buoyancy, vertical whatever the trim.
    /// `body_axis`: along the body's z axis, as Fossen's otter.py applies G·η — on a trimmed
    /// hull the horizontal part of an unbalanced weight is then left uncompensated and the
    /// craft creeps. Only for reproducing that model.
    #[serde(default)]
    pub heave_force: HeaveForceName,
    /// Length and beam (m) of the waterplane over which the craft feels a wave surface
    /// (its mean elevation and slopes). Without it, the surface at CO alone.
    pub waterplane_m: Option<[f64; 2]>,
}

/// Wind loads (Fossen 2021 §10.1): `X = q·A_F·(−c_x·cos γ)`, `Y = q·A_L·c_y·sin γ`,
/// `N = q·A_L·L·c_n·sin 2γ`, with q = ½ρ_a·V_rw² and γ the relative wind angle.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindSection {
    /// Projected areas above the water, seen from ahead and from the side (m²).
    pub frontal_area_m2: f64,
    pub lateral_area_m2: f64,
    /// Length overall (m).
    pub length_m: f64,
    pub c_x: f64,
    pub c_y: f64,
    pub c_n: f64,
    /// Centre of the lateral area, body FRD from CO (m; z negative above the water).
    #[serde(default)]
    pub center_m: [f64; 3],
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeaveForceName {
    #[default]
    Vertical,
    BodyAxis,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointWeightSection {
    pub mass_kg: f64,
    pub position_m: [f64; 3],
}

/// The initial state. Position and attitude are optional: what is not given is found at rest
/// (a boat at its draft and trim, a buoyant ROV awash, a submerged body at the attitude its
/// weight and buoyancy give it).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSection {
    /// Position of CO, NED from home (m).
    pub position_ned_m: Option<[f64; 3]>,
    /// Roll, pitch, yaw (degrees).
    pub euler_deg: Option<[f64; 3]>,
    #[serde(default)]
    pub velocity_body_m_s: [f64; 3],
    #[serde(default)]
    pub rates_body_rad_s: [f64; 3],
}

/// PWM mapping of an actuator: `min_us` is full reverse (−1), `trim_us` is 0, `max_us` is +1.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PwmSection {
    #[serde(default = "default_pwm_min")]
    pub min_us: f64,
    #[serde(default = "default_pwm_trim")]
    pub trim_us: f64,
    #[serde(default = "default_pwm_max")]
    pub max_us: f64,
    #[serde(default)]
    pub reversed: bool,
}

impl Default for PwmSection {
    fn default() -> Self {
        Self {
            min_us: default_pwm_min(),
            trim_us: default_pwm_trim(),
            max_us: default_pwm_max(),
            reversed: false,
        }
    }
}

fn default_pwm_min() -> f64 {
    1100.0
}
fn default_pwm_trim() -> f64 {
    1500.0
}
fn default_pwm_max() -> f64 {
    1900.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatterySection {
    /// Open-circuit voltage (V).
    pub voltage_v: f64,
    /// Internal resistance (Ω): the terminal voltage sags by R·I.
    pub internal_resistance_ohm: f64,
    /// Lowest voltage the table thrusters see (V).
    #[serde(default)]
    pub min_voltage_v: f64,
    /// Charge the pack gives from the start of the run to empty (Ah). Without it the
    /// open-circuit voltage never falls.
    pub capacity_ah: Option<f64>,
    /// Open-circuit voltage of the empty pack (V; default `min_voltage_v`): the voltage falls
    /// linearly with the charge drawn from `voltage_v` to this.
    pub empty_voltage_v: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelMapSection {
    pub channels: Vec<ChannelSection>,
}

/// `[ardupilot]`: the servo map, and what the interop matrix proved for starting ArduPilot
/// with this vehicle (`launch`): the binary, the frame, ArduPilot's own default parameter
/// files and ours after them.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArduPilotSection {
    pub channels: Vec<ChannelSection>,
    /// `ardusub` or `ardurover` (in ArduPilot's `build/sitl/bin/`).
    pub binary: Option<ArduPilotBinary>,
    /// The frame, as `sim_vehicle.py -f` names it (`vectored_6dof`, `motorboat-skid`): shown by
    /// `launch` and recorded in run.json; the parameter files are what set it.
    pub frame: Option<String>,
    /// ArduPilot's own default parameter files (its `Tools/autotest/default_params/`), in order.
    #[serde(default)]
    pub defaults: Vec<String>,
    /// Our parameter files, relative to this vehicle file, after ArduPilot's.
    #[serde(default)]
    pub params: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ArduPilotBinary {
    Ardusub,
    Ardurover,
}

impl ArduPilotBinary {
    pub fn as_str(self) -> &'static str {
        match self {
            ArduPilotBinary::Ardusub => "ardusub",
            ArduPilotBinary::Ardurover => "ardurover",
        }
    }

    /// The vehicle as ArduPilot's users name it.
    pub fn label(self) -> &'static str {
        match self {
            ArduPilotBinary::Ardusub => "ArduSub",
            ArduPilotBinary::Ardurover => "ArduPilot Rover",
        }
    }
}

/// One servo output channel (1-based, as ArduPilot's SERVOn) driving one actuator.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelSection {
    pub channel: usize,
    pub actuator: String,
    /// ArduPilot's output function (SERVOn_FUNCTION), for documentation and `check`.
    pub function: Option<u16>,
    /// Overrides of the actuator's PWM mapping.
    pub min_us: Option<f64>,
    pub trim_us: Option<f64>,
    pub max_us: Option<f64>,
    pub reversed: Option<bool>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Px4Section {
    /// The PX4 airframe (SYS_AUTOSTART) this map matches.
    pub airframe: Option<u32>,
    pub controls: Vec<Px4ControlSection>,
    /// Parameter overrides for that airframe, relative to this vehicle file: `export
    /// PX4_PARAM_NAME=VALUE` lines, which `launch` sets in PX4's environment.
    #[serde(default)]
    pub params: Vec<String>,
}

/// HIL_ACTUATOR_CONTROLS `controls[index]` (0-based) → actuator command (−1..1).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Px4ControlSection {
    pub index: usize,
    pub actuator: String,
    #[serde(default)]
    pub reversed: bool,
}

/// Sensor models; every field has a default typical of a modern MEMS autopilot.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsSection {
    #[serde(default)]
    pub imu: ImuSection,
    #[serde(default)]
    pub gps: GpsSection,
    #[serde(default)]
    pub magnetometer: MagnetometerSection,
    #[serde(default)]
    pub barometer: BarometerSection,
    /// A Doppler velocity log looking down (Water Linked A50 class): VISION_POSITION_DELTA
    /// and DISTANCE_SENSOR on the ArduPilot side channel, ODOMETRY on the HIL link.
    pub dvl: Option<DvlSection>,
    /// Acoustic positioning from a topside array (Water Linked Underwater GPS class):
    /// GPS_INPUT fixes under water on the ArduPilot side channel.
    pub acoustic: Option<AcousticSection>,
}

/// The DVL's defaults are the Water Linked DVL A50's data sheet (altitude 0.05–50 m,
/// velocity up to ±3 m/s, 2–15 Hz) and what BlueOS's A50 driver does (8 Hz: its default
/// `time_delta_usec` is 125 000).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DvlSection {
    /// Velocity reports per second (Hz).
    #[serde(default = "d_dvl_rate")]
    pub rate_hz: f64,
    /// The transducer's place (m, FRD from CO). Its axes are the body's (mounted looking down).
    #[serde(default)]
    pub position_m: [f64; 3],
    /// Bottom lock only between these altitudes above the seafloor (m, along the DVL's axis).
    #[serde(default = "d_dvl_min_alt")]
    pub min_altitude_m: f64,
    #[serde(default = "d_dvl_max_alt")]
    pub max_altitude_m: f64,
    /// Bottom lock only while the DVL's axis is within this angle of the vertical (deg).
    #[serde(default = "d_dvl_tilt")]
    pub max_tilt_deg: f64,
    /// Bottom lock only below this speed over the ground (m/s).
    #[serde(default = "d_dvl_speed")]
    pub max_velocity_m_s: f64,
    /// White noise on each velocity report, 1σ per axis (m/s); also the figure of merit the
    /// DVL reports, from which the confidence is made.
    #[serde(default = "d_dvl_noise")]
    pub velocity_noise_m_s: f64,
    /// A constant velocity bias (m/s, DVL axes): a misaligned or miscalibrated head.
    #[serde(default)]
    pub velocity_bias_m_s: [f64; 3],
}

fn d_dvl_rate() -> f64 {
    8.0
}
fn d_dvl_min_alt() -> f64 {
    0.05
}
fn d_dvl_max_alt() -> f64 {
    50.0
}
fn d_dvl_tilt() -> f64 {
    30.0
}
fn d_dvl_speed() -> f64 {
    3.0
}
fn d_dvl_noise() -> f64 {
    0.005
}

/// The defaults are the Water Linked Underwater GPS G2's (1–4 Hz fixes, 300 m range) with a
/// metre of noise and half a second of latency, what its BlueOS extension passes on.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcousticSection {
    /// Fixes per second (Hz).
    #[serde(default = "d_ac_rate")]
    pub rate_hz: f64,
    /// Horizontal position error of a fix, 1σ per axis (m), independent from fix to fix.
    #[serde(default = "d_ac_noise")]
    pub noise_m: f64,
    /// Time from the vehicle being where a fix says to the fix reaching the autopilot (s).
    #[serde(default = "d_ac_latency")]
    pub latency_s: f64,
    /// Fixes only within this slant range of the topside array (m).
    #[serde(default = "d_ac_range")]
    pub max_range_m: f64,
    /// Fixes only with the locator at least this deep (m): nearer the surface the acoustic
    /// paths bounce off it.
    #[serde(default = "d_ac_min_depth")]
    pub min_depth_m: f64,
    /// The topside receiver array (m, NED from home).
    #[serde(default = "d_ac_topside")]
    pub topside_ned_m: [f64; 3],
    /// The locator on the vehicle (m, FRD from CO).
    #[serde(default)]
    pub locator_m: [f64; 3],
}

fn d_ac_rate() -> f64 {
    2.0
}
fn d_ac_noise() -> f64 {
    1.0
}
fn d_ac_latency() -> f64 {
    0.5
}
fn d_ac_range() -> f64 {
    300.0
}
fn d_ac_min_depth() -> f64 {
    1.0
}
fn d_ac_topside() -> [f64; 3] {
    [0.0, 0.0, 2.0]
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSection {
    /// Accelerometer white noise density (m/s²/√Hz).
    #[serde(default = "d_accel_noise")]
    pub accel_noise_density: f64,
    /// Accelerometer bias random walk (m/s³/√Hz).
    #[serde(default = "d_accel_walk")]
    pub accel_bias_random_walk: f64,
    /// Gyro white noise density (rad/s/√Hz).
    #[serde(default = "d_gyro_noise")]
    pub gyro_noise_density: f64,
    /// Gyro bias random walk (rad/s²/√Hz).
    #[serde(default = "d_gyro_walk")]
    pub gyro_bias_random_walk: f64,
}

impl Default for ImuSection {
    fn default() -> Self {
        Self {
            accel_noise_density: d_accel_noise(),
            accel_bias_random_walk: d_accel_walk(),
            gyro_noise_density: d_gyro_noise(),
            gyro_bias_random_walk: d_gyro_walk(),
        }
    }
}

// ICM-42688-class figures: 70 µg/√Hz, 2.8 mdps/√Hz.
fn d_accel_noise() -> f64 {
    7.0e-4
}
fn d_accel_walk() -> f64 {
    3.0e-5
}
fn d_gyro_noise() -> f64 {
    5.0e-5
}
fn d_gyro_walk() -> f64 {
    2.0e-6
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsSection {
    /// Horizontal position noise, 1σ (m).
    #[serde(default = "d_gps_h")]
    pub horizontal_noise_m: f64,
    #[serde(default = "d_gps_v")]
    pub vertical_noise_m: f64,
    #[serde(default = "d_gps_vel")]
    pub velocity_noise_m_s: f64,
    /// Correlation time of the position error (s): it wanders, a first-order Gauss–Markov
    /// process with the noise figures above as its stationary 1σ.
    #[serde(default = "d_gps_tau")]
    pub correlation_time_s: f64,
    /// Antenna position (m, FRD from CO): no fix while it is under water.
    #[serde(default = "d_gps_antenna")]
    pub antenna_m: [f64; 3],
    #[serde(default = "d_gps_sats")]
    pub satellites: u8,
}

impl Default for GpsSection {
    fn default() -> Self {
        Self {
            horizontal_noise_m: d_gps_h(),
            vertical_noise_m: d_gps_v(),
            velocity_noise_m_s: d_gps_vel(),
            correlation_time_s: d_gps_tau(),
            antenna_m: d_gps_antenna(),
            satellites: d_gps_sats(),
        }
    }
}

fn d_gps_h() -> f64 {
    0.3
}
fn d_gps_v() -> f64 {
    0.5
}
fn d_gps_vel() -> f64 {
    0.05
}
fn d_gps_tau() -> f64 {
    60.0
}
fn d_gps_antenna() -> [f64; 3] {
    [0.0, 0.0, -0.2]
}
fn d_gps_sats() -> u8 {
    12
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagnetometerSection {
    /// White noise, 1σ per sample (gauss).
    #[serde(default = "d_mag_noise")]
    pub noise_gauss: f64,
    /// Date for the World Magnetic Model (YYYY-MM-DD); default today (UTC).
    pub date: Option<String>,
}

impl Default for MagnetometerSection {
    fn default() -> Self {
        Self {
            noise_gauss: d_mag_noise(),
            date: None,
        }
    }
}

fn d_mag_noise() -> f64 {
    0.002
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarometerSection {
    /// White noise, 1σ (Pa). Default by the kind of sensor the vehicle carries: a submerged
    /// vehicle's depth sensor (Bar30 class: 20 Pa ≈ 2 mm of water), an air barometer on
    /// boats and rovers (MS5611 class: 1.5 Pa ≈ 12 cm of air — 20 Pa there would be 1.7 m
    /// of altitude noise, and PX4 refuses to arm on it: "vertical velocity unstable").
    pub noise_pa: Option<f64>,
}

impl BarometerSection {
    /// The noise of this vehicle's barometer (Pa).
    pub fn noise_for(&self, kind: VehicleKind) -> f64 {
        self.noise_pa.unwrap_or(match kind {
            VehicleKind::Submerged => 20.0,
            VehicleKind::Surface | VehicleKind::Ground => 1.5,
        })
    }
}

/// A wheeled robot (II – Models, c) Actuation model in the seeds).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheeledSection {
    /// `unicycle` (differential drive), `ackermann` (car), `omni3`, `mecanum`, `pseudo_omni`.
    pub model: WheeledModelName,
    pub wheel_radius_m: f64,
    /// Left–right distance between wheels (m): unicycle, car, Mecanum, pseudo-omni.
    pub track_m: Option<f64>,
    /// Front–rear distance between axles (m): car, Mecanum, pseudo-omni.
    pub wheelbase_m: Option<f64>,
    /// Omni3: distance from the centre to each wheel (m).
    pub center_distance_m: Option<f64>,
    /// Wheel speed at command 1 (rad/s).
    pub max_wheel_speed_rad_s: f64,
    /// First-order lag of each wheel's speed (s).
    #[serde(default = "default_wheel_tau")]
    pub wheel_time_constant_s: f64,
    /// Wheel acceleration limit (rad/s²); none if absent.
    pub max_wheel_accel_rad_s2: Option<f64>,
    /// Steering joints (car: the mean front angle; pseudo-omni: each wheel): angle limit (deg).
    pub max_steering_deg: Option<f64>,
    /// Steering rate limit (deg/s); none if absent.
    pub max_steering_rate_deg_s: Option<f64>,
    #[serde(default = "default_steer_tau")]
    pub steering_time_constant_s: f64,
    /// Pseudo-omni: twist at full command.
    pub max_speed_m_s: Option<f64>,
    pub max_yaw_rate_deg_s: Option<f64>,
    /// Height of the body origin (the IMU) above the ground (m).
    #[serde(default = "default_ground_height")]
    pub height_m: f64,
}

fn default_wheel_tau() -> f64 {
    0.1
}
fn default_steer_tau() -> f64 {
    0.05
}
fn default_ground_height() -> f64 {
    0.1
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WheeledModelName {
    Unicycle,
    Ackermann,
    Omni3,
    Mecanum,
    PseudoOmni,
}
