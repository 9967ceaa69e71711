//! `--signing-key FILE`, `--signing-passphrase-file FILE` and a scenario's `[signing]`: which
//! key each MAVLink endpoint signs and checks with. An endpoint's own entry in the scenario
//! wins; then the flag; then the scenario's key for all. The keys are read once, here; what
//! is shown of them anywhere is where they came from, never a byte of them.

use super::args::RunArgs;
use crate::cli::error::CliError;
use crate::link::signing::{LinkSigning, SigningKey};
use crate::link::signing_key::KeySource;
use crate::scenario::{KeyChoice, ScenarioSigning};
use std::sync::Arc;

/// The signature link id of each endpoint: a receiver keeps one timestamp per link id,
/// system and component, so ours never share a stream.
pub const HIL_LINK_ID: u8 = 1;
pub const SIDE_CHANNEL_LINK_ID: u8 = 2;
pub const GCS_LINK_ID: u8 = 3;

/// One endpoint's signing, and where its key came from.
#[derive(Clone)]
pub struct EndpointKey {
    pub signing: Arc<LinkSigning>,
    pub source: String,
}

/// Every endpoint's signing (`None`: unsigned, as without a key).
#[derive(Clone, Default)]
pub struct EndpointKeys {
    /// The key every endpoint has unless it has its own: what `launch` sets up on the
    /// autopilot.
    pub default: Option<(SigningKey, String)>,
    pub hil: Option<EndpointKey>,
    pub gcs: Option<EndpointKey>,
    pub side_channel: Option<EndpointKey>,
}

impl EndpointKeys {
    /// Reads the keys the flags and the scenario name; refuses one that others may read.
    pub fn load(args: &RunArgs, scenario: &ScenarioSigning) -> Result<Self, CliError> {
        let flag = match (&args.signing_key, &args.signing_passphrase_file) {
            (Some(p), _) => Some(KeySource::KeyFile(p.clone())),
            (None, Some(p)) => Some(KeySource::PassphraseFile(p.clone())),
            (None, None) => None,
        };
        let default = match flag {
            Some(f) => Some(f),
            None => scenario.all.as_ref().and_then(source),
        };
        let default = default.map(|s| read(&s)).transpose()?;
        let endpoint = |own: &Option<KeyChoice>, link_id: u8| -> Result<_, CliError> {
            let key = match own {
                Some(KeyChoice::Unsigned) => None,
                Some(choice) => source(choice).map(|s| read(&s)).transpose()?,
                None => default.clone(),
            };
            Ok(key.map(|(key, source)| EndpointKey {
                signing: Arc::new(LinkSigning::new(&key, link_id)),
                source,
            }))
        };
        Ok(Self {
            hil: endpoint(&scenario.hil, HIL_LINK_ID)?,
            gcs: endpoint(&scenario.gcs, GCS_LINK_ID)?,
            side_channel: endpoint(&scenario.side_channel, SIDE_CHANNEL_LINK_ID)?,
            default,
        })
    }
}

/// The crate's signing of an endpoint, for its link.
pub fn signing_of(key: &Option<EndpointKey>) -> Option<Arc<LinkSigning>> {
    key.as_ref().map(|k| k.signing.clone())
}

/// `signed (key file sim.key)` or `not signed`: for the listening line and event lines.
pub fn signed_text(key: &Option<EndpointKey>) -> String {
    match key {
        Some(k) => format!("signed, {}", k.source),
        None => "not signed".to_string(),
    }
}

fn source(choice: &KeyChoice) -> Option<KeySource> {
    match choice {
        KeyChoice::KeyFile(p) => Some(KeySource::KeyFile(p.clone())),
        KeyChoice::PassphraseFile(p) => Some(KeySource::PassphraseFile(p.clone())),
        KeyChoice::Unsigned => None,
    }
}

fn read(source: &KeySource) -> Result<(SigningKey, String), CliError> {
    let key = source
        .load()
        .map_err(|e| CliError::Usage(format!("signing: {e}")))?;
    Ok((key, source.describe()))
}
