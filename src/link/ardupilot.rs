//! ArduPilot's JSON SITL backend (libraries/SITL/SIM_JSON.cpp), as PROTOCOLS.md §1 describes.
//!
//! ArduPilot sends one binary servo packet per physics step and blocks until a JSON reply
//! parses; we answer every packet, once, to its sender. Lockstep is by `frame_count`: equal =
//! duplicate (same reply again, no step), lower = ArduPilot restarted (reset the vehicle), a
//! gap = missed frames (stepped and counted). The physics advances 1/frame_rate per frame.
//!
//! Link faults of the simulation's timeline act on the replies: `link:drop` withholds one
//! (ArduPilot resends the frame after about 1.1 s and is answered as any duplicate),
//! `link:latency` makes it describe the vehicle as it was that long ago, under the current
//! timestamp (see [`LinkImpairment`] for why nothing is held back in lockstep).

use super::channels::{apply_pwm, PwmMapKind, PwmRangeCheck};
use super::ranging::downward_range;
use crate::decimal::{push_fixed, push_micros};
use crate::faults::LinkImpairment;
use crate::sim::{Kinematics, Simulation};
use std::io;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// 16-channel packet: `u16 magic, u16 frame_rate, u32 frame_count, u16 pwm[16]` (40 bytes).
pub const MAGIC_16: u16 = 18458;
/// 32-channel packet (`SERVO_32_ENABLE=1`): the same with `pwm[32]` (72 bytes).
pub const MAGIC_32: u16 = 29569;
/// The simulator's port for instance 0; instance N uses 9002 + 10·N.
pub const DEFAULT_PORT: u16 = 9002;
/// The longest run of missed frames (µs of simulated time) the link steps over; a longer
/// jump in the frame count is not simulated (see [`ArduPilotLink::handle`]).
pub const MAX_FRAME_GAP_US: u64 = 60_000_000;

pub fn port_for_instance(instance: u16) -> u16 {
    DEFAULT_PORT + 10 * instance
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoPacket {
    pub frame_rate: u16,
    pub frame_count: u32,
    /// PWM in µs, 0 = not driven; only the first `channels` are meaningful.
    pub pwm: [u16; 32],
    pub channels: usize,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    #[error("{len} bytes: a servo packet is 40 (16 channels) or 72 (32 channels) bytes")]
    Length { len: usize },
    #[error("{len} bytes with magic {magic}: expected {expected} for this length")]
    Magic {
        len: usize,
        magic: u16,
        expected: u16,
    },
    #[error("frame_rate 0 in frame {frame_count}: cannot step by 1/0 s")]
    ZeroRate { frame_count: u32 },
}

/// Decodes a servo packet (little-endian, packed).
pub fn parse_servo_packet(buf: &[u8]) -> Result<ServoPacket, PacketError> {
    let (channels, expected) = match buf.len() {
        40 => (16, MAGIC_16),
        72 => (32, MAGIC_32),
        len => return Err(PacketError::Length { len }),
    };
    let u16_at = |i: usize| u16::from_le_bytes([buf[i], buf[i + 1]]);
    let magic = u16_at(0);
    if magic != expected {
        return Err(PacketError::Magic {
            len: buf.len(),
            magic,
            expected,
        });
    }
    let frame_rate = u16_at(2);
    let frame_count = u32::from_le_bytes([buf[4], buf[5], buf[6], buf[7]]);
    if frame_rate == 0 {
        return Err(PacketError::ZeroRate { frame_count });
    }
    let mut pwm = [0u16; 32];
    for (i, p) in pwm.iter_mut().enumerate().take(channels) {
        *p = u16_at(8 + 2 * i);
    }
    Ok(ServoPacket {
        frame_rate,
        frame_count,
        pwm,
        channels,
    })
}

/// Encodes a servo packet as ArduPilot does (for tests and tools).
pub fn encode_servo_packet(frame_rate: u16, frame_count: u32, pwm: &[u16]) -> Vec<u8> {
    let (n, magic) = if pwm.len() > 16 {
        (32, MAGIC_32)
    } else {
        (16, MAGIC_16)
    };
    let mut out = Vec::with_capacity(8 + 2 * n);
    out.extend_from_slice(&magic.to_le_bytes());
    out.extend_from_slice(&frame_rate.to_le_bytes());
    out.extend_from_slice(&frame_count.to_le_bytes());
    for i in 0..n {
        out.extend_from_slice(&pwm.get(i).copied().unwrap_or(0).to_le_bytes());
    }
    out
}

/// Writes the state reply, framed `"\n{...}\n"`, compact: no space after a colon (ArduPilot
/// finds keys by substring and reads arrays with sscanf), no key whose name contains another's.
/// The numbers are what `{:.6}` (`{:.9}` for the quaternion) writes, by [`push_fixed`]: the
/// general formatter took 10k instructions a frame, as much as the physics step.
pub fn format_state(out: &mut Vec<u8>, k: &Kinematics, range_m: Option<f64>) {
    out.clear();
    let q = k.attitude.quaternion();
    out.extend_from_slice(b"\n{\"timestamp\":");
    push_micros(out, k.time_us);
    push_array::<6>(out, b",\"imu\":{\"gyro\":", k.rates_body.as_slice());
    push_array::<6>(out, b",\"accel_body\":", k.specific_force_body.as_slice());
    out.push(b'}');
    push_array::<6>(out, b",\"position\":", k.position_ned.as_slice());
    push_array::<6>(out, b",\"velocity\":", k.velocity_ned.as_slice());
    push_array::<9>(out, b",\"quaternion\":", &[q.w, q.i, q.j, q.k]);
    if let Some(r) = range_m {
        out.extend_from_slice(b",\"rng_1\":");
        push_fixed::<3>(out, r);
    }
    out.extend_from_slice(b"}\n");
}

/// `key` and then `[x0,x1,…]` with `DECIMALS` decimals each.
fn push_array<const DECIMALS: usize>(out: &mut Vec<u8>, key: &[u8], xs: &[f64]) {
    out.extend_from_slice(key);
    for (i, x) in xs.iter().enumerate() {
        out.push(if i == 0 { b'[' } else { b',' });
        push_fixed::<DECIMALS>(out, *x);
    }
    out.push(b']');
}

/// What one packet was, for the lockstep bookkeeping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// The first packet of a session: answered with the current state, no step.
    First,
    /// The next frame; `missed` frames were skipped (and stepped over).
    New { missed: u32 },
    /// The same frame again: the same reply, no step.
    Duplicate,
    /// A lower frame count: ArduPilot restarted; the vehicle is back at its initial state.
    Restart,
}

/// Counters shown on the status line.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub frames: u64,
    pub duplicates: u64,
    pub missed: u64,
    pub restarts: u64,
    pub malformed: u64,
    /// Replies withheld by a `link:drop` fault.
    pub dropped: u64,
    pub last_error: Option<String>,
    pub peer: Option<SocketAddr>,
    pub frame_rate: u16,
}

/// The lockstep session, independent of any socket.
#[derive(Debug)]
pub struct ArduPilotLink {
    last_count: Option<u32>,
    /// Time and frame the current frame rate counts from (integer µs stay exact on average:
    /// at 1200 Hz frames alternate 833 and 834 µs).
    base_count: u32,
    base_time_us: u64,
    rate: u16,
    reply: Vec<u8>,
    max_range_m: f64,
    pub stats: LinkStats,
    range_check: PwmRangeCheck,
    /// Something the user should hear about once (a servo range that disagrees with the
    /// map), taken by the caller.
    pub notice: Option<String>,
    impairment: LinkImpairment,
}

impl Default for ArduPilotLink {
    fn default() -> Self {
        Self::new()
    }
}

impl ArduPilotLink {
    pub fn new() -> Self {
        Self {
            last_count: None,
            base_count: 0,
            base_time_us: 0,
            rate: 0,
            reply: Vec::with_capacity(512),
            max_range_m: 50.0,
            stats: LinkStats::default(),
            range_check: PwmRangeCheck::default(),
            notice: None,
            impairment: LinkImpairment::default(),
        }
    }

    fn rebase(&mut self, count: u32, rate: u16, time_us: u64) {
        self.base_count = count;
        self.base_time_us = time_us;
        self.rate = rate;
    }

    /// Handles one datagram from `from`: `None` for a malformed packet (counted and dropped;
    /// the simulation is untouched), else what the packet was and the reply to send to it —
    /// `None` when a `link:drop` fault withholds it (the frame was handled all the same).
    pub fn handle(
        &mut self,
        datagram: &[u8],
        from: SocketAddr,
        sim: &mut Simulation,
    ) -> Option<(Option<&[u8]>, FrameKind)> {
        let packet = match parse_servo_packet(datagram) {
            Ok(p) => p,
            Err(e) => {
                self.stats.malformed += 1;
                self.stats.last_error = Some(format!("packet from {from}: {e}"));
                return None;
            }
        };
        self.stats.peer = Some(from);
        self.stats.frame_rate = packet.frame_rate;
        let count = packet.frame_count;
        let kind = match self.last_count {
            None => FrameKind::First,
            Some(last) if count == last => FrameKind::Duplicate,
            Some(last) if count < last => FrameKind::Restart,
            Some(last) => FrameKind::New {
                missed: count - last - 1,
            },
        };
        match kind {
            FrameKind::Duplicate => {
                self.stats.duplicates += 1;
                return Some((self.reply_unless_dropped(sim), kind));
            }
            FrameKind::Restart => {
                self.stats.restarts += 1;
                sim.reset();
                self.rebase(count, packet.frame_rate, sim.time_us);
            }
            FrameKind::First => self.rebase(count, packet.frame_rate, sim.time_us),
            FrameKind::New { missed } => {
                let last = self.last_count.unwrap_or(count);
                if packet.frame_rate != self.rate {
                    let t = self.frame_time_us(last);
                    self.rebase(last, packet.frame_rate, t);
                }
                let gap_us = u64::from(missed) * 1_000_000 / u64::from(packet.frame_rate.max(1));
                if gap_us > MAX_FRAME_GAP_US {
                    // Not frames ArduPilot skipped (it never jumps ahead) but a stray sender
                    // or a corrupted count: simulating hours of it would stall the link.
                    // One frame's step from here, and say so once.
                    self.rebase(count - 1, packet.frame_rate, sim.time_us);
                    self.notice = Some(format!(
                        "frame count jumped from {last} to {count} ({:.0} s at {} Hz): not simulated; stepping on from here",
                        gap_us as f64 * 1e-6,
                        packet.frame_rate
                    ));
                } else {
                    self.stats.missed += u64::from(missed);
                }
            }
        }
        self.stats.frames += 1;
        self.last_count = Some(count);
        let pwm = &packet.pwm[..packet.channels];
        apply_pwm(sim, PwmMapKind::ArduPilot, 1, pwm);
        if let Some(n) =
            self.range_check
                .observe(&sim.vehicle.ardupilot_channels, 1, pwm, sim.time_us)
        {
            self.notice = Some(n);
        }
        let target = self.frame_time_us(count);
        if target > sim.time_us {
            sim.advance(target - sim.time_us);
        }
        let k = self.impairment.delayed(sim.kinematics(), sim.faults());
        let range = downward_range(&k, sim.vehicle.floor_z(), self.max_range_m);
        format_state(&mut self.reply, &k, range);
        Some((self.reply_unless_dropped(sim), kind))
    }

    fn reply_unless_dropped(&mut self, sim: &Simulation) -> Option<&[u8]> {
        if self.impairment.drop_now(sim.faults()) {
            self.stats.dropped += 1;
            None
        } else {
            Some(&self.reply)
        }
    }

    fn frame_time_us(&self, count: u32) -> u64 {
        let frames = u64::from(count.wrapping_sub(self.base_count));
        self.base_time_us
            + (frames * 1_000_000 + u64::from(self.rate) / 2) / u64::from(self.rate.max(1))
    }
}

/// The link on a UDP socket.
pub struct ArduPilotServer {
    socket: UdpSocket,
    buf: [u8; 1024],
    /// The read timeout last set (setting it costs a system call per packet otherwise).
    timeout: Option<Duration>,
    pub link: ArduPilotLink,
}

impl ArduPilotServer {
    pub fn bind(addr: impl ToSocketAddrs) -> io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        Ok(Self {
            socket,
            buf: [0; 1024],
            timeout: None,
            link: ArduPilotLink::new(),
        })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Waits up to `timeout` for one packet and answers it. Returns what it was, if any.
    pub fn poll(
        &mut self,
        sim: &mut Simulation,
        timeout: Duration,
    ) -> io::Result<Option<FrameKind>> {
        let timeout = timeout.max(Duration::from_micros(1));
        if self.timeout != Some(timeout) {
            self.socket.set_read_timeout(Some(timeout))?;
            self.timeout = Some(timeout);
        }
        let (len, from) = match self.socket.recv_from(&mut self.buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    // A signal (Ctrl-C, which the caller handles) interrupts the wait too.
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) =>
            {
                return Ok(None)
            }
            // A previous reply's ICMP "port unreachable" (the peer went away) is not fatal.
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => return Ok(None),
            Err(e) => return Err(e),
        };
        let datagram = &self.buf[..len];
        match self.link.handle(datagram, from, sim) {
            Some((reply, kind)) => {
                if let Some(reply) = reply {
                    match self.socket.send_to(reply, from) {
                        Ok(_) => {}
                        Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
                        Err(e) => return Err(e),
                    }
                }
                Ok(Some(kind))
            }
            None => Ok(None),
        }
    }

    /// Serves until `stop` is set (checked at least every 50 ms).
    pub fn serve_until(&mut self, sim: &mut Simulation, stop: &AtomicBool) -> io::Result<()> {
        while !stop.load(Ordering::Relaxed) {
            self.poll(sim, Duration::from_millis(50))?;
        }
        Ok(())
    }
}

/// A server for one simulation on a thread of its own, until it is finished (or dropped):
/// what the bench, its benchmarks and the tests play a scripted ArduPilot against.
pub struct ArduPilotThread {
    /// Where it listens.
    pub addr: SocketAddr,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<io::Result<(Simulation, ArduPilotLink)>>>,
}

impl ArduPilotThread {
    /// Binds `addr` (port 0 for a free one) and serves `sim` there.
    pub fn start(mut sim: Simulation, addr: impl ToSocketAddrs) -> io::Result<Self> {
        let mut server = ArduPilotServer::bind(addr)?;
        let addr = server.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            server.serve_until(&mut sim, &flag)?;
            Ok((sim, server.link))
        });
        Ok(Self {
            addr,
            stop,
            handle: Some(handle),
        })
    }

    /// Stops serving (within 50 ms) and hands back the simulation and the link.
    pub fn finish(mut self) -> io::Result<(Simulation, ArduPilotLink)> {
        self.stop.store(true, Ordering::Relaxed);
        let handle = self.handle.take().expect("joined only here");
        handle
            .join()
            .unwrap_or_else(|_| Err(io::Error::other("the ArduPilot server thread panicked")))
    }
}

impl Drop for ArduPilotThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Euler;
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};

    /// The reply as `write!` with `{:.6}` and `{:.9}` wrote it before [`push_fixed`].
    fn formatted(k: &Kinematics, range_m: Option<f64>) -> String {
        let q = k.attitude.quaternion();
        let (g, a, p, v) = (
            &k.rates_body,
            &k.specific_force_body,
            &k.position_ned,
            &k.velocity_ned,
        );
        let mut out = format!(
            "\n{{\"timestamp\":{}.{:06},\"imu\":{{\"gyro\":[{:.6},{:.6},{:.6}],\"accel_body\":[{:.6},{:.6},{:.6}]}},\
             \"position\":[{:.6},{:.6},{:.6}],\"velocity\":[{:.6},{:.6},{:.6}],\"quaternion\":[{:.9},{:.9},{:.9},{:.9}]",
            k.time_us / 1_000_000,
            k.time_us % 1_000_000,
            g.x, g.y, g.z, a.x, a.y, a.z, p.x, p.y, p.z, v.x, v.y, v.z, q.w, q.i, q.j, q.k
        );
        if let Some(r) = range_m {
            out += &format!(",\"rng_1\":{r:.3}");
        }
        out + "}\n"
    }

    #[test]
    fn the_reply_is_what_the_formatter_wrote() {
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let sign = if x & 1 == 0 { 1.0 } else { -1.0 };
            sign * (x >> 11) as f64 / (1u64 << 53) as f64 * 10f64.powi((x % 9) as i32 - 4)
        };
        let mut out = Vec::new();
        for n in 0..20_000u64 {
            let mut v = || Vector3::new(next(), next(), next());
            let (g, a, p, vel) = (v(), v(), v(), v());
            let q = Quaternion::new(next(), next(), next(), next());
            let k = Kinematics {
                time_us: n * 833 + n * n,
                position_ned: p,
                attitude: UnitQuaternion::from_quaternion(q),
                euler: Euler {
                    roll: 0.0,
                    pitch: 0.0,
                    yaw: 0.0,
                },
                velocity_ned: vel,
                velocity_body: vel,
                rates_body: g,
                acceleration_body: a,
                specific_force_body: if n == 7 {
                    Vector3::new(-0.0, f64::NAN, 0.0)
                } else {
                    a
                },
                submerged_fraction: 1.0,
            };
            let range = (n % 3 == 0).then(|| next().abs() * 100.0);
            format_state(&mut out, &k, range);
            assert_eq!(std::str::from_utf8(&out).unwrap(), formatted(&k, range));
        }
    }
}
