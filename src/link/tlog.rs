//! Telemetry logs (`run --tlog FILE`): every MAVLink frame the simulator sends and receives,
//! in the format of QGroundControl's and MAVProxy's `.tlog` that pymavlink's `mavlogdump.py`
//! and MAVExplorer read: for each frame, its time as a big-endian u64 of microseconds since
//! the Unix epoch, then the frame's bytes as they were on the wire.
//!
//! Links hand over byte chunks as they send and read them; a chunk may hold several frames or
//! end in the middle of one (a TCP read), so each stream has its own splitter that keeps the
//! remainder until the rest arrives. Bytes between frames (garbage, a serial line's noise) are
//! not logged: a tlog holds frames only.

use std::io::{self, Write};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// Largest MAVLink 2 frame: header 10, payload 255, checksum 2, signature 13.
const MAX_FRAME: usize = 280;

/// Cuts a byte stream into whole MAVLink frames (by their length fields; the checksum is the
/// reader's business).
#[derive(Debug, Default)]
pub struct FrameSplitter {
    buf: Vec<u8>,
}

impl FrameSplitter {
    /// Appends `bytes` and calls `frame` with each frame now complete, in order.
    pub fn push(&mut self, bytes: &[u8], mut frame: impl FnMut(&[u8])) {
        self.buf.extend_from_slice(bytes);
        let mut start = 0;
        loop {
            let Some(offset) = self.buf[start..]
                .iter()
                .position(|&b| b == STX_V1 || b == STX_V2)
            else {
                start = self.buf.len();
                break;
            };
            start += offset;
            let rest = &self.buf[start..];
            let Some(len) = frame_len(rest) else {
                break;
            };
            if len > MAX_FRAME {
                start += 1;
                continue;
            }
            if rest.len() < len {
                break;
            }
            frame(&rest[..len]);
            start += len;
        }
        self.buf.drain(..start);
    }
}

/// The whole length of the frame `f` starts, once its header says (None: not enough yet).
fn frame_len(f: &[u8]) -> Option<usize> {
    match f.first()? {
        &STX_V2 => {
            let payload = usize::from(*f.get(1)?);
            let signed = f.get(2)? & 0x01 != 0;
            Some(10 + payload + 2 + if signed { 13 } else { 0 })
        }
        _ => Some(6 + usize::from(*f.get(1)?) + 2),
    }
}

/// Which way, and on which of the simulator's MAVLink ports, a chunk went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    Sent(usize),
    Received(usize),
}

/// A tlog file being written, with one splitter per stream.
pub struct Tlog<W: Write> {
    out: W,
    splitters: Vec<(Stream, FrameSplitter)>,
    pub frames: u64,
}

impl<W: Write> Tlog<W> {
    pub fn new(out: W) -> Self {
        Self {
            out,
            splitters: Vec::new(),
            frames: 0,
        }
    }

    /// Logs the frames completed by this chunk of `stream`, stamped `utc_us`.
    pub fn record(&mut self, stream: Stream, bytes: &[u8], utc_us: u64) -> io::Result<()> {
        if bytes.is_empty() {
            return Ok(());
        }
        let i = match self.splitters.iter().position(|(s, _)| *s == stream) {
            Some(i) => i,
            None => {
                self.splitters.push((stream, FrameSplitter::default()));
                self.splitters.len() - 1
            }
        };
        let out = &mut self.out;
        let mut result = Ok(());
        let mut count = 0;
        self.splitters[i].1.push(bytes, |frame| {
            if result.is_ok() {
                result = out
                    .write_all(&utc_us.to_be_bytes())
                    .and_then(|()| out.write_all(frame));
                count += 1;
            }
        });
        self.frames += count;
        result
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v2(payload: usize) -> Vec<u8> {
        let mut f = vec![STX_V2, payload as u8, 0, 0, 7, 1, 1, 0, 0, 0];
        f.extend(std::iter::repeat_n(0x55, payload + 2));
        f
    }

    #[test]
    fn frames_split_across_chunks_come_out_whole_and_garbage_is_left_out() {
        let a = v2(9);
        let b = v2(30);
        let mut stream = vec![1, 2, 3];
        stream.extend(&a);
        stream.extend(&b);
        let mut got: Vec<Vec<u8>> = Vec::new();
        let mut s = FrameSplitter::default();
        for chunk in stream.chunks(7) {
            s.push(chunk, |f| got.push(f.to_vec()));
        }
        assert_eq!(got, vec![a, b]);
    }

    #[test]
    fn each_frame_is_stamped_big_endian() {
        let mut t = Tlog::new(Vec::new());
        let f = v2(9);
        t.record(Stream::Sent(0), &f, 0x0102_0304_0506_0708)
            .unwrap();
        assert_eq!(&t.out[..8], &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(&t.out[8..], &f[..]);
        assert_eq!(t.frames, 1);
    }
}
