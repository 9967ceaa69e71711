//! The `[[actuators]]` tables. `kind` selects the model and only that model's keys may appear;
//! each model's keys are defined once, in its own section below, and read the way
//! [`super::by_kind`] explains (kinds first, then each table streamed into its kind's struct).

use super::by_kind::{keys_of, read_kinded, Kinds, SharedKeys};
use super::schema::PwmSection;
use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::Deserialize;
use std::cell::Cell;
use std::fmt;

/// The first reading of an `[[actuators]]` table: only what decides how the second reads it
/// (and its name, for messages). Every other key is left to the second reading.
#[derive(Debug, Clone, Deserialize)]
pub struct ActuatorHead {
    pub kind: Option<ActuatorKindName>,
    pub name: Option<String>,
    pub lift: Option<LiftHead>,
}

/// A fin's `lift` table, first reading.
#[derive(Debug, Clone, Deserialize)]
#[serde(expecting = "a lift table, e.g. { model = \"linear\", cl_alpha_per_rad = … }")]
pub struct LiftHead {
    pub model: Option<LiftModelName>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActuatorKindName {
    TableThruster,
    Propeller,
    Fin,
}

impl ActuatorKindName {
    /// As written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::TableThruster => "table_thruster",
            Self::Propeller => "propeller",
            Self::Fin => "fin",
        }
    }
}

/// One actuator: the keys every kind has, and its model's own.
#[derive(Debug, Clone)]
pub struct ActuatorSection {
    pub name: String,
    /// Where it acts (m, FRD from the CO): a thruster's hub, a fin's centre of pressure.
    pub position_m: [f64; 3],
    /// First-order lag of its output (thrust, shaft speed or deflection), s; 0 = none.
    pub time_constant_s: f64,
    pub pwm: PwmSection,
    pub model: ActuatorModel,
}

/// An actuator's model, with its defaults filled in.
#[derive(Debug, Clone)]
pub enum ActuatorModel {
    /// A thruster from a measured table (thrust and current against PWM and voltage).
    TableThruster(TableThrusterSection),
    /// A propeller from a shaft-speed model: T = k·n|n|, or K_T(J) with the advance ratio.
    Propeller(PropellerSection),
    /// A control surface (rudder, fin, stern plane) with lift and drag.
    Fin {
        fin: FinSection,
        lift: LiftModelSection,
    },
}

/// The keys of a `table_thruster` actuator.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableThrusterSection {
    /// Direction of positive thrust, body axes (normalised on load).
    pub direction: [f64; 3],
    /// The table, relative to this vehicle file (columns as in `params/actuators/t200.csv`);
    /// by default Blue Robotics' T200 table built into the binary, wherever the file is.
    #[serde(default = "default_t200_table")]
    pub table: String,
    /// Battery voltage when no battery is modelled (V).
    #[serde(default = "default_voltage")]
    pub voltage_v: f64,
}

fn default_t200_table() -> String {
    format!("{}/params/actuators/t200.csv", crate::catalogue::ROOT)
}
fn default_voltage() -> f64 {
    16.0
}

/// The keys of a `propeller` actuator.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PropellerSection {
    /// Direction of positive thrust, body axes (normalised on load).
    pub direction: [f64; 3],
    /// Shaft speed unit of the limits and k values: `rad_s` or `rpm`.
    #[serde(default)]
    pub shaft_speed_unit: ShaftSpeedUnit,
    /// Shaft speed at command +1 (in `shaft_speed_unit`).
    pub shaft_speed_max: f64,
    /// Shaft speed at command −1 (negative; default −shaft_speed_max).
    pub shaft_speed_min: Option<f64>,
    /// Quadratic model: thrust = k·n·|n| (N per unit²), forward and reverse.
    pub k_forward: Option<f64>,
    pub k_reverse: Option<f64>,
    /// Open-water model with K_T linear in the advance ratio J = V_a/(n·D):
    /// T = ρ·D⁴·n²·K_T(J), n in rev/s. Reverse uses K_T(0).
    pub diameter_m: Option<f64>,
    pub kt0: Option<f64>,
    /// K_T at `j_max` (and K_Q likewise), for the linear fit.
    pub kt_at_j_max: Option<f64>,
    pub kq0: Option<f64>,
    pub kq_at_j_max: Option<f64>,
    pub j_max: Option<f64>,
    /// Wake fraction w: V_a = (1 − w)·U.
    #[serde(default)]
    pub wake_fraction: f64,
    /// Thrust deduction t: the hull feels (1 − t)·T.
    #[serde(default)]
    pub thrust_deduction: f64,
    /// Fraction of the shaft torque Q felt by the hull as a moment about the shaft
    /// (reaction; 0 = none).
    #[serde(default)]
    pub torque_reaction_factor: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShaftSpeedUnit {
    #[default]
    RadS,
    Rpm,
}

/// The keys of a `fin` actuator (its `lift` table is read beside them: its `model` decides
/// its keys in turn).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinSection {
    /// Hinge (span) axis; a positive deflection turns the chord right-handed about it.
    pub hinge_axis: [f64; 3],
    /// Chord direction (leading edge) at zero deflection; default body +x.
    #[serde(default = "default_chord")]
    pub chord_direction: [f64; 3],
    pub area_m2: f64,
    /// Chord length (m), for the pitching moment C_M (only with a table that has C_M).
    pub chord_m: Option<f64>,
    pub max_deflection_deg: f64,
    /// Deflection rate limit (deg/s); none if absent.
    pub rate_limit_deg_s: Option<f64>,
    /// How the angle of attack is found: `local_flow` (default) or `deflection`.
    #[serde(default)]
    pub incidence: FinIncidence,
}

/// `incidence = "local_flow"`: the angle between the chord and the water's velocity at the
/// fin, v + ω × r (the physically fuller model, the default). `incidence = "deflection"`:
/// α = δ with U² from the body's velocity in the fin's plane, as Fossen's REMUS 100 model
/// (`remus100.py`) computes fin lift — for files that reproduce that model.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FinIncidence {
    #[default]
    LocalFlow,
    Deflection,
}

fn default_chord() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LiftModelName {
    Linear,
    Table,
}

impl LiftModelName {
    /// As written in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Linear => "linear",
            Self::Table => "table",
        }
    }
}

/// A fin's section coefficients: `lift = { model = "linear", … }` or `{ model = "table", … }`.
#[derive(Debug, Clone)]
pub enum LiftModelSection {
    Linear(LinearLift),
    Table(TableLift),
}

/// C_L = a·α, C_D = C_D0 + k·α² (what Fossen's reference models use).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearLift {
    pub cl_alpha_per_rad: f64,
    #[serde(default)]
    pub cd0: f64,
    #[serde(default)]
    pub cd_alpha2_per_rad2: f64,
}

/// Section coefficients from a CSV (`source,Re,alpha_deg,cl,cd[,cm]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableLift {
    /// Path relative to the vehicle file.
    pub file: String,
    /// Which `source` rows to use.
    pub source: String,
    /// Which Reynolds number's rows to use.
    pub reynolds: f64,
}

// ------------------------------------------------------------------ the second reading

/// Reads the `[[actuators]]` tables of `text`, whose kinds `heads` gives. On an error, says
/// which table was being read (its index), for the message.
pub fn read_actuators(
    text: &str,
    heads: &[ActuatorHead],
) -> Result<Vec<ActuatorSection>, (Option<usize>, toml::de::Error)> {
    let reading = Cell::new(None);
    let seed = FileSeed {
        heads,
        reading: &reading,
    };
    let document = toml::Deserializer::parse(text).map_err(|e| (None, e))?;
    seed.deserialize(document).map_err(|e| (reading.get(), e))
}

/// The whole file, of which only `actuators` is read.
#[derive(Clone, Copy)]
struct FileSeed<'a> {
    heads: &'a [ActuatorHead],
    reading: &'a Cell<Option<usize>>,
}

impl<'de> DeserializeSeed<'de> for FileSeed<'_> {
    type Value = Vec<ActuatorSection>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for FileSeed<'_> {
    type Value = Vec<ActuatorSection>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a vehicle file")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut actuators = Vec::new();
        while let Some(key) = map.next_key::<String>()? {
            if key == "actuators" {
                actuators = map.next_value_seed(ListSeed(self))?;
            } else {
                map.next_value::<IgnoredAny>()?;
            }
        }
        Ok(actuators)
    }
}

struct ListSeed<'a>(FileSeed<'a>);

impl<'de> DeserializeSeed<'de> for ListSeed<'_> {
    type Value = Vec<ActuatorSection>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for ListSeed<'_> {
    type Value = Vec<ActuatorSection>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a list of actuator tables")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut out = Vec::with_capacity(self.0.heads.len());
        loop {
            let index = out.len();
            let head = self.0.heads.get(index);
            let Some(actuator) = seq.next_element_seed(ActuatorSeed {
                head,
                index,
                reading: self.0.reading,
            })?
            else {
                return Ok(out);
            };
            out.push(actuator);
        }
    }
}

struct ActuatorSeed<'a> {
    head: Option<&'a ActuatorHead>,
    index: usize,
    reading: &'a Cell<Option<usize>>,
}

impl<'de> DeserializeSeed<'de> for ActuatorSeed<'_> {
    type Value = ActuatorSection;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for ActuatorSeed<'_> {
    type Value = ActuatorSection;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an actuator table")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        self.reading.set(Some(self.index));
        let head = self
            .head
            .ok_or_else(|| de::Error::custom("the file changed between its two readings"))?;
        let kind = head.kind.ok_or_else(|| de::Error::missing_field("kind"))?;
        let mut shared = Shared {
            fin: kind == ActuatorKindName::Fin,
            lift_model: head.lift.as_ref().and_then(|l| l.model),
            ..Shared::default()
        };
        let kinds = Kinds {
            this: format!("a `{}` actuator", kind.as_str()),
            all: vec![
                ("table_thruster", keys_of::<TableThrusterSection>().to_vec()),
                ("propeller", keys_of::<PropellerSection>().to_vec()),
                ("fin", [keys_of::<FinSection>(), &["lift"]].concat()),
            ],
            other: |name| format!("a `{name}` actuator"),
        };
        let model = match kind {
            ActuatorKindName::TableThruster => {
                ActuatorModel::TableThruster(read_kinded(&mut map, &mut shared, &kinds)?)
            }
            ActuatorKindName::Propeller => {
                ActuatorModel::Propeller(read_kinded(&mut map, &mut shared, &kinds)?)
            }
            ActuatorKindName::Fin => ActuatorModel::Fin {
                fin: read_kinded(&mut map, &mut shared, &kinds)?,
                lift: shared
                    .lift
                    .take()
                    .ok_or_else(|| de::Error::missing_field("lift"))?,
            },
        };
        Ok(ActuatorSection {
            name: shared
                .name
                .ok_or_else(|| de::Error::missing_field("name"))?,
            position_m: shared
                .position_m
                .ok_or_else(|| de::Error::missing_field("position_m"))?,
            time_constant_s: shared.time_constant_s.unwrap_or(0.0),
            pwm: shared.pwm.unwrap_or_default(),
            model,
        })
    }
}

/// The keys every actuator has, and a fin's `lift`.
#[derive(Default)]
struct Shared {
    fin: bool,
    lift_model: Option<LiftModelName>,
    name: Option<String>,
    position_m: Option<[f64; 3]>,
    time_constant_s: Option<f64>,
    pwm: Option<PwmSection>,
    lift: Option<LiftModelSection>,
}

const SHARED: [&str; 5] = ["kind", "name", "position_m", "time_constant_s", "pwm"];
const SHARED_FIN: [&str; 6] = [
    "kind",
    "name",
    "position_m",
    "time_constant_s",
    "pwm",
    "lift",
];

impl<'de> SharedKeys<'de> for Shared {
    fn keys(&self) -> &[&'static str] {
        if self.fin {
            &SHARED_FIN
        } else {
            &SHARED
        }
    }

    fn read<A: MapAccess<'de>>(&mut self, key: &str, map: &mut A) -> Result<(), A::Error> {
        match key {
            // Known from the first reading.
            "kind" => drop(map.next_value::<IgnoredAny>()?),
            "name" => self.name = Some(map.next_value()?),
            "position_m" => self.position_m = Some(map.next_value()?),
            "time_constant_s" => self.time_constant_s = Some(map.next_value()?),
            "pwm" => self.pwm = Some(map.next_value()?),
            "lift" => self.lift = Some(map.next_value_seed(LiftSeed(self.lift_model))?),
            _ => return Err(de::Error::custom(format!("`{key}` is not a shared key"))),
        }
        Ok(())
    }
}

/// A fin's `lift` table, whose `model` (from the first reading) decides its keys.
struct LiftSeed(Option<LiftModelName>);

impl<'de> DeserializeSeed<'de> for LiftSeed {
    type Value = LiftModelSection;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for LiftSeed {
    type Value = LiftModelSection;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a lift table")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let model = self.0.ok_or_else(|| de::Error::missing_field("model"))?;
        let kinds = Kinds {
            this: format!("the `{}` lift model", model.as_str()),
            all: vec![
                ("linear", keys_of::<LinearLift>().to_vec()),
                ("table", keys_of::<TableLift>().to_vec()),
            ],
            other: |name| format!("the `{name}` lift model"),
        };
        let mut shared = ModelKey;
        Ok(match model {
            LiftModelName::Linear => {
                LiftModelSection::Linear(read_kinded(&mut map, &mut shared, &kinds)?)
            }
            LiftModelName::Table => {
                LiftModelSection::Table(read_kinded(&mut map, &mut shared, &kinds)?)
            }
        })
    }
}

/// A lift table's one shared key, `model`, known from the first reading.
struct ModelKey;

impl<'de> SharedKeys<'de> for ModelKey {
    fn keys(&self) -> &[&'static str] {
        &["model"]
    }
    fn read<A: MapAccess<'de>>(&mut self, _key: &str, map: &mut A) -> Result<(), A::Error> {
        map.next_value::<IgnoredAny>().map(drop)
    }
}
