//! MAVLink framing on a byte stream: MAVLink 2 out; MAVLink 1 and 2 in. Messages are the
//! `mavlink` crate's ardupilotmega dialect (ArduPilot's: common and its own messages, such as
//! VISION_POSITION_DELTA); the framing is ours so that every frame with a bad
//! checksum or payload is counted (the crate's reader skips them silently).

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// Largest frame: MAVLink 2 header 10, payload 255, checksum 2, signature 13.
const MAX_FRAME: usize = 280;

/// Writes MAVLink 2 frames with our system and component id and a running sequence.
pub struct MavEncoder {
    header: MavHeader,
    raw: MAVLinkV2MessageRaw,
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
        }
    }

    /// Joins another system (a companion takes its autopilot's system id).
    pub fn set_system_id(&mut self, system_id: u8) {
        self.header.system_id = system_id.into();
    }

    /// Appends one frame to `out`.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        self.raw.serialize_message(self.header, msg);
        out.extend_from_slice(self.raw.raw_bytes());
        self.header.sequence = self.header.sequence.wrapping_add(1);
    }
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
        }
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
