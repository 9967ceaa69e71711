//! MAVLink framing on a byte stream: MAVLink 2 out; MAVLink 1 and 2 in. Messages are the
//! `mavlink` crate's ardupilotmega dialect (ArduPilot's: common and its own messages, such as
//! VISION_POSITION_DELTA); the framing is ours so that every frame with a bad
//! checksum or payload is counted (the crate's reader skips them silently).
//!
//! With a key (src/link/signing.rs) the encoder signs every frame and the decoder takes only
//! frames signed with it, each refusal counted by its reason; the crate's signing does the
//! signing and the checks, here, on the frames our framing found. Without a key nothing of
//! that runs, and the bytes are what they always were.

use super::signing::{LinkSigning, Refusals, Refused, Verifier};
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use std::sync::Arc;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// Largest frame: MAVLink 2 header 10, payload 255, checksum 2, signature 13.
const MAX_FRAME: usize = 280;

/// Writes MAVLink 2 frames with our system and component id and a running sequence.
pub struct MavEncoder {
    header: MavHeader,
    raw: MAVLinkV2MessageRaw,
    signing: Option<Arc<LinkSigning>>,
}

impl MavEncoder {
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            header: MavHeader {
                system_id: system_id.into(),
                component_id,
                sequence: 0,
            },
            raw: MAVLinkV2MessageRaw::new(),
            signing: None,
        }
    }

    /// Signs every frame from now on (`None`: none).
    pub fn sign_with(&mut self, signing: Option<Arc<LinkSigning>>) {
        self.signing = signing;
    }

    /// Joins another system (a companion takes its autopilot's system id).
    pub fn set_system_id(&mut self, system_id: u8) {
        self.header.system_id = system_id.into();
    }

    /// Appends one frame to `out`.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        match &self.signing {
            None => self.raw.serialize_message(self.header, msg),
            Some(signing) => {
                self.raw.serialize_message_for_signing(self.header, msg);
                signing.sign(&mut self.raw);
            }
        }
        out.extend_from_slice(self.raw.raw_bytes());
        self.header.sequence = self.header.sequence.wrapping_add(1);
    }
}

/// Signs what `encoder` sends and checks what `decoder` takes with one endpoint's signing
/// (`None`: neither), the two sharing its timestamps as the spec has it.
pub fn sign_endpoint(
    encoder: &mut MavEncoder,
    decoder: &mut MavDecoder,
    signing: Option<Arc<LinkSigning>>,
) {
    encoder.sign_with(signing.clone());
    decoder.verify_with(signing);
}

/// Why a frame was dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("MAVLink {version} frame, message id {id}: bad checksum")]
    Checksum { version: u8, id: u32 },
    #[error("MAVLink {version} message id {id} from system {system}: {reason}")]
    Payload {
        version: u8,
        id: u32,
        system: u32,
        reason: String,
    },
    /// A signed link's refusal: the frame is whole, but not signed with our key.
    #[error("{0}")]
    Refused(Refused),
}

impl FrameError {
    /// A signed link's refusal, rather than a broken frame.
    pub fn refused(&self) -> Option<&Refused> {
        match self {
            FrameError::Refused(r) => Some(r),
            _ => None,
        }
    }
}

/// Counters of what the decoder saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    pub frames: u64,
    pub bad_checksum: u64,
    pub bad_payload: u64,
    /// Frames of messages outside the ardupilotmega dialect (skipped, not errors).
    pub unknown: u64,
    /// Bytes skipped between frames.
    pub junk_bytes: u64,
}

/// Incremental decoder: push bytes in, pull messages out.
pub struct MavDecoder {
    buf: Vec<u8>,
    pub stats: DecoderStats,
    /// With a key: the signature checks (they outlive [`MavDecoder::reset`], so that a frame
    /// replayed after a reconnection is still old).
    verifier: Option<Verifier>,
}

impl Default for MavDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl MavDecoder {
    pub fn new() -> Self {
        Self {
            buf: Vec::with_capacity(4096),
            stats: DecoderStats::default(),
            verifier: None,
        }
    }

    /// Takes only frames signed with this endpoint's key from now on (`None`: any frame).
    pub fn verify_with(&mut self, signing: Option<Arc<LinkSigning>>) {
        self.verifier = signing.map(Verifier::new);
    }

    /// What a signed decoder refused (`None` without a key).
    pub fn refused(&self) -> Option<&Refusals> {
        self.verifier.as_ref().map(|v| &v.refused)
    }

    /// A new peer: the bytes of the old one and the counters gone, the signature checks kept.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.stats = DecoderStats::default();
    }

    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    fn skip(&mut self, n: usize) {
        self.buf.drain(..n.min(self.buf.len()));
    }

    /// The next message, an error for a dropped frame, or `None` when more bytes are needed.
    pub fn next_message(&mut self) -> Option<Result<(MavHeader, MavMessage), FrameError>> {
        loop {
            let start = self.buf.iter().position(|&b| b == STX_V1 || b == STX_V2);
            match start {
                None => {
                    self.stats.junk_bytes += self.buf.len() as u64;
                    self.buf.clear();
                    return None;
                }
                Some(s) if s > 0 => {
                    self.stats.junk_bytes += s as u64;
                    self.skip(s);
                }
                Some(_) => {}
            }
            if self.buf.len() < 2 {
                return None;
            }
            let v2 = self.buf[0] == STX_V2;
            let len = usize::from(self.buf[1]);
            let (header_len, signed) = if v2 {
                if self.buf.len() < 3 {
                    return None;
                }
                (10, self.buf[2] & 0x01 != 0)
            } else {
                (6, false)
            };
            let frame_len = header_len + len + 2 + if signed { 13 } else { 0 };
            if self.buf.len() < frame_len {
                if frame_len > MAX_FRAME {
                    self.skip(1);
                    continue;
                }
                return None;
            }
            let f = &self.buf[..frame_len];
            let (seq, sys, comp, id) = if v2 {
                (
                    f[4],
                    u32::from(f[5]),
                    f[6],
                    u32::from_le_bytes([f[7], f[8], f[9], 0]),
                )
            } else {
                (f[2], u32::from(f[3]), f[4], u32::from(f[5]))
            };
            let version = if v2 { 2 } else { 1 };
            if MavMessage::default_message_from_id(id).is_none() {
                // A message of another dialect, or a false start: without its CRC_EXTRA we
                // cannot tell, so move on by one byte (a real frame's bytes then fail to
                // parse as anything and are skipped as junk).
                self.stats.unknown += 1;
                self.skip(1);
                continue;
            }
            let crc_at = header_len + len;
            let expected = u16::from_le_bytes([f[crc_at], f[crc_at + 1]]);
            let actual = mavlink::calculate_crc(&f[1..crc_at], MavMessage::extra_crc(id));
            if actual != expected {
                self.stats.bad_checksum += 1;
                self.skip(1);
                return Some(Err(FrameError::Checksum { version, id }));
            }
            if let Some(verifier) = self.verifier.as_mut() {
                if let Err(refused) = verifier.check(f, version, id, sys, comp) {
                    self.skip(frame_len);
                    return Some(Err(FrameError::Refused(refused)));
                }
            }
            let mv = if v2 {
                MavlinkVersion::V2
            } else {
                MavlinkVersion::V1
            };
            let parsed = MavMessage::parse(mv, id, &f[header_len..crc_at]);
            self.skip(frame_len);
            return Some(match parsed {
                Ok(msg) => {
                    self.stats.frames += 1;
                    Ok((
                        MavHeader {
                            system_id: sys,
                            component_id: comp,
                            sequence: seq,
                        },
                        msg,
                    ))
                }
                Err(e) => {
                    self.stats.bad_payload += 1;
                    Err(FrameError::Payload {
                        version,
                        id,
                        system: sys,
                        reason: e.to_string(),
                    })
                }
            });
        }
    }
}
