//! Round trips over loopback: the scripted autopilots the bench plays against the links,
//! and the floors they are held against — servers that answer at once with a fixed reply,
//! as `tools/floors/udp_echo.c` does, so that the difference is what the simulator adds.
//! The autopilots' side allocates nothing per frame (its buffers are its own, reused), so a
//! round trip is the socket's cost and the server's.

use crate::link::ardupilot::encode_servo_packet;
use crate::link::mavlink_codec::{MavDecoder, MavEncoder};
use mavlink::dialects::ardupilotmega::*;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// What the UDP floor answers: the fixed ArduPilot-style JSON line of `udp_echo.c`.
pub const FLOOR_REPLY: &str = "\n{\"timestamp\":12.345678,\"imu\":{\"gyro\":[0.001,0.002,0.003],\"accel_body\":[0.01,0.02,-9.81]},\"position\":[1.234,2.345,3.456],\"velocity\":[0.1,0.2,0.3],\"quaternion\":[1,0,0,0]}\n";

/// How long a scripted autopilot waits for a reply before it calls the link dead.
const REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// How often an echo thread looks at its stop flag.
const POLL: Duration = Duration::from_millis(50);

/// A floor server on a thread of its own, answering until dropped.
pub struct Echo {
    pub addr: SocketAddr,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Drop for Echo {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Echo {
    /// The UDP floor: every datagram answered at once with [`FLOOR_REPLY`], on 127.0.0.1
    /// port 0.
    pub fn udp() -> io::Result<Self> {
        let socket = UdpSocket::bind("127.0.0.1:0")?;
        socket.set_read_timeout(Some(POLL))?;
        let addr = socket.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            while !flag.load(Ordering::Relaxed) {
                if let Ok((_, from)) = socket.recv_from(&mut buf) {
                    let _ = socket.send_to(FLOOR_REPLY.as_bytes(), from);
                }
            }
        });
        Ok(Self {
            addr,
            stop,
            handle: Some(handle),
        })
    }

    /// The TCP floor for the MAVLink HIL round trip: one client at a time, whatever it
    /// sends answered at once with one fixed HIL_SENSOR frame, on 127.0.0.1 port 0.
    pub fn tcp_hil_sensor() -> io::Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let mut reply = Vec::new();
        MavEncoder::new(1, 51).encode(
            &MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
                time_usec: 4000,
                zacc: -9.81,
                abs_pressure: 1013.25,
                ..Default::default()
            }),
            &mut reply,
        );
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while !flag.load(Ordering::Relaxed) {
                let Ok((mut stream, _)) = listener.accept() else {
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                };
                let setup = stream
                    .set_nonblocking(false)
                    .and_then(|_| stream.set_nodelay(true))
                    .and_then(|_| stream.set_read_timeout(Some(POLL)));
                if setup.is_err() {
                    continue;
                }
                // The first HIL_SENSOR unasked, as the link's free-run sends one.
                let _ = stream.write_all(&reply);
                while !flag.load(Ordering::Relaxed) {
                    match stream.read(&mut buf) {
                        Ok(0) => break,
                        Ok(_) => {
                            if stream.write_all(&reply).is_err() {
                                break;
                            }
                        }
                        Err(e)
                            if matches!(
                                e.kind(),
                                io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                            ) => {}
                        Err(_) => break,
                    }
                }
            }
        });
        Ok(Self {
            addr,
            stop,
            handle: Some(handle),
        })
    }
}

/// ArduPilot's side of the JSON SITL protocol, as `tools/floors/lockstep_probe.c` plays it:
/// one servo packet, wait for its reply, the next frame.
pub struct ScriptedArduPilot {
    socket: UdpSocket,
    to: SocketAddr,
    packet: Vec<u8>,
    frame: u32,
    reply: [u8; 2048],
    reply_len: usize,
}

impl ScriptedArduPilot {
    /// A client of the link (or the floor) at `to`, sending `pwm` at `frame_rate`.
    pub fn new(to: SocketAddr, frame_rate: u16, pwm: &[u16]) -> io::Result<Self> {
        let socket = UdpSocket::bind("127.0.0.1:0")?;
        socket.set_read_timeout(Some(REPLY_TIMEOUT))?;
        Ok(Self {
            socket,
            to,
            // Encoded once: each frame only changes the frame count (bytes 4..8).
            packet: encode_servo_packet(frame_rate, 0, pwm),
            frame: 0,
            reply: [0; 2048],
            reply_len: 0,
        })
    }

    /// One frame: the servo packet of the next frame count, and its reply (its length).
    pub fn round_trip(&mut self) -> io::Result<usize> {
        self.packet[4..8].copy_from_slice(&self.frame.to_le_bytes());
        self.socket.send_to(&self.packet, self.to)?;
        self.reply_len = self.socket.recv(&mut self.reply)?;
        self.frame = self.frame.wrapping_add(1);
        Ok(self.reply_len)
    }

    /// The last reply.
    pub fn reply(&self) -> &[u8] {
        &self.reply[..self.reply_len]
    }

    /// Frames sent so far.
    pub fn frames(&self) -> u32 {
        self.frame
    }
}

/// PX4's side of simulator_mavlink over TCP, in lockstep: a HEARTBEAT, then each HIL_SENSOR
/// answered with HIL_ACTUATOR_CONTROLS (armed, the lockstep flag set). One round trip is the
/// controls out and the next HIL_SENSOR back; the link's other messages are read past.
pub struct ScriptedPx4 {
    stream: TcpStream,
    decoder: MavDecoder,
    encoder: MavEncoder,
    controls: [f32; 16],
    out: Vec<u8>,
    buf: Vec<u8>,
    sensor_time_us: u64,
    /// Messages read that were not HIL_SENSOR (HIL_GPS, HIL_STATE_QUATERNION, …).
    pub other_messages: u64,
}

impl ScriptedPx4 {
    /// Connects to `addr`, says HEARTBEAT and waits for the first HIL_SENSOR.
    pub fn connect(addr: SocketAddr, controls: [f32; 16]) -> io::Result<Self> {
        Self::connect_signed(addr, controls, None)
    }

    /// The same on a signed link: signs what it sends with `signing` and takes only frames
    /// signed with the same key.
    pub fn connect_signed(
        addr: SocketAddr,
        controls: [f32; 16],
        signing: Option<std::sync::Arc<crate::link::signing::LinkSigning>>,
    ) -> io::Result<Self> {
        let stream = TcpStream::connect(addr)?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(REPLY_TIMEOUT))?;
        let mut px4 = Self {
            stream,
            decoder: MavDecoder::new(),
            encoder: MavEncoder::new(1, 1),
            controls,
            out: Vec::with_capacity(512),
            buf: vec![0; 4096],
            sensor_time_us: 0,
            other_messages: 0,
        };
        crate::link::mavlink_codec::sign_endpoint(&mut px4.encoder, &mut px4.decoder, signing);
        px4.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            ..Default::default()
        }))?;
        px4.next_sensor()?;
        Ok(px4)
    }

    fn send(&mut self, msg: &MavMessage) -> io::Result<()> {
        self.out.clear();
        self.encoder.encode(msg, &mut self.out);
        self.stream.write_all(&self.out)
    }

    /// Reads until the next HIL_SENSOR; its time (µs).
    fn next_sensor(&mut self) -> io::Result<u64> {
        loop {
            while let Some(item) = self.decoder.next_message() {
                match item {
                    Ok((_, MavMessage::HIL_SENSOR(s))) => {
                        self.sensor_time_us = s.time_usec;
                        return Ok(s.time_usec);
                    }
                    Ok(_) => self.other_messages += 1,
                    Err(_) => {}
                }
            }
            let n = self.stream.read(&mut self.buf)?;
            if n == 0 {
                return Err(io::ErrorKind::UnexpectedEof.into());
            }
            self.decoder.push(&self.buf[..n]);
        }
    }

    /// One lockstep frame: the controls for the last HIL_SENSOR, and the next HIL_SENSOR
    /// (its time, µs).
    pub fn round_trip(&mut self) -> io::Result<u64> {
        let msg = MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
            time_usec: self.sensor_time_us,
            flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
            controls: self.controls,
            mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        });
        self.send(&msg)?;
        self.next_sensor()
    }
}
