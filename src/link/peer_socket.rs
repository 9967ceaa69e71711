//! A non-blocking byte pipe to one of an autopilot's MAVLink ports, for a loop that has other
//! work (the JSON link's): a TCP client that reconnects whenever the autopilot comes back
//! (ArduPilot SITL's `--serialN tcp:N` ports are servers), or UDP either way round.

use std::io::{self, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

/// Bytes we hold for a peer that reads slowly before we drop them (a second of the side
/// channel is about 2 kB).
const MAX_PENDING: usize = 64 * 1024;
/// Time between connection attempts while the peer is away.
const RETRY: Duration = Duration::from_secs(1);

/// Where the side channel goes, from `--ardupilot-mavlink`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerAddr {
    /// Connect to a TCP server (ArduPilot SITL's SERIAL1 is `tcp:127.0.0.1:5762`).
    Tcp(String),
    /// Bind UDP and answer whoever sent last (ArduPilot `--serial1 udpclient:HOST:PORT`).
    UdpIn(String),
    /// Send to a fixed UDP address (a MAVLink router's UDP server port).
    UdpOut(String),
}

impl PeerAddr {
    /// Parses `tcp:HOST:PORT`, `udpin:HOST:PORT` or `udpout:HOST:PORT`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (kind, addr) = text.split_once(':').ok_or_else(|| {
            format!("`{text}`: expected tcp:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT")
        })?;
        let (_, port) = addr
            .rsplit_once(':')
            .ok_or_else(|| format!("`{text}`: expected HOST:PORT after `{kind}:`"))?;
        port.parse::<u16>()
            .map_err(|_| format!("`{text}`: `{port}` is not a port number"))?;
        match kind {
            "tcp" => Ok(PeerAddr::Tcp(addr.to_string())),
            "udpin" => Ok(PeerAddr::UdpIn(addr.to_string())),
            "udpout" => Ok(PeerAddr::UdpOut(addr.to_string())),
            other => Err(format!(
                "`{text}`: unknown transport `{other}` (expected tcp, udpin or udpout)"
            )),
        }
    }
}

/// What one exchange changed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerEvent {
    None,
    /// Connected (TCP), or heard from a new sender (udpin).
    Connected(String),
    /// The TCP peer went away; we try again every second.
    Disconnected,
}

#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PeerStats {
    pub connects: u64,
    pub disconnects: u64,
    /// Bytes dropped because the peer did not read them.
    pub dropped_bytes: u64,
    pub last_error: Option<String>,
}

enum Inner {
    Tcp {
        addr: String,
        stream: Option<TcpStream>,
        next_attempt: Instant,
    },
    Udp {
        socket: UdpSocket,
        peer: Option<SocketAddr>,
        fixed: bool,
    },
}

pub struct PeerSocket {
    inner: Inner,
    pending: Vec<u8>,
    buf: Vec<u8>,
    pub stats: PeerStats,
}

impl PeerSocket {
    /// Binds a UDP socket now; a TCP client connects at the first exchange.
    pub fn open(addr: &PeerAddr) -> io::Result<Self> {
        let inner = match addr {
            PeerAddr::Tcp(a) => Inner::Tcp {
                addr: a.clone(),
                stream: None,
                next_attempt: Instant::now(),
            },
            PeerAddr::UdpIn(a) => {
                let socket = UdpSocket::bind(a)?;
                socket.set_nonblocking(true)?;
                Inner::Udp {
                    socket,
                    peer: None,
                    fixed: false,
                }
            }
            PeerAddr::UdpOut(a) => {
                let peer = resolve(a)?;
                let local = if peer.ip().is_loopback() {
                    "127.0.0.1:0"
                } else {
                    "0.0.0.0:0"
                };
                let socket = UdpSocket::bind(local)?;
                socket.set_nonblocking(true)?;
                Inner::Udp {
                    socket,
                    peer: Some(peer),
                    fixed: true,
                }
            }
        };
        Ok(Self {
            inner,
            pending: Vec::with_capacity(4096),
            buf: vec![0; 4096],
            stats: PeerStats::default(),
        })
    }

    /// The local end, for messages ("udp 127.0.0.1:14660", "tcp to 127.0.0.1:5762").
    pub fn describe(&self) -> String {
        match &self.inner {
            Inner::Tcp { addr, .. } => format!("tcp to {addr}"),
            Inner::Udp {
                socket,
                fixed,
                peer,
            } => match (fixed, peer, socket.local_addr()) {
                (true, Some(p), _) => format!("udp to {p}"),
                (_, _, Ok(local)) => format!("udp on {local}"),
                _ => "udp".to_string(),
            },
        }
    }

    pub fn connected(&self) -> bool {
        match &self.inner {
            Inner::Tcp { stream, .. } => stream.is_some(),
            Inner::Udp { peer, .. } => peer.is_some(),
        }
    }

    /// Connects if it is time to, appends what arrived to `incoming`, and sends `out` (or
    /// drops it, counted, when there is no peer or it does not read).
    pub fn exchange(&mut self, out: &[u8], incoming: &mut Vec<u8>) -> PeerEvent {
        let mut event = self.connect_if_due();
        match self.read_into(incoming) {
            Ok(Some(e)) => event = e,
            Ok(None) => {}
            Err(e) => event = self.lost(e),
        }
        if let Err(e) = self.write(out) {
            event = self.lost(e);
        }
        event
    }

    fn connect_if_due(&mut self) -> PeerEvent {
        let Inner::Tcp {
            addr,
            stream,
            next_attempt,
        } = &mut self.inner
        else {
            return PeerEvent::None;
        };
        if stream.is_some() || Instant::now() < *next_attempt {
            return PeerEvent::None;
        }
        *next_attempt = Instant::now() + RETRY;
        let attempt = resolve(addr).and_then(|a| {
            let s = TcpStream::connect_timeout(&a, Duration::from_millis(100))?;
            s.set_nonblocking(true)?;
            s.set_nodelay(true)?;
            Ok(s)
        });
        match attempt {
            Ok(s) => {
                *stream = Some(s);
                self.pending.clear();
                self.stats.connects += 1;
                PeerEvent::Connected(addr.clone())
            }
            Err(e) => {
                self.stats.last_error = Some(format!("{addr}: {e}"));
                PeerEvent::None
            }
        }
    }

    fn read_into(&mut self, incoming: &mut Vec<u8>) -> io::Result<Option<PeerEvent>> {
        let mut event = None;
        loop {
            match &mut self.inner {
                Inner::Tcp { stream: None, .. } => return Ok(event),
                Inner::Tcp {
                    stream: Some(s), ..
                } => match s.read(&mut self.buf) {
                    Ok(0) => return Err(ErrorKind::ConnectionReset.into()),
                    Ok(n) => incoming.extend_from_slice(&self.buf[..n]),
                    Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(event),
                    Err(e) if e.kind() == ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                },
                Inner::Udp {
                    socket,
                    peer,
                    fixed,
                } => match socket.recv_from(&mut self.buf) {
                    Ok((n, from)) => {
                        incoming.extend_from_slice(&self.buf[..n]);
                        if !*fixed && *peer != Some(from) {
                            *peer = Some(from);
                            self.stats.connects += 1;
                            event = Some(PeerEvent::Connected(from.to_string()));
                        }
                    }
                    // A UDP socket also reports an earlier datagram's ICMP refusal here:
                    // nobody listening yet is not an error for a datagram link.
                    Err(e)
                        if matches!(
                            e.kind(),
                            ErrorKind::WouldBlock
                                | ErrorKind::ConnectionRefused
                                | ErrorKind::ConnectionReset
                                | ErrorKind::Interrupted
                        ) =>
                    {
                        return Ok(event)
                    }
                    Err(e) => return Err(e),
                },
            }
        }
    }

    fn write(&mut self, out: &[u8]) -> io::Result<()> {
        match &mut self.inner {
            Inner::Tcp { stream: None, .. } | Inner::Udp { peer: None, .. } => {
                self.stats.dropped_bytes += out.len() as u64;
                Ok(())
            }
            Inner::Udp {
                socket,
                peer: Some(p),
                ..
            } => {
                if out.is_empty() {
                    return Ok(());
                }
                match socket.send_to(out, *p) {
                    Ok(_) => Ok(()),
                    Err(e)
                        if matches!(
                            e.kind(),
                            ErrorKind::WouldBlock
                                | ErrorKind::ConnectionRefused
                                | ErrorKind::ConnectionReset
                        ) =>
                    {
                        self.stats.dropped_bytes += out.len() as u64;
                        Ok(())
                    }
                    Err(e) => Err(e),
                }
            }
            Inner::Tcp {
                stream: Some(s), ..
            } => {
                if self.pending.len() + out.len() > MAX_PENDING {
                    self.stats.dropped_bytes += (self.pending.len() + out.len()) as u64;
                    self.pending.clear();
                    return Ok(());
                }
                self.pending.extend_from_slice(out);
                // Whole frames or a remainder kept in order: a partial write never splits
                // a frame from the rest of it.
                while !self.pending.is_empty() {
                    match s.write(&self.pending) {
                        Ok(0) => return Err(ErrorKind::WriteZero.into()),
                        Ok(n) => {
                            self.pending.drain(..n);
                        }
                        Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                        Err(e) if e.kind() == ErrorKind::Interrupted => {}
                        Err(e) => return Err(e),
                    }
                }
                Ok(())
            }
        }
    }

    fn lost(&mut self, e: io::Error) -> PeerEvent {
        self.stats.last_error = Some(e.to_string());
        self.pending.clear();
        match &mut self.inner {
            Inner::Tcp {
                stream,
                next_attempt,
                ..
            } => {
                if stream.take().is_some() {
                    self.stats.disconnects += 1;
                }
                *next_attempt = Instant::now() + RETRY;
                PeerEvent::Disconnected
            }
            Inner::Udp { .. } => PeerEvent::None,
        }
    }
}

fn resolve(addr: &str) -> io::Result<SocketAddr> {
    addr.to_socket_addrs()?
        .next()
        .ok_or_else(|| io::Error::new(ErrorKind::NotFound, format!("{addr}: no address")))
}
