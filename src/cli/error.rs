//! The error every command returns: it already says what went wrong and where.

use std::path::PathBuf;

/// An error for the user: already says what went wrong and where.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    View(#[from] crate::view::ViewError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// `launch`: the autopilot or the run failed (already worded, with its last lines).
    #[error("{0}")]
    Launch(String),
    /// The simulation stopped on a state that was not finite or was exploding.
    #[error("{0}")]
    BlowUp(Box<crate::blow_up::BlowUp>),
}
