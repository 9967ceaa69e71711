//! MAVLink 2 message signing (mavlink.io/en/guide/message_signing.html) on our own framing,
//! without I/O. The `mavlink` crate does the signing: its [`SigningData`] holds the link id,
//! the outgoing timestamp (10 µs units since 2015-01-01, from the wall clock, never going
//! back) and the last timestamp of every incoming stream (link id, system, component), and
//! `MAVLinkV2MessageRaw::calculate_signature` is the SHA-256 of a frame. What is ours is only
//! what the crate's reader cannot give: *why* a frame was refused, so that the status line can
//! count it (no signature, a bad signature, a replayed or old timestamp), and the spec's
//! exceptions (RADIO_STATUS and RADIO are taken unsigned, as ArduPilot takes them).

use mavlink::{MAVLinkV2MessageRaw, SigningConfig, SigningData};
use std::fmt;

/// MAVLink 2's incompatibility flag: the frame carries a 13-byte signature.
pub const IFLAG_SIGNED: u8 = 0x01;
/// Messages a receiver takes unsigned: a radio's own reports (RADIO_STATUS, 109; RADIO, 166),
/// which the radio makes without the key (the spec's example, and ArduPilot's list).
const TAKEN_UNSIGNED: [u32; 2] = [109, 166];

/// A 32-byte secret key. Its `Debug` shows no byte of it, so that no log or error can.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl SigningKey {
    pub fn new(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    /// The key's bytes: for SETUP_SIGNING, which carries it to the autopilot, and nothing else.
    pub fn bytes(&self) -> &[u8; 32] {
        &self.0
    }
}

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SigningKey(hidden)")
    }
}

/// Why a frame was refused by a signed link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// Unsigned (MAVLink 1, or MAVLink 2 without the flag).
    Unsigned,
    /// Signed, but not with our key (or its bytes were changed on the way).
    BadSignature,
    /// Signed with our key, but its timestamp is not newer than that stream's last one (a
    /// replay), or a new stream's is more than a minute older than our clock.
    OldTimestamp,
}

impl Rejection {
    pub const ALL: [Rejection; 3] = [
        Rejection::Unsigned,
        Rejection::BadSignature,
        Rejection::OldTimestamp,
    ];

    fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Rejection::Unsigned => "no signature",
            Rejection::BadSignature => "bad signature",
            Rejection::OldTimestamp => "replayed or old timestamp",
        })
    }
}

/// One refused frame, as told once on the status line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refused {
    pub reason: Rejection,
    pub version: u8,
    pub id: u32,
    pub system: u32,
    pub component: u8,
}

impl fmt::Display for Refused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "MAVLink {} message id {} from system {} component {}: {}",
            self.version, self.id, self.system, self.component, self.reason
        )
    }
}

/// What a signed link refused, by reason, and the first frame of each reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Refusals {
    counts: [u64; 3],
    first: [Option<Refused>; 3],
}

impl Refusals {
    fn add(&mut self, refused: Refused) {
        let i = refused.reason.index();
        self.counts[i] += 1;
        self.first[i].get_or_insert(refused);
    }

    pub fn count(&self, reason: Rejection) -> u64 {
        self.counts[reason.index()]
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The first frame refused for `reason`, if any was.
    pub fn first(&self, reason: Rejection) -> Option<Refused> {
        self.first[reason.index()]
    }
}

/// `unsigned 3, bad signature 1`: the reasons that happened, for the status line.
impl fmt::Display for Refusals {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut sep = "";
        for reason in Rejection::ALL {
            let n = self.count(reason);
            if n > 0 {
                let label = match reason {
                    Rejection::Unsigned => "unsigned",
                    Rejection::BadSignature => "bad signature",
                    Rejection::OldTimestamp => "replayed",
                };
                write!(f, "{sep}{label} {n}")?;
                sep = ", ";
            }
        }
        Ok(())
    }
}

/// One endpoint's signing: the key, and the crate's state for it (shared by the endpoint's
/// encoder and decoder, as the spec has one timestamp per link: a valid incoming timestamp
/// moves ours on).
pub struct LinkSigning {
    key: SigningKey,
    data: SigningData,
    link_id: u8,
}

impl LinkSigning {
    pub fn new(key: &SigningKey, link_id: u8) -> Self {
        // Sign everything we send; take nothing unsigned (the exceptions are ours, below).
        let config = SigningConfig::new(key.0, link_id, true, false);
        Self {
            key: key.clone(),
            data: SigningData::from_config(config),
            link_id,
        }
    }

    pub fn link_id(&self) -> u8 {
        self.link_id
    }

    /// Signs a frame serialised for signing (its flag set): the link id, the next timestamp,
    /// the signature.
    pub fn sign(&self, raw: &mut MAVLinkV2MessageRaw) {
        self.data.sign_message(raw);
    }

    /// Whether a frame whose checksum is good may be taken. `frame` is the whole frame as it
    /// came (MAVLink 1 or 2), `id` its message id; `scratch` holds a MAVLink 2 frame's copy
    /// for the crate to read.
    pub fn check(
        &self,
        frame: &[u8],
        id: u32,
        scratch: &mut MAVLinkV2MessageRaw,
    ) -> Result<(), Rejection> {
        let flags = match frame {
            [0xFD, _, flags, ..] => *flags,
            _ => 0,
        };
        if TAKEN_UNSIGNED.contains(&id) {
            return Ok(());
        }
        if flags & IFLAG_SIGNED == 0 {
            return Err(Rejection::Unsigned);
        }
        // Another incompatibility flag (the crate's 32-bit system ids) moves the signature
        // where our framing does not read it: a frame we cannot check is not taken.
        let buffer = scratch.as_mut_slice();
        if flags != IFLAG_SIGNED || frame.len() > buffer.len() {
            return Err(Rejection::BadSignature);
        }
        buffer[..frame.len()].copy_from_slice(frame);
        if self.data.verify_signature(scratch) {
            return Ok(());
        }
        // The crate says only no: a signature that is right was refused for its timestamp.
        let mut expected = [0u8; 6];
        scratch.calculate_signature(&self.key.0, &mut expected);
        if expected == scratch.signature_value() {
            Err(Rejection::OldTimestamp)
        } else {
            Err(Rejection::BadSignature)
        }
    }
}

/// The signing checks of a decoder: the endpoint's signing, a frame's scratch copy, what was
/// refused.
pub struct Verifier {
    signing: std::sync::Arc<LinkSigning>,
    scratch: MAVLinkV2MessageRaw,
    pub refused: Refusals,
}

impl Verifier {
    pub fn new(signing: std::sync::Arc<LinkSigning>) -> Self {
        Self {
            signing,
            scratch: MAVLinkV2MessageRaw::new(),
            refused: Refusals::default(),
        }
    }

    /// Checks one frame (`version`, `id`, `system`, `component` as the framing read them);
    /// counts a refusal.
    pub fn check(
        &mut self,
        frame: &[u8],
        version: u8,
        id: u32,
        system: u32,
        component: u8,
    ) -> Result<(), Refused> {
        self.signing
            .check(frame, id, &mut self.scratch)
            .map_err(|reason| {
                let refused = Refused {
                    reason,
                    version,
                    id,
                    system,
                    component,
                };
                self.refused.add(refused);
                refused
            })
    }
}

/// Now as a signing timestamp (10 µs units since 2015-01-01 00:00 UTC), as SETUP_SIGNING's
/// `initial_timestamp` wants it.
pub fn timestamp_now() -> u64 {
    const EPOCH_2015_S: u64 = 1_420_070_400;
    let unix_us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    unix_us.saturating_sub(EPOCH_2015_S * 1_000_000) / 10
}
