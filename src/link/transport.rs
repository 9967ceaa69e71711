//! Byte transports for MAVLink: a TCP server (PX4 SITL connects to it), UDP in either
//! direction, and a serial port (HITL). Async on tokio; the serial port, which is blocking,
//! is read on its own thread.

use std::io;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::mpsc;
use tokio::time::Instant;

/// Where a MAVLink link goes, from `--link mavlink:KIND:…`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSpec {
    /// Listen on TCP; one client at a time, a reconnecting one accepted (PX4 SITL: 4560).
    TcpIn(String),
    /// Bind UDP and answer whoever last sent to us.
    UdpIn(String),
    /// Send to a fixed UDP address (PX4's legacy UDP 14560: the simulator sends first).
    UdpOut(String),
    /// A serial device and baud rate (HITL).
    Serial { path: String, baud: u32 },
}

impl LinkSpec {
    /// Parses `mavlink:tcpin:HOST:PORT`, `mavlink:udpin:HOST:PORT`, `mavlink:udpout:HOST:PORT`
    /// or `mavlink:serial:DEVICE:BAUD`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let rest = text
            .strip_prefix("mavlink:")
            .ok_or_else(|| format!("`{text}`: a MAVLink link starts with `mavlink:`"))?;
        let (kind, addr) = rest
            .split_once(':')
            .ok_or_else(|| format!("`{text}`: expected mavlink:KIND:ADDRESS"))?;
        let host_port = |a: &str| -> Result<String, String> {
            let (_, port) = a
                .rsplit_once(':')
                .ok_or_else(|| format!("`{text}`: expected HOST:PORT after `{kind}:`"))?;
            port.parse::<u16>()
                .map_err(|_| format!("`{text}`: `{port}` is not a port number"))?;
            Ok(a.to_string())
        };
        match kind {
            "tcpin" => Ok(LinkSpec::TcpIn(host_port(addr)?)),
            "udpin" => Ok(LinkSpec::UdpIn(host_port(addr)?)),
            "udpout" => Ok(LinkSpec::UdpOut(host_port(addr)?)),
            "serial" => {
                let (path, baud) = addr
                    .rsplit_once(':')
                    .ok_or_else(|| format!("`{text}`: expected serial:DEVICE:BAUD"))?;
                let baud = baud
                    .parse::<u32>()
                    .map_err(|_| format!("`{text}`: `{baud}` is not a baud rate"))?;
                Ok(LinkSpec::Serial {
                    path: path.to_string(),
                    baud,
                })
            }
            other => Err(format!(
                "`{text}`: unknown transport `{other}` (expected tcpin, udpin, udpout or serial)"
            )),
        }
    }
}

/// What one receive produced.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Received {
    /// `len` bytes in the buffer (possibly 0), and the peer's address if it is a new one
    /// (a TCP client connected, or UDP heard from someone new).
    Data {
        len: usize,
        new_peer: Option<String>,
    },
    Timeout,
    /// The peer went away (TCP closed); waiting for another.
    Disconnected,
}

pub enum Transport {
    TcpIn {
        listener: TcpListener,
        stream: Option<TcpStream>,
    },
    Udp {
        socket: UdpSocket,
        peer: Option<SocketAddr>,
        /// udpout: the peer is fixed; udpin: it follows the last sender.
        fixed: bool,
    },
    Serial {
        rx: mpsc::Receiver<Vec<u8>>,
        pending: Vec<u8>,
        port: Box<dyn serialport::SerialPort>,
        name: String,
    },
}

impl Transport {
    pub async fn open(spec: &LinkSpec) -> io::Result<Self> {
        match spec {
            LinkSpec::TcpIn(addr) => Ok(Transport::TcpIn {
                listener: TcpListener::bind(addr).await?,
                stream: None,
            }),
            LinkSpec::UdpIn(addr) => Ok(Transport::Udp {
                socket: UdpSocket::bind(addr).await?,
                peer: None,
                fixed: false,
            }),
            LinkSpec::UdpOut(addr) => {
                let peer = tokio::net::lookup_host(addr).await?.next().ok_or_else(|| {
                    io::Error::new(io::ErrorKind::NotFound, format!("{addr}: no address"))
                })?;
                let local = if peer.ip().is_loopback() {
                    "127.0.0.1:0"
                } else {
                    "0.0.0.0:0"
                };
                Ok(Transport::Udp {
                    socket: UdpSocket::bind(local).await?,
                    peer: Some(peer),
                    fixed: true,
                })
            }
            LinkSpec::Serial { path, baud } => {
                let port = serialport::new(path, *baud)
                    .timeout(Duration::from_millis(20))
                    .open()
                    .map_err(|e| io::Error::other(format!("{path}: {e}")))?;
                let mut reader = port
                    .try_clone()
                    .map_err(|e| io::Error::other(format!("{path}: {e}")))?;
                let (tx, rx) = mpsc::channel(256);
                std::thread::spawn(move || {
                    let mut buf = [0u8; 1024];
                    loop {
                        match reader.read(&mut buf) {
                            Ok(0) => {}
                            Ok(n) => {
                                if tx.blocking_send(buf[..n].to_vec()).is_err() {
                                    return;
                                }
                            }
                            Err(e) if e.kind() == io::ErrorKind::TimedOut => {
                                if tx.is_closed() {
                                    return;
                                }
                            }
                            Err(_) => return,
                        }
                    }
                });
                Ok(Transport::Serial {
                    rx,
                    pending: Vec::new(),
                    port,
                    name: path.clone(),
                })
            }
        }
    }

    pub fn local_addr(&self) -> Option<SocketAddr> {
        match self {
            Transport::TcpIn { listener, .. } => listener.local_addr().ok(),
            Transport::Udp { socket, .. } => socket.local_addr().ok(),
            Transport::Serial { .. } => None,
        }
    }

    /// The socket bound on this machine (`("tcp", 127.0.0.1:4560)`), for the listening line;
    /// a serial port has none.
    pub fn local_socket(&self) -> Option<(&'static str, SocketAddr)> {
        let kind = match self {
            Transport::TcpIn { .. } => "tcp",
            Transport::Udp { .. } => "udp",
            Transport::Serial { .. } => return None,
        };
        self.local_addr().map(|a| (kind, a))
    }

    /// Whether there is someone to send to.
    pub fn has_peer(&self) -> bool {
        match self {
            Transport::TcpIn { stream, .. } => stream.is_some(),
            Transport::Udp { peer, .. } => peer.is_some(),
            Transport::Serial { .. } => true,
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Transport::TcpIn { listener, .. } => format!(
                "TCP {}",
                listener
                    .local_addr()
                    .map(|a| a.to_string())
                    .unwrap_or_default()
            ),
            Transport::Udp {
                socket,
                fixed,
                peer,
            } => match (fixed, peer) {
                (true, Some(p)) => format!("UDP to {p}"),
                _ => format!(
                    "UDP {}",
                    socket
                        .local_addr()
                        .map(|a| a.to_string())
                        .unwrap_or_default()
                ),
            },
            Transport::Serial { name, .. } => format!("serial {name}"),
        }
    }

    /// Sends all of `bytes` to the peer. A peer that has gone away is forgotten (TCP) and
    /// reported as `Ok(false)`.
    pub async fn send(&mut self, bytes: &[u8]) -> io::Result<bool> {
        match self {
            Transport::TcpIn { stream, .. } => match stream {
                None => Ok(false),
                Some(s) => match s.write_all(bytes).await {
                    Ok(()) => Ok(true),
                    Err(_) => {
                        *stream = None;
                        Ok(false)
                    }
                },
            },
            Transport::Udp { socket, peer, .. } => match peer {
                None => Ok(false),
                Some(p) => match socket.send_to(bytes, *p).await {
                    Ok(_) => Ok(true),
                    // ICMP port unreachable from an earlier datagram: the peer is not up yet.
                    Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(false),
                    Err(e) => Err(e),
                },
            },
            Transport::Serial { port, .. } => {
                use std::io::Write;
                port.write_all(bytes)?;
                Ok(true)
            }
        }
    }

    /// Waits until `deadline` for bytes (or a connection) into `buf`.
    pub async fn recv(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<Received> {
        match self {
            Transport::TcpIn { listener, stream } => match stream {
                None => match tokio::time::timeout_at(deadline, listener.accept()).await {
                    Err(_) => Ok(Received::Timeout),
                    Ok(Ok((s, addr))) => {
                        s.set_nodelay(true)?;
                        *stream = Some(s);
                        Ok(Received::Data {
                            len: 0,
                            new_peer: Some(addr.to_string()),
                        })
                    }
                    Ok(Err(e)) => Err(e),
                },
                Some(s) => match tokio::time::timeout_at(deadline, s.read(buf)).await {
                    Err(_) => Ok(Received::Timeout),
                    Ok(Ok(0)) | Ok(Err(_)) => {
                        *stream = None;
                        Ok(Received::Disconnected)
                    }
                    Ok(Ok(n)) => Ok(Received::Data {
                        len: n,
                        new_peer: None,
                    }),
                },
            },
            Transport::Udp {
                socket,
                peer,
                fixed,
            } => match tokio::time::timeout_at(deadline, socket.recv_from(buf)).await {
                Err(_) => Ok(Received::Timeout),
                Ok(Ok((n, from))) => {
                    let new_peer = (!*fixed && *peer != Some(from)).then(|| from.to_string());
                    if new_peer.is_some() {
                        *peer = Some(from);
                    }
                    Ok(Received::Data { len: n, new_peer })
                }
                Ok(Err(e)) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(Received::Timeout),
                Ok(Err(e)) => Err(e),
            },
            Transport::Serial { rx, pending, .. } => {
                if pending.is_empty() {
                    match tokio::time::timeout_at(deadline, rx.recv()).await {
                        Err(_) => return Ok(Received::Timeout),
                        Ok(None) => {
                            return Err(io::Error::new(
                                io::ErrorKind::BrokenPipe,
                                "serial port closed",
                            ))
                        }
                        Ok(Some(chunk)) => *pending = chunk,
                    }
                }
                let n = pending.len().min(buf.len());
                buf[..n].copy_from_slice(&pending[..n]);
                pending.drain(..n);
                Ok(Received::Data {
                    len: n,
                    new_peer: None,
                })
            }
        }
    }
}
