//! A non-blocking byte pipe to a MAVLink peer, for a loop that has other work (a link's): a
//! TCP client that reconnects whenever the autopilot comes back (ArduPilot SITL's
//! `--serialN tcp:N` ports are servers), a TCP server for ground stations that connect to us,
//! or UDP either way round. Nothing here blocks: a peer that does not read loses bytes,
//! counted, and the caller never waits for it.

use std::io::{self, ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs, UdpSocket};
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
    /// Listen for TCP clients and serve them all (QGroundControl's TCP link connects).
    TcpIn(String),
}

impl PeerAddr {
    /// Parses `tcp:HOST:PORT`, `udpin:HOST:PORT`, `udpout:HOST:PORT` or `tcpin:HOST:PORT`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (kind, addr) = text.split_once(':').ok_or_else(|| {
            format!("`{text}`: expected tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT or udpout:HOST:PORT")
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
            "tcpin" => Ok(PeerAddr::TcpIn(addr.to_string())),
            other => Err(format!(
                "`{text}`: unknown transport `{other}` (expected tcp, tcpin, udpin or udpout)"
            )),
        }
    }
}

/// What one exchange changed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerEvent {
    None,
    /// Connected (TCP), a client connected (tcpin), or heard from a new sender (udpin).
    Connected(String),
    /// The TCP peer went away (we try again every second), or a tcpin client left.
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
    TcpServer {
        listener: TcpListener,
        clients: Vec<Client>,
    },
}

/// One ground station connected to a tcpin socket, with the bytes it has not read yet.
struct Client {
    stream: TcpStream,
    pending: Vec<u8>,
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
            PeerAddr::TcpIn(a) => {
                let listener = TcpListener::bind(a)?;
                listener.set_nonblocking(true)?;
                Inner::TcpServer {
                    listener,
                    clients: Vec::new(),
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
            Inner::TcpServer { listener, .. } => match listener.local_addr() {
                Ok(local) => format!("tcp on {local}"),
                Err(_) => "tcp server".to_string(),
            },
        }
    }

    /// The socket bound on this machine, if there is one (a TCP client has none): `("udp",
    /// 127.0.0.1:14550)`, for the listening line.
    pub fn local_socket(&self) -> Option<(&'static str, SocketAddr)> {
        match &self.inner {
            Inner::Tcp { .. } => None,
            Inner::Udp { socket, .. } => socket.local_addr().ok().map(|a| ("udp", a)),
            Inner::TcpServer { listener, .. } => listener.local_addr().ok().map(|a| ("tcp", a)),
        }
    }

    pub fn connected(&self) -> bool {
        match &self.inner {
            Inner::Tcp { stream, .. } => stream.is_some(),
            Inner::Udp { peer, .. } => peer.is_some(),
            Inner::TcpServer { clients, .. } => !clients.is_empty(),
        }
    }

    /// Connects if it is time to, appends what arrived to `incoming`, and sends `out` (or
    /// drops it, counted, when there is no peer or it does not read).
    pub fn exchange(&mut self, out: &[u8], incoming: &mut Vec<u8>) -> PeerEvent {
        if let Inner::TcpServer { listener, clients } = &mut self.inner {
            return serve_clients(
                listener,
                clients,
                out,
                incoming,
                &mut self.buf,
                &mut self.stats,
            );
        }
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
                Inner::Tcp { stream: None, .. } | Inner::TcpServer { .. } => return Ok(event),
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
            } => write_stream(s, &mut self.pending, out, &mut self.stats),
            Inner::TcpServer { .. } => Ok(()),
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
            Inner::Udp { .. } | Inner::TcpServer { .. } => PeerEvent::None,
        }
    }
}

/// Queues `out` behind what `s` has not taken yet and writes what it will take now. Whole
/// frames or a remainder kept in order: a partial write never splits a frame from the rest of
/// it. A peer more than MAX_PENDING behind loses its backlog, counted.
fn write_stream(
    s: &mut TcpStream,
    pending: &mut Vec<u8>,
    out: &[u8],
    stats: &mut PeerStats,
) -> io::Result<()> {
    if pending.len() + out.len() > MAX_PENDING {
        stats.dropped_bytes += (pending.len() + out.len()) as u64;
        pending.clear();
        return Ok(());
    }
    pending.extend_from_slice(out);
    while !pending.is_empty() {
        match s.write(pending) {
            Ok(0) => return Err(ErrorKind::WriteZero.into()),
            Ok(n) => {
                pending.drain(..n);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// A tcpin socket's exchange: accept who is waiting, read from and write to every client,
/// forget those that left.
fn serve_clients(
    listener: &TcpListener,
    clients: &mut Vec<Client>,
    out: &[u8],
    incoming: &mut Vec<u8>,
    buf: &mut [u8],
    stats: &mut PeerStats,
) -> PeerEvent {
    let mut event = PeerEvent::None;
    while let Ok((stream, from)) = listener.accept() {
        if stream.set_nonblocking(true).is_ok() {
            let _ = stream.set_nodelay(true);
            clients.push(Client {
                stream,
                pending: Vec::with_capacity(4096),
            });
            stats.connects += 1;
            event = PeerEvent::Connected(from.to_string());
        }
    }
    let before = clients.len();
    clients.retain_mut(|c| {
        let alive = loop {
            match c.stream.read(buf) {
                Ok(0) => break false,
                Ok(n) => incoming.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break true,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => {
                    stats.last_error = Some(e.to_string());
                    break false;
                }
            }
        };
        alive
            && write_stream(&mut c.stream, &mut c.pending, out, stats)
                .map_err(|e| stats.last_error = Some(e.to_string()))
                .is_ok()
    });
    if clients.is_empty() && !out.is_empty() {
        stats.dropped_bytes += out.len() as u64;
    }
    if clients.len() < before {
        stats.disconnects += (before - clients.len()) as u64;
        if event == PeerEvent::None {
            event = PeerEvent::Disconnected;
        }
    }
    event
}

fn resolve(addr: &str) -> io::Result<SocketAddr> {
    addr.to_socket_addrs()?
        .next()
        .ok_or_else(|| io::Error::new(ErrorKind::NotFound, format!("{addr}: no address")))
}
