//! Vehicle files: the TOML schema (serde, every table closed to unknown keys) and its
//! validation into the typed specs the physics is built from.
//!
//! Errors name the file, and for syntax and schema errors the line, column and key, with what
//! was expected; physical nonsense (negative mass, an inertia that is not positive definite)
//! is rejected with the reason. Nothing here panics on a bad file.

mod actuator_schema;
mod by_kind;
pub mod error;
pub mod schema;
mod shapes;
pub mod tether;
pub mod validate;

use std::path::Path;

pub use error::ConfigError;
pub use schema::VehicleFile;
pub use shapes::{Mat3OrDiag, Mat6OrDiag};
pub use validate::build_vehicle;

/// Reads and parses a vehicle file (schema only; see [`build_vehicle`] for validation).
pub fn read_vehicle_file(path: &Path) -> Result<VehicleFile, ConfigError> {
    let text = crate::catalogue::read(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_vehicle_str(&text, path)
}

/// Parses vehicle-file text; `path` is only used in error messages.
///
/// Two readings: the first reads everything but the actuators' own keys, and each actuator's
/// kind; the second, with the kinds known, reads each actuator's keys into its kind's section.
pub fn parse_vehicle_str(text: &str, path: &Path) -> Result<VehicleFile, ConfigError> {
    let parse_error = |message: String| ConfigError::Parse {
        path: path.to_path_buf(),
        message: message.trim_end().to_string(),
    };
    let mut file: VehicleFile = toml::from_str(text).map_err(|e| parse_error(e.to_string()))?;
    file.actuators = schema::read_actuators(text, &file.actuator_heads).map_err(|(which, e)| {
        let head = which.and_then(|k| Some((k, file.actuator_heads.get(k)?)));
        let Some((k, head)) = head else {
            return parse_error(e.to_string());
        };
        let name = head.name.as_deref().unwrap_or("unnamed");
        parse_error(match head.kind {
            Some(kind) => format!(
                "actuators[{k}] ({name}), a `{}` actuator: {e}",
                kind.as_str()
            ),
            None => format!("actuators[{k}] ({name}): {e}"),
        })
    })?;
    Ok(file)
}

/// Loads, parses and validates a vehicle file into a ready-to-simulate vehicle.
pub fn load_vehicle(path: &Path) -> Result<crate::vehicle::Vehicle, ConfigError> {
    let file = read_vehicle_file(path)?;
    build_vehicle(&file, path)
}
