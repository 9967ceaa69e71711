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
    #[error(transparent)]
    World(#[from] crate::world::WorldError),
    /// `launch`: the autopilot or the run failed (already worded, with its last lines).
    #[error("{0}")]
    Launch(String),
    /// The simulation stopped on a state that was not finite or was exploding.
    #[error("{0}")]
    BlowUp(Box<crate::blow_up::BlowUp>),
}

/// Writes `text` to stdout; a reader that went away (`| head`) ends the output quietly, as it
/// does for the shell's own tools, instead of a panic.
pub fn print_out(text: &str) -> Result<(), CliError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(CliError::Io {
            path: PathBuf::from("stdout"),
            source: e,
        }),
        _ => Ok(()),
    }
}
