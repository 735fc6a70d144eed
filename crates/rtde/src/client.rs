//! A blocking RTDE client over `std::net`, with a timeout on every call.
//!
//! [`RtdeClient::connect`] negotiates protocol v2 and falls back to v1. Setups return
//! typed recipes; `NOT_FOUND` / `IN_USE` answers become [`ClientError::NotFound`] /
//! [`ClientError::InUse`] naming the field. Text messages and data packages may arrive
//! at any time, also while a setup reply is awaited: they are kept (up to
//! [`MAX_PENDING`], oldest data dropped first) and returned by [`RtdeClient::recv`].
//! Packages that cannot be decoded are skipped and counted by kind
//! ([`RtdeClient::decode_errors`]); only a stream that can no longer be framed fails.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use crate::codec::{
    ClientMessage, ControllerMessage, ControllerVersion, PackageType, ProtocolVersion, RawData, SetupSlot, TextMessage,
};
use crate::error::{CodecError, DecodeCounters};
use crate::framer::{Framer, Sender};
use crate::recipe::Recipe;
use crate::types::Value;

/// The RTDE port of a UR controller.
pub const RTDE_PORT: u16 = 30004;
/// Highest output frequency of an e-Series controller \[Hz\].
pub const MAX_FREQUENCY_HZ: f64 = 500.0;
/// Packages kept for [`RtdeClient::recv`] while waiting for a reply or not reading.
pub const MAX_PENDING: usize = 256;

/// Why a client call failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// The socket failed.
    #[error("RTDE socket error: {0}")]
    Io(#[from] io::Error),
    /// Nothing (or not the awaited reply) arrived in time.
    #[error("timed out waiting for {waiting_for}")]
    Timeout {
        /// What was awaited.
        waiting_for: &'static str,
    },
    /// The controller closed the connection.
    #[error("the controller closed the connection")]
    Closed,
    /// The byte stream broke (fatal framing error) or a request could not be encoded.
    #[error("RTDE codec error: {0}")]
    Codec(#[from] CodecError),
    /// The controller accepted neither protocol v2 nor v1.
    #[error("the controller refused protocol versions 2 and 1")]
    ProtocolRefused,
    /// The controller has no variable of this name (`NOT_FOUND`).
    #[error("the controller does not know the variable {0:?} (NOT_FOUND)")]
    NotFound(String),
    /// This input is held by a fieldbus or another client (`IN_USE`).
    #[error("the input {0:?} is in use by a fieldbus or another RTDE client (IN_USE)")]
    InUse(String),
    /// The controller refused the request without naming a field (id 0, `S`/`P` answered 0).
    #[error("the controller refused the {request} request")]
    Rejected {
        /// Which request.
        request: &'static str,
    },
    /// An output frequency outside 0 < f ≤ 500 Hz.
    #[error("output frequency {0} Hz is outside 0 < f <= 500 Hz")]
    InvalidFrequency(f64),
}

/// The variant of a [`ClientError`] without its data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ClientErrorKind {
    /// [`ClientError::Io`].
    Io,
    /// [`ClientError::Timeout`].
    Timeout,
    /// [`ClientError::Closed`].
    Closed,
    /// [`ClientError::Codec`].
    Codec,
    /// [`ClientError::ProtocolRefused`].
    ProtocolRefused,
    /// [`ClientError::NotFound`].
    NotFound,
    /// [`ClientError::InUse`].
    InUse,
    /// [`ClientError::Rejected`].
    Rejected,
    /// [`ClientError::InvalidFrequency`].
    InvalidFrequency,
}

impl ClientError {
    /// The variant without its data.
    pub fn kind(&self) -> ClientErrorKind {
        match self {
            ClientError::Io(_) => ClientErrorKind::Io,
            ClientError::Timeout { .. } => ClientErrorKind::Timeout,
            ClientError::Closed => ClientErrorKind::Closed,
            ClientError::Codec(_) => ClientErrorKind::Codec,
            ClientError::ProtocolRefused => ClientErrorKind::ProtocolRefused,
            ClientError::NotFound(_) => ClientErrorKind::NotFound,
            ClientError::InUse(_) => ClientErrorKind::InUse,
            ClientError::Rejected { .. } => ClientErrorKind::Rejected,
            ClientError::InvalidFrequency(_) => ClientErrorKind::InvalidFrequency,
        }
    }
}

/// The accepted output recipe and the frequency it streams at.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputRecipe {
    recipe: Recipe,
    frequency: f64,
}

impl OutputRecipe {
    /// The recipe (names, types, id).
    pub fn recipe(&self) -> &Recipe {
        &self.recipe
    }

    /// The requested frequency \[Hz\] (125 under protocol v1).
    pub fn frequency(&self) -> f64 {
        self.frequency
    }

    /// The value of field `name` in a data package of this recipe.
    pub fn value<'a>(&self, package: &'a DataPackage, name: &str) -> Option<&'a Value> {
        self.recipe.index_of(name).and_then(|i| package.values.get(i))
    }
}

/// An accepted input recipe, to [`send`](RtdeClient::send) values with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputRecipe {
    recipe: Recipe,
}

impl InputRecipe {
    /// The recipe (names, types, id).
    pub fn recipe(&self) -> &Recipe {
        &self.recipe
    }
}

/// A decoded output data package.
#[derive(Debug, Clone, PartialEq)]
pub struct DataPackage {
    /// The recipe id (`None` under protocol v1).
    pub recipe_id: Option<u8>,
    /// The values in recipe order.
    pub values: Vec<Value>,
}

/// What [`RtdeClient::recv`] returns.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// An output data package.
    Data(DataPackage),
    /// A text message from the controller.
    Text(TextMessage),
}

/// A connection to an RTDE controller (or to [`RtdeServer`](crate::server::RtdeServer)).
#[derive(Debug)]
pub struct RtdeClient {
    stream: TcpStream,
    framer: Framer,
    version: ProtocolVersion,
    timeout: Duration,
    output: Option<OutputRecipe>,
    pending: VecDeque<Received>,
    pending_dropped: u64,
    unexpected: u64,
    decode_errors: DecodeCounters,
    read_buf: Vec<u8>,
    write_buf: Vec<u8>,
}

impl RtdeClient {
    /// Connects and negotiates protocol v2, falling back to v1. `timeout` bounds the TCP
    /// connect and each later request–reply exchange.
    pub fn connect(addr: impl ToSocketAddrs, timeout: Duration) -> Result<RtdeClient, ClientError> {
        RtdeClient::connect_with_version(addr, timeout, ProtocolVersion::V2)
    }

    /// As [`connect`](Self::connect), asking first for `highest` (v1 asks only for v1).
    pub fn connect_with_version(
        addr: impl ToSocketAddrs,
        timeout: Duration,
        highest: ProtocolVersion,
    ) -> Result<RtdeClient, ClientError> {
        let timeout = timeout.max(Duration::from_millis(1));
        let mut last_err = None;
        let mut stream = None;
        for a in addr.to_socket_addrs()? {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(s) => {
                    stream = Some(s);
                    break;
                }
                Err(e) => last_err = Some(e),
            }
        }
        let stream = match (stream, last_err) {
            (Some(s), _) => s,
            (None, Some(e)) => return Err(ClientError::Io(e)),
            (None, None) => {
                return Err(ClientError::Io(io::Error::new(io::ErrorKind::InvalidInput, "no address to connect to")));
            }
        };
        stream.set_nodelay(true)?;
        stream.set_write_timeout(Some(timeout))?;
        let mut client = RtdeClient {
            stream,
            framer: Framer::new(Sender::Controller),
            version: ProtocolVersion::V1,
            timeout,
            output: None,
            pending: VecDeque::new(),
            pending_dropped: 0,
            unexpected: 0,
            decode_errors: DecodeCounters::default(),
            read_buf: vec![0; 16 * 1024],
            write_buf: Vec::new(),
        };
        let candidates: &[ProtocolVersion] = match highest {
            ProtocolVersion::V2 => &[ProtocolVersion::V2, ProtocolVersion::V1],
            ProtocolVersion::V1 => &[ProtocolVersion::V1],
        };
        for v in candidates {
            if client.request_protocol(*v)? {
                client.version = *v;
                client.framer.set_protocol_version(*v);
                return Ok(client);
            }
        }
        Err(ClientError::ProtocolRefused)
    }

    /// The negotiated protocol version.
    pub fn protocol_version(&self) -> ProtocolVersion {
        self.version
    }

    /// The timeout of request–reply exchanges.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Sets the timeout of request–reply exchanges (at least 1 ms).
    pub fn set_timeout(&mut self, timeout: Duration) -> Result<(), ClientError> {
        self.timeout = timeout.max(Duration::from_millis(1));
        self.stream.set_write_timeout(Some(self.timeout))?;
        Ok(())
    }

    /// The controller's address.
    pub fn peer_addr(&self) -> Result<SocketAddr, ClientError> {
        Ok(self.stream.peer_addr()?)
    }

    /// This end's address.
    pub fn local_addr(&self) -> Result<SocketAddr, ClientError> {
        Ok(self.stream.local_addr()?)
    }

    /// Asks for the controller version (`v`).
    pub fn controller_version(&mut self) -> Result<ControllerVersion, ClientError> {
        self.send_message(&ClientMessage::GetUrControlVersion)?;
        match self.await_reply(PackageType::GetUrControlVersion, "the controller version")? {
            ControllerMessage::UrControlVersion(v) => Ok(v),
            _ => Err(ClientError::Timeout { waiting_for: "the controller version" }),
        }
    }

    /// Sets up the output recipe (replacing any earlier one) at `frequency` Hz
    /// (0 < f ≤ 500; ignored under v1, which streams at 125 Hz).
    pub fn setup_outputs(&mut self, frequency: f64, names: &[&str]) -> Result<OutputRecipe, ClientError> {
        if !(frequency.is_finite() && frequency > 0.0 && frequency <= MAX_FREQUENCY_HZ) {
            return Err(ClientError::InvalidFrequency(frequency));
        }
        let names: Vec<String> = names.iter().map(|n| (*n).to_owned()).collect();
        let v2 = self.version == ProtocolVersion::V2;
        self.send_message(&ClientMessage::SetupOutputs { frequency: v2.then_some(frequency), names: names.clone() })?;
        let (recipe_id, slots) = match self.await_reply(PackageType::SetupOutputs, "the output setup reply")? {
            ControllerMessage::SetupOutputsReply { recipe_id, slots } => (recipe_id, slots),
            _ => return Err(ClientError::Timeout { waiting_for: "the output setup reply" }),
        };
        let recipe = recipe_from_reply(recipe_id, &names, &slots, "output setup")?;
        self.framer.clear_data_lens();
        self.framer.set_data_len(recipe.id(), recipe.data_len());
        let output = OutputRecipe { recipe, frequency: if v2 { frequency } else { 125.0 } };
        self.output = Some(output.clone());
        Ok(output)
    }

    /// Sets up one more input recipe.
    pub fn setup_inputs(&mut self, names: &[&str]) -> Result<InputRecipe, ClientError> {
        let names: Vec<String> = names.iter().map(|n| (*n).to_owned()).collect();
        self.send_message(&ClientMessage::SetupInputs { names: names.clone() })?;
        let (recipe_id, slots) = match self.await_reply(PackageType::SetupInputs, "the input setup reply")? {
            ControllerMessage::SetupInputsReply { recipe_id, slots } => (recipe_id, slots),
            _ => return Err(ClientError::Timeout { waiting_for: "the input setup reply" }),
        };
        let id = (self.version == ProtocolVersion::V2).then_some(recipe_id);
        if recipe_id == 0 {
            // Name the refused field if there is one, else a plain refusal.
            recipe_from_reply(Some(0), &names, &slots, "input setup")?;
            return Err(ClientError::Rejected { request: "input setup" });
        }
        let recipe = recipe_from_reply(id, &names, &slots, "input setup")?;
        Ok(InputRecipe { recipe })
    }

    /// Starts streaming (`S`).
    pub fn start(&mut self) -> Result<(), ClientError> {
        self.send_message(&ClientMessage::Start)?;
        match self.await_reply(PackageType::Start, "the start reply")? {
            ControllerMessage::StartReply { accepted: true } => Ok(()),
            _ => Err(ClientError::Rejected { request: "start" }),
        }
    }

    /// Pauses streaming (`P`). Data packages already in flight may still arrive.
    pub fn pause(&mut self) -> Result<(), ClientError> {
        self.send_message(&ClientMessage::Pause)?;
        match self.await_reply(PackageType::Pause, "the pause reply")? {
            ControllerMessage::PauseReply { accepted: true } => Ok(()),
            _ => Err(ClientError::Rejected { request: "pause" }),
        }
    }

    /// The next data package or text message, waiting at most `timeout`.
    pub fn recv(&mut self, timeout: Duration) -> Result<Received, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(r) = self.pending.pop_front() {
                return Ok(r);
            }
            self.drain_frames(None)?;
            if let Some(r) = self.pending.pop_front() {
                return Ok(r);
            }
            self.read_more(deadline, "a data package or text message")?;
        }
    }

    /// What has already arrived, without waiting: a buffered data package or text
    /// message, or `None` when nothing more is readable now (to catch up with a backlog
    /// and keep only the newest state).
    pub fn try_recv(&mut self) -> Result<Option<Received>, ClientError> {
        if let Some(r) = self.pending.pop_front() {
            return Ok(Some(r));
        }
        self.drain_frames(None)?;
        if let Some(r) = self.pending.pop_front() {
            return Ok(Some(r));
        }
        self.stream.set_nonblocking(true)?;
        let read = self.stream.read(&mut self.read_buf);
        self.stream.set_nonblocking(false)?;
        match read {
            Ok(0) => Err(ClientError::Closed),
            Ok(n) => {
                self.framer.push(self.read_buf.get(..n).unwrap_or(&[]));
                self.drain_frames(None)?;
                Ok(self.pending.pop_front())
            }
            Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted) => Ok(None),
            Err(e) => Err(ClientError::Io(e)),
        }
    }

    /// The next data package, skipping text messages, waiting at most `timeout`.
    pub fn recv_data(&mut self, timeout: Duration) -> Result<DataPackage, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if let Received::Data(d) = self.recv(left)? {
                return Ok(d);
            }
        }
    }

    /// Sends input values for `recipe` (types must match the recipe).
    pub fn send(&mut self, recipe: &InputRecipe, values: &[Value]) -> Result<(), ClientError> {
        self.write_buf.clear();
        recipe.recipe.encode(values, &mut self.write_buf)?;
        self.stream.write_all(&self.write_buf)?;
        Ok(())
    }

    /// Sends a text message (v2: message and source at most 255 bytes each).
    pub fn send_text(&mut self, message: &TextMessage) -> Result<(), ClientError> {
        self.send_message(&ClientMessage::Text(message.clone()))
    }

    /// The current output recipe.
    pub fn output_recipe(&self) -> Option<&OutputRecipe> {
        self.output.as_ref()
    }

    /// Undecodable packages received so far, by kind.
    pub fn decode_errors(&self) -> &DecodeCounters {
        &self.decode_errors
    }

    /// Data packages dropped because more than [`MAX_PENDING`] were waiting.
    pub fn pending_dropped(&self) -> u64 {
        self.pending_dropped
    }

    /// Replies that arrived when none of their type was awaited (ignored).
    pub fn unexpected_replies(&self) -> u64 {
        self.unexpected
    }

    /// Closes the connection.
    pub fn close(self) {
        let _ = self.stream.shutdown(Shutdown::Both);
    }

    fn request_protocol(&mut self, v: ProtocolVersion) -> Result<bool, ClientError> {
        self.send_message(&ClientMessage::RequestProtocolVersion(v.number()))?;
        match self.await_reply(PackageType::RequestProtocolVersion, "the protocol version reply")? {
            ControllerMessage::ProtocolVersionReply { accepted } => Ok(accepted),
            _ => Ok(false),
        }
    }

    fn send_message(&mut self, message: &ClientMessage) -> Result<(), ClientError> {
        self.write_buf.clear();
        message.encode(self.version, &mut self.write_buf)?;
        self.stream.write_all(&self.write_buf)?;
        Ok(())
    }

    /// Reads until a reply of `want` arrives, keeping data and text for `recv`.
    fn await_reply(&mut self, want: PackageType, what: &'static str) -> Result<ControllerMessage, ClientError> {
        let deadline = Instant::now() + self.timeout;
        loop {
            if let Some(m) = self.drain_frames(Some(want))? {
                return Ok(m);
            }
            self.read_more(deadline, what)?;
        }
    }

    /// Decodes all buffered packages; returns the first reply of type `want`, leaving the
    /// rest buffered.
    fn drain_frames(&mut self, want: Option<PackageType>) -> Result<Option<ControllerMessage>, ClientError> {
        loop {
            let decoded = match self.framer.next_frame() {
                Ok(None) => return Ok(None),
                Ok(Some(frame)) => ControllerMessage::decode(frame.package_type, frame.payload, self.version),
                Err(e) => Err(e),
            };
            let message = match decoded {
                Ok(m) => m,
                Err(e) => {
                    self.decode_errors.record(&e);
                    if e.is_fatal() {
                        return Err(ClientError::Codec(e));
                    }
                    continue;
                }
            };
            match message {
                ControllerMessage::Data(raw) => self.keep_data(raw),
                ControllerMessage::Text(t) => self.keep(Received::Text(t)),
                m if Some(m.package_type()) == want => return Ok(Some(m)),
                _ => self.unexpected += 1,
            }
        }
    }

    fn keep_data(&mut self, raw: RawData) {
        let Some(output) = &self.output else {
            self.decode_errors.record(&CodecError::UnknownRecipe(raw.recipe_id.unwrap_or(0)));
            return;
        };
        if raw.recipe_id != output.recipe.id() {
            self.decode_errors.record(&CodecError::UnknownRecipe(raw.recipe_id.unwrap_or(0)));
            return;
        }
        match output.recipe.decode(&raw.payload) {
            Ok(values) => self.keep(Received::Data(DataPackage { recipe_id: raw.recipe_id, values })),
            Err(e) => self.decode_errors.record(&e),
        }
    }

    fn keep(&mut self, r: Received) {
        if self.pending.len() >= MAX_PENDING {
            let i = self.pending.iter().position(|p| matches!(p, Received::Data(_))).unwrap_or(0);
            self.pending.remove(i);
            self.pending_dropped += 1;
        }
        self.pending.push_back(r);
    }

    fn read_more(&mut self, deadline: Instant, what: &'static str) -> Result<(), ClientError> {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(ClientError::Timeout { waiting_for: what });
        }
        self.stream.set_read_timeout(Some(left))?;
        match self.stream.read(&mut self.read_buf) {
            Ok(0) => Err(ClientError::Closed),
            Ok(n) => {
                self.framer.push(self.read_buf.get(..n).unwrap_or(&[]));
                Ok(())
            }
            Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {
                Err(ClientError::Timeout { waiting_for: what })
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(()),
            Err(e) => Err(ClientError::Io(e)),
        }
    }
}

/// Turns a setup reply into a recipe, mapping `NOT_FOUND`/`IN_USE` to typed errors and
/// id 0 to a refusal.
fn recipe_from_reply(
    recipe_id: Option<u8>,
    names: &[String],
    slots: &[SetupSlot],
    request: &'static str,
) -> Result<Recipe, ClientError> {
    let recipe = Recipe::from_setup_reply(recipe_id, names, slots).map_err(|e| match e {
        CodecError::NotFound(n) => ClientError::NotFound(n),
        CodecError::InUse(n) => ClientError::InUse(n),
        other => ClientError::Codec(other),
    })?;
    if recipe_id == Some(0) {
        return Err(ClientError::Rejected { request });
    }
    Ok(recipe)
}
