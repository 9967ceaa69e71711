//! Why a file could not be used: its own module, below everything that reads files (the
//! actuators read their data tables, the vehicle files build vehicles from them), so that
//! nothing reading a table needs the vehicle files.

use std::path::PathBuf;

/// Why a vehicle (or data) file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Syntax or schema error; the toml message already carries line, column, the offending
    /// line and what was expected.
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// A value that parses but makes no physical sense.
    #[error("{path}: {key}: {reason}")]
    Invalid {
        path: PathBuf,
        key: String,
        reason: String,
    },
    /// A value that is wrong at a known line (a scenario file's `[[fault]]`).
    #[error("{path}:{line}: {key}: {reason}")]
    At {
        path: PathBuf,
        line: usize,
        key: String,
        reason: String,
    },
    /// A data table (CSV) with a bad row.
    #[error("{path}:{line}: {reason}")]
    Table {
        path: PathBuf,
        line: usize,
        reason: String,
    },
}
