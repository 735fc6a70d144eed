//! A blocking NatNet client on std UDP sockets.
//!
//! [`NatNetClient::connect`] binds a command socket on the local address (ephemeral port), sends
//! CONNECT to the server's command port, waits for SERVERINFO (the stream's NatNet version and
//! whether frames are multicast), then sends REQUEST_MODELDEF and waits for MODELDEF (rigid body
//! names). [`NatNetClient::recv_frame`] then returns frames:
//!
//! - **multicast**: frames arrive on a data socket bound to the data port with `SO_REUSEADDR`
//!   (Unix; see the crate's `net` module) that joined the group on the local address;
//! - **unicast**: frames arrive on the command socket, and the client sends KEEPALIVE every
//!   [`ClientConfig::keepalive_interval`].
//!
//! Packets that do not decode are counted per [`ErrorKind`] in [`ClientStats`] and never
//! delivered. When a frame says the tracked models changed, MODELDEF is requested again (repeated
//! every [`ClientConfig::model_request_interval`] until a MODELDEF asked for after the change
//! arrives) and the id → name map is replaced when it arrives.

use std::collections::{BTreeMap, VecDeque};
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

use crate::error::{EncodeError, ErrorKind};
use crate::frame::{FrameOfData, decode_frame_payload};
use crate::message::{
    Connect, ConnectionOptions, MessageId, ServerInfo, decode_header, decode_server_info_packet, empty_packet,
    encode_connect, encode_keepalive, encode_request_model_definitions,
};
use crate::modeldef::{ModelDefinitions, decode_model_definitions_payload};
use crate::version::Version;
use crate::{DEFAULT_COMMAND_PORT, DEFAULT_DATA_PORT, DEFAULT_MULTICAST_GROUP};

/// How frames reach the client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// As SERVERINFO says: multicast to its group and data port, or unicast.
    FollowServer,
    /// Unicast: frames on the command socket, keep-alives sent.
    Unicast,
    /// Multicast to this group on [`ClientConfig::data_port`], whatever SERVERINFO says.
    Multicast {
        /// The group to join.
        group: Ipv4Addr,
    },
}

/// Client settings. [`ClientConfig::new`] fills the NatNet defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    /// The server (Motive) address.
    pub server_ip: Ipv4Addr,
    /// Local address to bind and to join multicast on (the interface facing the server).
    pub local_ip: Ipv4Addr,
    /// The server's command port (default 1510).
    pub command_port: u16,
    /// The data port for multicast frames (default 1511); with [`Transport::FollowServer`] the
    /// port from SERVERINFO is used when it is nonzero.
    pub data_port: u16,
    /// How frames arrive (default [`Transport::FollowServer`]).
    pub transport: Transport,
    /// Limit for each of the two connection steps (SERVERINFO, then MODELDEF); default 3 s.
    pub connect_timeout: Duration,
    /// CONNECT and REQUEST_MODELDEF are re-sent at this interval while waiting (default 500 ms).
    pub retry_interval: Duration,
    /// Unicast keep-alive interval (default 1 s).
    pub keepalive_interval: Duration,
    /// Interval between MODELDEF requests after "models changed", until one is answered
    /// (default 1 s).
    pub model_request_interval: Duration,
    /// Name sent in CONNECT (at most 255 bytes; default "hrc-natnet").
    pub client_name: String,
    /// `Some`: send the 4.x CONNECT with this bitstream version (zeros = newest); `None`: the
    /// 264-byte 3.x CONNECT, which every server accepts.
    pub bitstream_version: Option<Version>,
}

impl ClientConfig {
    /// Defaults: ports 1510/1511, [`Transport::FollowServer`], 3 s connect timeout, 1 s keep-alive.
    pub fn new(server_ip: Ipv4Addr, local_ip: Ipv4Addr) -> ClientConfig {
        ClientConfig {
            server_ip,
            local_ip,
            command_port: DEFAULT_COMMAND_PORT,
            data_port: DEFAULT_DATA_PORT,
            transport: Transport::FollowServer,
            connect_timeout: Duration::from_secs(3),
            retry_interval: Duration::from_millis(500),
            keepalive_interval: Duration::from_secs(1),
            model_request_interval: Duration::from_secs(1),
            client_name: "hrc-natnet".to_owned(),
            bitstream_version: None,
        }
    }
}

/// Counters kept by the client.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClientStats {
    /// Frames decoded and delivered (or queued for delivery).
    pub frames: u64,
    /// Datagrams that failed to decode, per [`ErrorKind::index`]; see [`ClientStats::decode_errors`].
    pub decode_errors_by_kind: [u64; ErrorKind::COUNT],
    /// MODELDEF messages applied.
    pub model_updates: u64,
    /// SERVERINFO messages received.
    pub server_infos: u64,
    /// Other well-formed messages (RESPONSE, MESSAGESTRING, …), ignored.
    pub other_messages: u64,
    /// Datagrams on the command socket from another address than the server's, ignored.
    pub foreign_packets: u64,
    /// Frames dropped because the queue of frames received while connecting was full.
    pub frames_dropped: u64,
    /// KEEPALIVE messages sent.
    pub keepalives_sent: u64,
    /// REQUEST_MODELDEF messages sent.
    pub model_requests_sent: u64,
    /// When the last frame was decoded.
    pub last_frame_at: Option<Instant>,
    /// Frame number of the last frame.
    pub last_frame_number: Option<i32>,
}

impl ClientStats {
    /// Decode errors of one kind.
    pub fn decode_errors(&self, kind: ErrorKind) -> u64 {
        self.decode_errors_by_kind[kind.index()]
    }

    /// Decode errors of all kinds.
    pub fn total_decode_errors(&self) -> u64 {
        self.decode_errors_by_kind.iter().sum()
    }
}

/// Why the client failed. Decode errors are not here: they are counted in [`ClientStats`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// A socket operation failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: &'static str,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// The server did not answer in time.
    #[error("no {waiting_for} from the server within {waited:?}")]
    Timeout {
        /// The awaited message.
        waiting_for: &'static str,
        /// How long the client waited.
        waited: Duration,
    },
    /// The server streams a NatNet version this crate does not decode.
    #[error("the server streams NatNet {version}, which is not supported (3.0 to 4.x are)")]
    UnsupportedVersion {
        /// The version in SERVERINFO.
        version: Version,
    },
    /// An outgoing message could not be encoded (e.g. a client name over 255 bytes).
    #[error(transparent)]
    Encode(#[from] EncodeError),
}

fn io_error(context: &'static str) -> impl FnOnce(io::Error) -> ClientError {
    move |source| ClientError::Io { context, source }
}

/// Frames received while waiting for MODELDEF are queued up to this many.
const PENDING_FRAMES: usize = 64;
/// In multicast mode the command socket is checked at least this often.
const MULTICAST_SLICE: Duration = Duration::from_millis(20);
/// Receive buffer: the largest UDP datagram.
const RECV_BUFFER: usize = 65536;

/// A connected NatNet client. Dropping it sends DISCONNECT.
#[derive(Debug)]
pub struct NatNetClient {
    config: ClientConfig,
    server_command: SocketAddr,
    command: UdpSocket,
    /// The multicast data socket, when frames are multicast.
    data: Option<UdpSocket>,
    server_info: ServerInfo,
    version: Version,
    models: ModelDefinitions,
    names: BTreeMap<i32, String>,
    stats: ClientStats,
    pending: VecDeque<FrameOfData>,
    buf: Vec<u8>,
    last_keepalive: Instant,
    last_model_request: Option<Instant>,
    /// Set when a frame said the models changed; cleared by a MODELDEF requested after that.
    models_stale_since: Option<Instant>,
}

/// Which socket a datagram came from.
#[derive(Clone, Copy, PartialEq)]
enum Source {
    Command,
    Data,
}

impl NatNetClient {
    /// Connects: CONNECT → SERVERINFO, then (data socket set up if multicast) REQUEST_MODELDEF →
    /// MODELDEF. Each step waits at most [`ClientConfig::connect_timeout`].
    pub fn connect(config: ClientConfig) -> Result<NatNetClient, ClientError> {
        let command = UdpSocket::bind((config.local_ip, 0)).map_err(io_error("bind the command socket"))?;
        let server_command = SocketAddr::V4(SocketAddrV4::new(config.server_ip, config.command_port));
        let connect = encode_connect(&Connect {
            name: config.client_name.clone(),
            app_version: Version::new(0, 1),
            natnet_version: Version::V4_1,
            options: config
                .bitstream_version
                .map(|bitstream_version| ConnectionOptions { subscribed_data_only: false, bitstream_version }),
        })?;

        let mut buf = vec![0u8; RECV_BUFFER];
        let server_info = wait_for_server_info(&command, server_command, &connect, &config, &mut buf)?;
        let version = server_info.natnet_version;
        if !version.is_supported() {
            return Err(ClientError::UnsupportedVersion { version });
        }

        let multicast = match config.transport {
            Transport::Unicast => None,
            Transport::Multicast { group } => Some((group, config.data_port)),
            Transport::FollowServer if server_info.multicast => {
                let group = if server_info.multicast_group.is_multicast() {
                    server_info.multicast_group
                } else {
                    DEFAULT_MULTICAST_GROUP
                };
                let port = if server_info.data_port != 0 { server_info.data_port } else { config.data_port };
                Some((group, port))
            }
            Transport::FollowServer => None,
        };
        let data = match multicast {
            Some((group, port)) => Some(
                crate::net::bind_multicast_receiver(group, port, config.local_ip)
                    .map_err(io_error("bind and join the multicast data socket"))?,
            ),
            None => None,
        };

        if data.is_some() {
            command.set_nonblocking(true).map_err(io_error("set the command socket non-blocking"))?;
        }

        let mut client = NatNetClient {
            config,
            server_command,
            command,
            data,
            server_info,
            version,
            models: ModelDefinitions::default(),
            names: BTreeMap::new(),
            stats: ClientStats { server_infos: 1, ..ClientStats::default() },
            pending: VecDeque::new(),
            buf,
            last_keepalive: Instant::now(),
            last_model_request: None,
            models_stale_since: None,
        };
        client.wait_for_models()?;
        Ok(client)
    }

    fn wait_for_models(&mut self) -> Result<(), ClientError> {
        let start = Instant::now();
        let deadline = after(start, self.config.connect_timeout);
        let updates = self.stats.model_updates;
        let mut last_sent: Option<Instant> = None;
        while self.stats.model_updates == updates {
            let now = Instant::now();
            if now >= deadline {
                return Err(ClientError::Timeout { waiting_for: "MODELDEF", waited: now - start });
            }
            if last_sent.is_none_or(|t| now - t >= self.config.retry_interval) {
                self.send_model_request()?;
                last_sent = Some(now);
            }
            let slice = (deadline - now).min(self.config.retry_interval);
            if let Some(frame) = self.receive_once(slice)? {
                if self.pending.len() == PENDING_FRAMES {
                    self.pending.pop_front();
                    self.stats.frames_dropped += 1;
                }
                self.pending.push_back(frame);
            }
        }
        Ok(())
    }

    /// Waits up to `timeout` for the next frame. `Ok(None)` on timeout. A zero timeout still
    /// waits up to 1 ms for the sockets.
    pub fn recv_frame(&mut self, timeout: Duration) -> Result<Option<FrameOfData>, ClientError> {
        let deadline = after(Instant::now(), timeout);
        loop {
            if let Some(frame) = self.pending.pop_front() {
                return Ok(Some(frame));
            }
            let now = Instant::now();
            let slice = deadline.saturating_duration_since(now);
            if let Some(frame) = self.receive_once(slice)? {
                return Ok(Some(frame));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    /// One pass: keep-alive if due, then at most one datagram from the frame socket (after
    /// draining the command socket in multicast mode). Waits at most `slice` (at least 1 ms).
    fn receive_once(&mut self, slice: Duration) -> Result<Option<FrameOfData>, ClientError> {
        if self.models_stale_since.is_some()
            && self.last_model_request.is_none_or(|t| t.elapsed() >= self.config.model_request_interval)
        {
            self.send_model_request()?;
        }
        let unicast = self.data.is_none();
        let mut slice = slice.max(Duration::from_millis(1));
        if unicast {
            let interval = self.config.keepalive_interval;
            let mut since = self.last_keepalive.elapsed();
            if since >= interval {
                self.command.send_to(&encode_keepalive(), self.server_command).map_err(io_error("send KEEPALIVE"))?;
                self.stats.keepalives_sent += 1;
                self.last_keepalive = Instant::now();
                since = Duration::ZERO;
            }
            // Wake up in time for the next keep-alive.
            slice = slice.min(interval - since).max(Duration::from_millis(1));
            return self.receive_from(Source::Command, Some(slice));
        }
        // Multicast: replies (MODELDEF, SERVERINFO) come on the command socket.
        while let Some(received) = self.try_receive(Source::Command, None)? {
            if let Some(frame) = received {
                return Ok(Some(frame));
            }
        }
        self.receive_from(Source::Data, Some(slice.min(MULTICAST_SLICE)))
    }

    fn receive_from(&mut self, source: Source, wait: Option<Duration>) -> Result<Option<FrameOfData>, ClientError> {
        Ok(self.try_receive(source, wait)?.flatten())
    }

    /// Receives one datagram: `Ok(None)` if none came (`wait` is `None` only for the
    /// non-blocking command socket in multicast mode),
    /// `Ok(Some(frame_or_none))` after handling one.
    fn try_receive(
        &mut self,
        source: Source,
        wait: Option<Duration>,
    ) -> Result<Option<Option<FrameOfData>>, ClientError> {
        let socket = match (source, &self.data) {
            (Source::Data, Some(data)) => data,
            _ => &self.command,
        };
        // The command socket is non-blocking in multicast mode (set in `connect`), all others
        // block with a read timeout.
        if let Some(d) = wait {
            socket.set_read_timeout(Some(d)).map_err(io_error("set the socket read timeout"))?;
        }
        let (len, from) = match socket.recv_from(&mut self.buf) {
            Ok(received) => received,
            Err(e) if is_no_data(&e) => return Ok(None),
            Err(e) => return Err(ClientError::Io { context: "receive", source: e }),
        };
        Ok(Some(self.handle(source, len, from)))
    }

    fn handle(&mut self, source: Source, len: usize, from: SocketAddr) -> Option<FrameOfData> {
        if source == Source::Command && from.ip() != self.server_command.ip() {
            self.stats.foreign_packets += 1;
            return None;
        }
        let packet = match decode_header(&self.buf[..len]) {
            Ok(p) => p,
            Err(e) => {
                self.count_error(e.kind());
                return None;
            }
        };
        match packet.id {
            MessageId::FrameOfData => match decode_frame_payload(packet.payload, self.version) {
                Ok(frame) => {
                    self.stats.frames += 1;
                    self.stats.last_frame_at = Some(Instant::now());
                    self.stats.last_frame_number = Some(frame.frame_number);
                    if frame.params.models_changed() && self.models_stale_since.is_none() {
                        self.models_stale_since = Some(Instant::now());
                    }
                    Some(frame)
                }
                Err(e) => {
                    self.count_error(e.kind());
                    None
                }
            },
            MessageId::ModelDef => {
                match decode_model_definitions_payload(packet.payload, self.version) {
                    Ok(models) => {
                        // Fresh if asked for after the change was announced.
                        if let (Some(stale), Some(asked)) = (self.models_stale_since, self.last_model_request)
                            && asked >= stale
                        {
                            self.models_stale_since = None;
                        }
                        self.names = models.rigid_body_names();
                        self.models = models;
                        self.stats.model_updates += 1;
                    }
                    Err(e) => self.count_error(e.kind()),
                }
                None
            }
            MessageId::ServerInfo => {
                match decode_server_info_packet(&self.buf[..len]) {
                    Ok(info) => {
                        if info.natnet_version.is_supported() {
                            self.version = info.natnet_version;
                        }
                        self.server_info = info;
                        self.stats.server_infos += 1;
                    }
                    Err(e) => self.count_error(e.kind()),
                }
                None
            }
            _ => {
                self.stats.other_messages += 1;
                None
            }
        }
    }

    fn count_error(&mut self, kind: ErrorKind) {
        self.stats.decode_errors_by_kind[kind.index()] += 1;
    }

    fn send_model_request(&mut self) -> Result<(), ClientError> {
        self.command
            .send_to(&encode_request_model_definitions(), self.server_command)
            .map_err(io_error("send REQUEST_MODELDEF"))?;
        self.stats.model_requests_sent += 1;
        self.last_model_request = Some(Instant::now());
        Ok(())
    }

    /// Asks for MODELDEF again; the answer is applied by a later [`NatNetClient::recv_frame`].
    pub fn request_model_definitions(&mut self) -> Result<(), ClientError> {
        self.send_model_request()
    }

    /// The last SERVERINFO.
    pub fn server_info(&self) -> &ServerInfo {
        &self.server_info
    }

    /// The NatNet version frames are decoded as (from SERVERINFO).
    pub fn version(&self) -> Version {
        self.version
    }

    /// Whether frames arrive by multicast.
    pub fn is_multicast(&self) -> bool {
        self.data.is_some()
    }

    /// The last MODELDEF.
    pub fn models(&self) -> &ModelDefinitions {
        &self.models
    }

    /// The name of a top-level rigid body id, from the last MODELDEF.
    pub fn rigid_body_name(&self, id: i32) -> Option<&str> {
        self.names.get(&id).map(String::as_str)
    }

    /// Rigid body id → name, from the last MODELDEF.
    pub fn rigid_body_names(&self) -> &BTreeMap<i32, String> {
        &self.names
    }

    /// Counters.
    pub fn stats(&self) -> &ClientStats {
        &self.stats
    }

    /// The local address of the command socket (where unicast frames arrive).
    pub fn local_command_addr(&self) -> Result<SocketAddr, ClientError> {
        self.command.local_addr().map_err(io_error("read the command socket address"))
    }

    /// The configuration the client was built with.
    pub fn config(&self) -> &ClientConfig {
        &self.config
    }
}

impl Drop for NatNetClient {
    fn drop(&mut self) {
        // Best effort: a lost DISCONNECT only makes the server time the client out.
        let _ = self.command.send_to(&empty_packet(MessageId::Disconnect), self.server_command);
    }
}

/// `start + d`, saturating at a year for absurd durations (`Instant` addition can overflow).
pub(crate) fn after(start: Instant, d: Duration) -> Instant {
    const FAR: Duration = Duration::from_secs(365 * 24 * 3600);
    start.checked_add(d.min(FAR)).unwrap_or(start)
}

/// No datagram within the wait (`WouldBlock` on Unix, `TimedOut` on Windows), or an ICMP error
/// reported on an unconnected socket (Windows `WSAECONNRESET`), which is not ours to act on.
fn is_no_data(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock
            | io::ErrorKind::TimedOut
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::ConnectionRefused
            | io::ErrorKind::Interrupted
    )
}

fn wait_for_server_info(
    command: &UdpSocket,
    server: SocketAddr,
    connect: &[u8],
    config: &ClientConfig,
    buf: &mut [u8],
) -> Result<ServerInfo, ClientError> {
    let start = Instant::now();
    let deadline = after(start, config.connect_timeout);
    let mut last_sent: Option<Instant> = None;
    loop {
        let now = Instant::now();
        if now >= deadline {
            return Err(ClientError::Timeout { waiting_for: "SERVERINFO", waited: now - start });
        }
        if last_sent.is_none_or(|t| now - t >= config.retry_interval) {
            command.send_to(connect, server).map_err(io_error("send CONNECT"))?;
            last_sent = Some(now);
        }
        let slice = (deadline - now).min(config.retry_interval).max(Duration::from_millis(1));
        command.set_read_timeout(Some(slice)).map_err(io_error("set the socket read timeout"))?;
        let (len, from) = match command.recv_from(buf) {
            Ok(received) => received,
            Err(e) if is_no_data(&e) => continue,
            Err(e) => return Err(ClientError::Io { context: "receive SERVERINFO", source: e }),
        };
        if from.ip() != server.ip() {
            continue;
        }
        // Anything else (e.g. frames of an earlier session) is ignored until SERVERINFO.
        if let Ok(info) = decode_server_info_packet(&buf[..len]) {
            return Ok(info);
        }
    }
}
