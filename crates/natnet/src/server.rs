//! A small NatNet server **for tests and simulation** (not a Motive replacement).
//!
//! [`TestServer`] owns a command socket. [`TestServer::poll`] handles one incoming datagram:
//! CONNECT → SERVERINFO (and the sender becomes a unicast client), REQUEST_MODELDEF → MODELDEF,
//! KEEPALIVE, DISCONNECT, ECHOREQUEST → ECHORESPONSE, REQUEST `FrameRate` → RESPONSE (f32), other
//! requests → UNRECOGNIZED_REQUEST. [`TestServer::send_frame`] encodes a frame in the configured
//! version (3.x or 4.x) and sends it from the command socket to every unicast client (as Motive
//! does) or, in multicast mode, from a data socket to the group. [`TestServer::serve`] runs both
//! in a loop at a fixed period, for a server thread.

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::error::{DecodeError, EncodeError};
use crate::frame::FrameOfData;
use crate::message::{Message, MessageId, ServerInfo, decode, empty_packet, encode, encode_frame};
use crate::modeldef::ModelDefinitions;
use crate::version::Version;
use crate::{DEFAULT_DATA_PORT, DEFAULT_MULTICAST_GROUP};

/// How the server sends frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServerTransport {
    /// To each connected client's command socket, from the server's command socket.
    Unicast,
    /// To each connected client's command socket, from a data socket bound to
    /// `data_port` on the command socket's address (Motive's stream leaves from its data
    /// port); SERVERINFO announces that port and unicast.
    UnicastFromDataPort {
        /// Port the stream leaves from.
        data_port: u16,
    },
    /// To `group:data_port`, from a data socket bound on the command socket's address.
    Multicast {
        /// Multicast group.
        group: Ipv4Addr,
        /// Destination port.
        data_port: u16,
    },
}

/// Server settings. [`ServerConfig::new`] fills the rest with test defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Command socket address (port 0 = ephemeral; read it back with [`TestServer::command_addr`]).
    pub bind: SocketAddrV4,
    /// NatNet version announced in SERVERINFO and used to encode MODELDEF and frames.
    pub version: Version,
    /// Application name in SERVERINFO.
    pub app_name: String,
    /// Application version in SERVERINFO.
    pub app_version: Version,
    /// High-resolution clock frequency in SERVERINFO (Hz); echo replies count in these ticks.
    pub clock_frequency: u64,
    /// Unicast or multicast frames.
    pub transport: ServerTransport,
    /// Answer to REQUEST_MODELDEF.
    pub models: ModelDefinitions,
    /// Answer to the `FrameRate` request (Hz).
    pub frame_rate: f32,
}

impl ServerConfig {
    /// Unicast, app "hrc-natnet test server" 1.0, 10 MHz clock, no models, 120 Hz.
    pub fn new(bind: SocketAddrV4, version: Version) -> ServerConfig {
        ServerConfig {
            bind,
            version,
            app_name: "hrc-natnet test server".to_owned(),
            app_version: Version::new(1, 0),
            clock_frequency: 10_000_000,
            transport: ServerTransport::Unicast,
            models: ModelDefinitions::default(),
            frame_rate: 120.0,
        }
    }
}

/// What [`TestServer::poll`] handled.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ServerEvent {
    /// CONNECT answered with SERVERINFO; the sender is a client.
    Connected(SocketAddr),
    /// DISCOVERY answered with SERVERINFO.
    Discovered(SocketAddr),
    /// REQUEST_MODELDEF answered with MODELDEF.
    ModelsRequested(SocketAddr),
    /// KEEPALIVE.
    KeepAlive(SocketAddr),
    /// DISCONNECT: the client was removed.
    Disconnected(SocketAddr),
    /// REQUEST answered (RESPONSE or UNRECOGNIZED_REQUEST).
    Request {
        /// Sender.
        from: SocketAddr,
        /// The command string.
        command: String,
    },
    /// ECHOREQUEST answered.
    Echo(SocketAddr),
    /// Another well-formed message, ignored.
    Ignored {
        /// Sender.
        from: SocketAddr,
        /// Its id.
        id: MessageId,
    },
    /// A datagram that did not decode.
    Bad {
        /// Sender.
        from: SocketAddr,
        /// Why.
        error: DecodeError,
    },
}

/// Why the server failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    /// A socket operation failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A message could not be encoded (e.g. a frame that the version cannot carry).
    #[error(transparent)]
    Encode(#[from] EncodeError),
}

fn io_error(context: &'static str) -> impl FnOnce(std::io::Error) -> ServerError {
    move |source| ServerError::Io { context, source }
}

/// Counters kept by the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServerStats {
    /// CONNECTs answered.
    pub connects: u64,
    /// MODELDEFs sent.
    pub model_requests: u64,
    /// KEEPALIVEs received.
    pub keepalives: u64,
    /// Frames sent (one per destination).
    pub frames_sent: u64,
    /// Datagrams that did not decode.
    pub bad_packets: u64,
}

/// A NatNet server for tests and simulation.
#[derive(Debug)]
pub struct TestServer {
    config: ServerConfig,
    command: UdpSocket,
    data: Option<UdpSocket>,
    clients: Vec<SocketAddr>,
    started: Instant,
    stats: ServerStats,
    buf: Vec<u8>,
}

impl TestServer {
    /// Binds the command socket (and, for multicast, a data socket on the same address with
    /// multicast loopback on and TTL 1).
    pub fn bind(config: ServerConfig) -> Result<TestServer, ServerError> {
        config.version.check_encode()?;
        let command = UdpSocket::bind(config.bind).map_err(io_error("bind the command socket"))?;
        let data = match config.transport {
            ServerTransport::Unicast => None,
            ServerTransport::UnicastFromDataPort { data_port } => {
                Some(UdpSocket::bind((*config.bind.ip(), data_port)).map_err(io_error("bind the data socket"))?)
            }
            ServerTransport::Multicast { .. } => {
                let data = UdpSocket::bind((*config.bind.ip(), 0)).map_err(io_error("bind the data socket"))?;
                data.set_multicast_loop_v4(true).map_err(io_error("enable multicast loopback"))?;
                data.set_multicast_ttl_v4(1).map_err(io_error("set the multicast TTL"))?;
                Some(data)
            }
        };
        Ok(TestServer {
            config,
            command,
            data,
            clients: Vec::new(),
            started: Instant::now(),
            stats: ServerStats::default(),
            buf: vec![0u8; 65536],
        })
    }

    /// The bound command address (clients send CONNECT here).
    pub fn command_addr(&self) -> Result<SocketAddr, ServerError> {
        self.command.local_addr().map_err(io_error("read the command socket address"))
    }

    /// The SERVERINFO this server sends.
    pub fn server_info(&self) -> ServerInfo {
        let (multicast, multicast_group, data_port) = match self.config.transport {
            ServerTransport::Unicast => (false, DEFAULT_MULTICAST_GROUP, DEFAULT_DATA_PORT),
            ServerTransport::UnicastFromDataPort { data_port } => (false, DEFAULT_MULTICAST_GROUP, data_port),
            ServerTransport::Multicast { group, data_port } => (true, group, data_port),
        };
        ServerInfo {
            app_name: self.config.app_name.clone(),
            app_version: self.config.app_version,
            natnet_version: self.config.version,
            high_res_clock_frequency: self.config.clock_frequency,
            data_port,
            multicast,
            multicast_group,
        }
    }

    /// The unicast clients (senders of CONNECT not yet disconnected).
    pub fn clients(&self) -> &[SocketAddr] {
        &self.clients
    }

    /// Counters.
    pub fn stats(&self) -> ServerStats {
        self.stats
    }

    /// The configuration.
    pub fn config(&self) -> &ServerConfig {
        &self.config
    }

    /// Replaces the model definitions sent on later REQUEST_MODELDEFs (pair with a frame whose
    /// params have [`crate::FrameParams::MODELS_CHANGED`]).
    pub fn set_models(&mut self, models: ModelDefinitions) {
        self.config.models = models;
    }

    /// Clock ticks since the server started, in [`ServerConfig::clock_frequency`] units.
    pub fn ticks(&self) -> u64 {
        let nanos = self.started.elapsed().as_nanos();
        u64::try_from(nanos * u128::from(self.config.clock_frequency) / 1_000_000_000).unwrap_or(u64::MAX)
    }

    /// Handles at most one incoming datagram, waiting up to `timeout` (at least 1 ms).
    pub fn poll(&mut self, timeout: Duration) -> Result<Option<ServerEvent>, ServerError> {
        self.command
            .set_read_timeout(Some(timeout.max(Duration::from_millis(1))))
            .map_err(io_error("set the socket read timeout"))?;
        let (len, from) = match self.command.recv_from(&mut self.buf) {
            Ok(received) => received,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::ConnectionReset
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                return Ok(None);
            }
            Err(e) => return Err(ServerError::Io { context: "receive", source: e }),
        };
        let message = match decode(&self.buf[..len], self.config.version) {
            Ok(m) => m,
            Err(error) => {
                self.stats.bad_packets += 1;
                return Ok(Some(ServerEvent::Bad { from, error }));
            }
        };
        let version = self.config.version;
        let event = match message {
            Message::Connect(_) => {
                self.reply(&Message::ServerInfo(self.server_info()), from)?;
                if !self.clients.contains(&from) {
                    self.clients.push(from);
                }
                self.stats.connects += 1;
                ServerEvent::Connected(from)
            }
            Message::Discovery(_) => {
                self.reply(&Message::ServerInfo(self.server_info()), from)?;
                ServerEvent::Discovered(from)
            }
            Message::RequestModelDef => {
                let packet = encode(&Message::ModelDef(self.config.models.clone()), version)?;
                self.send(&packet, from, "send MODELDEF")?;
                self.stats.model_requests += 1;
                ServerEvent::ModelsRequested(from)
            }
            Message::KeepAlive => {
                self.stats.keepalives += 1;
                ServerEvent::KeepAlive(from)
            }
            Message::Disconnect => {
                self.clients.retain(|c| *c != from);
                ServerEvent::Disconnected(from)
            }
            Message::Request(command) => {
                if command == "FrameRate" {
                    self.reply(&Message::Response(self.config.frame_rate.to_le_bytes().to_vec()), from)?;
                } else {
                    self.send(&empty_packet(MessageId::UnrecognizedRequest), from, "send UNRECOGNIZED_REQUEST")?;
                }
                ServerEvent::Request { from, command }
            }
            Message::EchoRequest { client_timestamp } => {
                self.reply(&Message::EchoResponse { client_timestamp, server_timestamp: self.ticks() }, from)?;
                ServerEvent::Echo(from)
            }
            other => ServerEvent::Ignored { from, id: other.id() },
        };
        Ok(Some(event))
    }

    fn reply(&self, message: &Message, to: SocketAddr) -> Result<(), ServerError> {
        let packet = encode(message, self.config.version)?;
        self.send(&packet, to, "send a reply")
    }

    fn send(&self, packet: &[u8], to: SocketAddr, context: &'static str) -> Result<(), ServerError> {
        self.command.send_to(packet, to).map_err(io_error(context))?;
        Ok(())
    }

    /// Encodes `frame` in the configured version and sends it (unicast: to every client;
    /// multicast: to the group). Returns the number of destinations.
    pub fn send_frame(&mut self, frame: &FrameOfData) -> Result<usize, ServerError> {
        let packet = encode_frame(frame, self.config.version)?;
        let sent = self.send_raw(&packet)?;
        self.stats.frames_sent += sent as u64;
        Ok(sent)
    }

    /// Sends arbitrary bytes where frames go (for malformed-packet tests). Returns the number of
    /// destinations.
    pub fn send_raw(&mut self, packet: &[u8]) -> Result<usize, ServerError> {
        match (&self.config.transport, &self.data) {
            (ServerTransport::Multicast { group, data_port }, Some(data)) => {
                data.send_to(packet, (*group, *data_port)).map_err(io_error("send to the multicast group"))?;
                Ok(1)
            }
            (ServerTransport::UnicastFromDataPort { .. }, Some(data)) => {
                for client in &self.clients {
                    data.send_to(packet, client).map_err(io_error("send to a client"))?;
                }
                Ok(self.clients.len())
            }
            _ => {
                for client in &self.clients {
                    self.command.send_to(packet, client).map_err(io_error("send to a client"))?;
                }
                Ok(self.clients.len())
            }
        }
    }

    /// Serves until `stop` is set: answers requests and every `period` sends
    /// `next_frame(index)` (index counts frames actually sent, from 0), once there is a
    /// destination (a unicast client, or always for multicast). `None` from `next_frame` sends
    /// nothing that period.
    pub fn serve(
        &mut self,
        period: Duration,
        stop: &AtomicBool,
        mut next_frame: impl FnMut(u64) -> Option<FrameOfData>,
    ) -> Result<(), ServerError> {
        let mut index = 0u64;
        let mut next_send = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            if now >= next_send {
                next_send = crate::client::after(now, period);
                let multicast = matches!(self.config.transport, ServerTransport::Multicast { .. });
                let has_destination = multicast || !self.clients.is_empty();
                if has_destination && let Some(frame) = next_frame(index) {
                    self.send_frame(&frame)?;
                    index += 1;
                }
            }
            self.poll(next_send.saturating_duration_since(Instant::now()).min(Duration::from_millis(20)))?;
        }
        Ok(())
    }
}
