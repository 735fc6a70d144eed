//! An RTDE controller endpoint fed by a simulated robot.
//!
//! [`RtdeServer::bind`] listens and serves any number of clients, each on a reader and a
//! writer thread. The robot pushes one [`OutputSample`] per control period with
//! [`RtdeServer::publish`]; every started client gets a data package of its own recipe
//! every k-th sample, k = round(`sample_rate_hz` / requested frequency) (500 Hz samples:
//! 500 Hz → every sample, 125 Hz → every 4th). Packages wait in a bounded per-client
//! queue; when it is full the oldest data package is dropped and counted, so a client
//! that stops reading never blocks `publish` (and is disconnected once a write has
//! blocked for `write_timeout`). Input data packages update a shared input table that the
//! robot reads with [`RtdeServer::inputs`], each variable stamped with when and by which
//! connection it was last written.
//!
//! Protocol behaviour, as a controller: a connection starts in v1; `V(2)` (or `V(1)`) is
//! accepted up to `max_protocol_version`. `v` answers `controller_version`. An output
//! setup is refused (id 0) when a name is unknown (`NOT_FOUND` in its slot), when the
//! frequency is not in 0 < f ≤ `max_frequency_hz` (an error text message follows), or
//! while streaming. Input setups are numbered 1, 2, 3, … per connection in the order
//! they succeed (as ur_rtde assumes); a refused one (id 0) answers `NOT_FOUND` for
//! unknown names and `IN_USE` for names in `reserved_inputs` or, with
//! `exclusive_inputs`, held by an input recipe of another open connection. A real
//! controller answers `IN_USE` when a fieldbus (EtherNet/IP, PROFINET, MODBUS) holds a
//! register; list such names in `reserved_inputs` to emulate one. `S` is accepted once an
//! output or input recipe exists; input data packages are applied only while started.
//!
//! The private `sample` module holds what the robot publishes and reads back
//! ([`OutputSample`], [`InputRegisters`], [`WriteStamp`]) and how output fields are taken
//! from them.

mod sample;

use std::collections::{HashSet, VecDeque};
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use sample::OutputSource;
pub use sample::{ConnectionId, InputRegisters, OutputSample, WriteStamp, codes};

use crate::codec::{
    ClientMessage, ControllerMessage, ControllerVersion, MessageLevel, ProtocolVersion, RawData, SetupSlot, TextMessage,
};
use crate::error::{CodecError, DecodeCounters};
use crate::framer::{DEFAULT_MAX_PACKAGE_LEN, Framer, Sender};
use crate::recipe::Recipe;
use crate::vars::{INPUT_VARIABLE_COUNT, InputVariable, OutputVariable};

/// The frequency a v1 output setup streams at (v1 requests carry none).
pub const V1_FREQUENCY_HZ: f64 = 125.0;

/// How the server behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Answer to `v` (default 5.12.2.0, an e-Series controller).
    pub controller_version: ControllerVersion,
    /// Highest protocol version accepted (default v2).
    pub max_protocol_version: ProtocolVersion,
    /// How often the robot calls [`RtdeServer::publish`] \[Hz\] (default 500).
    pub sample_rate_hz: f64,
    /// Highest output frequency accepted \[Hz\] (default 500, e-Series).
    pub max_frequency_hz: f64,
    /// Input names answered `IN_USE`, as if held by a fieldbus (default none).
    pub reserved_inputs: Vec<String>,
    /// Whether an input held by one connection's recipe is `IN_USE` for others
    /// (default true, as on the controller); released when that connection closes.
    pub exclusive_inputs: bool,
    /// Data packages queued per client before the oldest is dropped (default 64).
    pub queue_capacity: usize,
    /// A client whose socket does not accept data for this long is disconnected
    /// (default 2 s).
    pub write_timeout: Duration,
    /// Largest package accepted or produced (default [`DEFAULT_MAX_PACKAGE_LEN`]).
    pub max_package_len: usize,
    /// Simultaneous clients; more are closed at once (default 16).
    pub max_connections: usize,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            controller_version: ControllerVersion { major: 5, minor: 12, bugfix: 2, build: 0 },
            max_protocol_version: ProtocolVersion::V2,
            sample_rate_hz: 500.0,
            max_frequency_hz: 500.0,
            reserved_inputs: Vec::new(),
            exclusive_inputs: true,
            queue_capacity: 64,
            write_timeout: Duration::from_secs(2),
            max_package_len: DEFAULT_MAX_PACKAGE_LEN,
            max_connections: 16,
        }
    }
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    /// Binding or configuring the listening socket failed.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// The cause.
        source: io::Error,
    },
    /// A configuration value is unusable.
    #[error("invalid server configuration: {field} must be {expected}, is {value}")]
    Config {
        /// The [`ServerConfig`] field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
}

/// Which setup a [`SetupRecord`] logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetupKind {
    /// `O`, with the requested frequency (`None` in v1).
    Outputs {
        /// Requested frequency \[Hz\].
        frequency: Option<f64>,
    },
    /// `I`.
    Inputs,
}

/// One setup request a client made and how it was answered.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupRecord {
    /// The connection.
    pub connection: ConnectionId,
    /// Outputs or inputs.
    pub kind: SetupKind,
    /// The names asked for.
    pub names: Vec<String>,
    /// The id answered (0 = refused).
    pub recipe_id: u8,
    /// The slots answered.
    pub slots: Vec<SetupSlot>,
}

/// A text message a client sent.
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedText {
    /// The connection.
    pub connection: ConnectionId,
    /// When it arrived.
    pub at: Instant,
    /// The message.
    pub message: TextMessage,
}

/// A snapshot of one open connection.
#[derive(Debug, Clone, PartialEq)]
pub struct ConnectionInfo {
    /// Its id.
    pub id: ConnectionId,
    /// The client's address.
    pub peer: SocketAddr,
    /// The negotiated protocol version.
    pub protocol: ProtocolVersion,
    /// Whether it is streaming.
    pub started: bool,
    /// The output recipe's names (empty before a successful output setup).
    pub output_names: Vec<String>,
    /// The requested output frequency \[Hz\].
    pub output_frequency: Option<f64>,
    /// Every how many samples it gets a package.
    pub output_divisor: Option<u64>,
    /// Input recipes set up.
    pub input_recipes: usize,
    /// Data packages handed to its socket.
    pub data_sent: u64,
    /// Data packages dropped because its queue was full.
    pub data_dropped: u64,
    /// Input data packages applied to the input table.
    pub inputs_applied: u64,
    /// Input data packages ignored (sent before `S` or after `P`).
    pub inputs_ignored: u64,
    /// Undecodable packages received, by kind.
    pub decode_errors: DecodeCounters,
}

/// Server-wide counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServerStats {
    /// Samples published.
    pub published: u64,
    /// Connections accepted.
    pub accepted: u64,
    /// Connections refused (over `max_connections` or thread spawn failure).
    pub refused: u64,
    /// Connections closed.
    pub closed: u64,
    /// Connections open now.
    pub open: usize,
    /// Data packages dropped on full queues, all connections.
    pub data_dropped: u64,
}

/// The RTDE controller endpoint. Dropping it shuts it down.
#[derive(Debug)]
pub struct RtdeServer {
    shared: Arc<Shared>,
    local_addr: SocketAddr,
    accept: Option<JoinHandle<()>>,
}

impl RtdeServer {
    /// Listens on `addr` with [`ServerConfig::default`].
    pub fn bind(addr: impl ToSocketAddrs) -> Result<RtdeServer, ServerError> {
        RtdeServer::bind_with(addr, ServerConfig::default())
    }

    /// Listens on `addr` with `config`.
    pub fn bind_with(addr: impl ToSocketAddrs, config: ServerConfig) -> Result<RtdeServer, ServerError> {
        let positive = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ServerError::Config { field, value, expected: "positive" })
            }
        };
        positive("sample_rate_hz", config.sample_rate_hz)?;
        positive("max_frequency_hz", config.max_frequency_hz)?;
        if config.queue_capacity == 0 {
            return Err(ServerError::Config { field: "queue_capacity", value: 0.0, expected: "at least 1" });
        }
        let addrs: Vec<SocketAddr> =
            addr.to_socket_addrs().map_err(|source| ServerError::Bind { addr: "?".to_owned(), source })?.collect();
        let shown = addrs.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(", ");
        let bind_err = |source| ServerError::Bind { addr: shown.clone(), source };
        let listener = TcpListener::bind(&addrs[..]).map_err(bind_err)?;
        listener.set_nonblocking(true).map_err(bind_err)?;
        let local_addr = listener.local_addr().map_err(bind_err)?;
        let shared = Arc::new(Shared {
            reserved: config.reserved_inputs.iter().cloned().collect(),
            config,
            shutdown: AtomicBool::new(false),
            conns: Mutex::new(Vec::new()),
            threads: Mutex::new(Vec::new()),
            inputs: Mutex::new(InputTable {
                regs: InputRegisters::default(),
                owners: [None; INPUT_VARIABLE_COUNT],
                sequence: 0,
            }),
            next_id: AtomicU64::new(1),
            log: Mutex::new(VecDeque::new()),
            texts: Mutex::new(VecDeque::new()),
            published: AtomicU64::new(0),
            accepted: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            closed: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        });
        let accept_shared = Arc::clone(&shared);
        let accept = thread::Builder::new()
            .name("rtde-accept".to_owned())
            .spawn(move || accept_loop(&accept_shared, &listener))
            .map_err(bind_err)?;
        Ok(RtdeServer { shared, local_addr, accept: Some(accept) })
    }

    /// The address it listens on (with the port chosen when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// The configuration in force.
    pub fn config(&self) -> &ServerConfig {
        &self.shared.config
    }

    /// Publishes one control period's outputs to every started client that is due.
    /// Never blocks on a client: it encodes, queues and returns.
    pub fn publish(&self, sample: &OutputSample) {
        self.shared.published.fetch_add(1, Ordering::Relaxed);
        let conns = lock(&self.shared.conns);
        for conn in conns.iter() {
            let mut state = lock(&conn.state);
            if !state.started {
                continue;
            }
            if state.countdown > 0 {
                state.countdown -= 1;
                continue;
            }
            let Some(out) = state.output.as_ref() else {
                continue;
            };
            let mut buf = Vec::with_capacity(out.package_len);
            buf.extend_from_slice(&(out.package_len as u16).to_be_bytes());
            buf.push(b'U');
            if let Some(id) = out.id {
                buf.push(id);
            }
            if out.needs_inputs {
                let table = lock(&self.shared.inputs);
                out.sources.iter().for_each(|s| s.write(sample, Some(&table.regs), &mut buf));
            } else {
                out.sources.iter().for_each(|s| s.write(sample, None, &mut buf));
            }
            state.countdown = out.divisor.saturating_sub(1);
            drop(state);
            if conn.push(buf, true, self.shared.config.queue_capacity) {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// A copy of the input table.
    pub fn inputs(&self) -> InputRegisters {
        lock(&self.shared.inputs).regs.clone()
    }

    /// Calls `f` with the input table under its lock (no copy); keep `f` short.
    pub fn with_inputs<R>(&self, f: impl FnOnce(&InputRegisters) -> R) -> R {
        f(&lock(&self.shared.inputs).regs)
    }

    /// Input data packages applied so far (the latest [`WriteStamp::sequence`]).
    pub fn input_sequence(&self) -> u64 {
        lock(&self.shared.inputs).sequence
    }

    /// Queues a text message to every open connection; returns how many.
    pub fn send_text(&self, message: &TextMessage) -> usize {
        let conns = lock(&self.shared.conns);
        let mut n = 0;
        for conn in conns.iter() {
            let version = lock(&conn.state).version;
            let mut buf = Vec::new();
            if ControllerMessage::Text(message.clone()).encode(version, &mut buf).is_ok() {
                conn.push(buf, false, self.shared.config.queue_capacity);
                n += 1;
            }
        }
        n
    }

    /// Takes the text messages clients sent since the last call (at most the newest 1024).
    pub fn take_text_messages(&self) -> Vec<ReceivedText> {
        lock(&self.shared.texts).drain(..).collect()
    }

    /// The setup requests made so far (at most the newest 1024), oldest first.
    pub fn setup_log(&self) -> Vec<SetupRecord> {
        lock(&self.shared.log).iter().cloned().collect()
    }

    /// Snapshots of the open connections.
    pub fn connections(&self) -> Vec<ConnectionInfo> {
        let conns = lock(&self.shared.conns);
        conns
            .iter()
            .map(|c| {
                let state = lock(&c.state);
                ConnectionInfo {
                    id: c.id,
                    peer: c.peer,
                    protocol: state.version,
                    started: state.started,
                    output_names: state.output.as_ref().map(|o| o.names.clone()).unwrap_or_default(),
                    output_frequency: state.output.as_ref().map(|o| o.frequency),
                    output_divisor: state.output.as_ref().map(|o| o.divisor),
                    input_recipes: c.input_recipes.load(Ordering::Relaxed),
                    data_sent: c.data_sent.load(Ordering::Relaxed),
                    data_dropped: c.data_dropped.load(Ordering::Relaxed),
                    inputs_applied: c.inputs_applied.load(Ordering::Relaxed),
                    inputs_ignored: c.inputs_ignored.load(Ordering::Relaxed),
                    decode_errors: lock(&c.decode_errors).clone(),
                }
            })
            .collect()
    }

    /// Server-wide counters.
    pub fn stats(&self) -> ServerStats {
        ServerStats {
            published: self.shared.published.load(Ordering::Relaxed),
            accepted: self.shared.accepted.load(Ordering::Relaxed),
            refused: self.shared.refused.load(Ordering::Relaxed),
            closed: self.shared.closed.load(Ordering::Relaxed),
            open: lock(&self.shared.conns).len(),
            data_dropped: self.shared.dropped.load(Ordering::Relaxed),
        }
    }

    /// Closes every connection and stops all threads.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
        for conn in lock(&self.shared.conns).iter() {
            conn.close();
        }
        let handles: Vec<JoinHandle<()>> = lock(&self.shared.threads).drain(..).collect();
        for h in handles {
            let _ = h.join();
        }
    }
}

impl Drop for RtdeServer {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Locks, recovering the data if another thread panicked while holding the lock.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A bounded, drop-oldest push onto a deque; returns whether something was dropped.
fn push_bounded<T>(q: &mut VecDeque<T>, item: T, cap: usize) -> bool {
    let dropped = q.len() >= cap;
    if dropped {
        q.pop_front();
    }
    q.push_back(item);
    dropped
}

#[derive(Debug)]
struct Shared {
    config: ServerConfig,
    reserved: HashSet<String>,
    shutdown: AtomicBool,
    conns: Mutex<Vec<Arc<Conn>>>,
    threads: Mutex<Vec<JoinHandle<()>>>,
    inputs: Mutex<InputTable>,
    next_id: AtomicU64,
    log: Mutex<VecDeque<SetupRecord>>,
    texts: Mutex<VecDeque<ReceivedText>>,
    published: AtomicU64,
    accepted: AtomicU64,
    refused: AtomicU64,
    closed: AtomicU64,
    dropped: AtomicU64,
}

#[derive(Debug)]
struct InputTable {
    regs: InputRegisters,
    /// Which connection's input recipe holds each variable.
    owners: [Option<ConnectionId>; INPUT_VARIABLE_COUNT],
    sequence: u64,
}

/// One open connection, shared by its reader, its writer and `publish`.
#[derive(Debug)]
struct Conn {
    id: ConnectionId,
    peer: SocketAddr,
    socket: TcpStream,
    state: Mutex<StreamState>,
    outbox: Mutex<Outbox>,
    wake: Condvar,
    input_recipes: AtomicUsize,
    data_sent: AtomicU64,
    data_dropped: AtomicU64,
    inputs_applied: AtomicU64,
    inputs_ignored: AtomicU64,
    decode_errors: Mutex<DecodeCounters>,
}

#[derive(Debug)]
struct StreamState {
    version: ProtocolVersion,
    output: Option<ServerOutput>,
    started: bool,
    /// Samples to skip before the next package.
    countdown: u64,
}

#[derive(Debug)]
struct ServerOutput {
    id: Option<u8>,
    names: Vec<String>,
    frequency: f64,
    divisor: u64,
    sources: Vec<OutputSource>,
    needs_inputs: bool,
    package_len: usize,
}

#[derive(Debug, Default)]
struct Outbox {
    /// Packages to write; `true` marks a droppable data package.
    items: VecDeque<(bool, Vec<u8>)>,
    data_count: usize,
    closed: bool,
}

impl Conn {
    /// Queues a package; data packages beyond `cap` push out the oldest data package.
    /// Returns whether one was dropped.
    fn push(&self, bytes: Vec<u8>, is_data: bool, cap: usize) -> bool {
        let mut ob = lock(&self.outbox);
        if ob.closed {
            return false;
        }
        let mut dropped = false;
        if is_data {
            if ob.data_count >= cap
                && let Some(i) = ob.items.iter().position(|(d, _)| *d)
            {
                ob.items.remove(i);
                ob.data_count -= 1;
                dropped = true;
                self.data_dropped.fetch_add(1, Ordering::Relaxed);
            }
            ob.data_count += 1;
        }
        ob.items.push_back((is_data, bytes));
        drop(ob);
        self.wake.notify_one();
        dropped
    }

    fn close(&self) {
        lock(&self.outbox).closed = true;
        self.wake.notify_all();
        let _ = self.socket.shutdown(Shutdown::Both);
    }

    fn record(&self, error: &CodecError) {
        lock(&self.decode_errors).record(error);
    }
}

fn accept_loop(shared: &Arc<Shared>, listener: &TcpListener) {
    while !shared.shutdown.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, peer)) => spawn_connection(shared, stream, peer),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => thread::sleep(Duration::from_millis(5)),
        }
    }
}

fn spawn_connection(shared: &Arc<Shared>, stream: TcpStream, peer: SocketAddr) {
    {
        let mut threads = lock(&shared.threads);
        threads.retain(|h| !h.is_finished());
    }
    if lock(&shared.conns).len() >= shared.config.max_connections {
        shared.refused.fetch_add(1, Ordering::Relaxed);
        return;
    }
    let setup = || -> io::Result<(TcpStream, TcpStream)> {
        stream.set_nonblocking(false)?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(Duration::from_millis(200)))?;
        stream.set_write_timeout(Some(shared.config.write_timeout))?;
        Ok((stream.try_clone()?, stream.try_clone()?))
    };
    let Ok((reader_stream, writer_stream)) = setup() else {
        shared.refused.fetch_add(1, Ordering::Relaxed);
        return;
    };
    let id = ConnectionId(shared.next_id.fetch_add(1, Ordering::Relaxed));
    let conn = Arc::new(Conn {
        id,
        peer,
        socket: stream,
        state: Mutex::new(StreamState { version: ProtocolVersion::V1, output: None, started: false, countdown: 0 }),
        outbox: Mutex::new(Outbox::default()),
        wake: Condvar::new(),
        input_recipes: AtomicUsize::new(0),
        data_sent: AtomicU64::new(0),
        data_dropped: AtomicU64::new(0),
        inputs_applied: AtomicU64::new(0),
        inputs_ignored: AtomicU64::new(0),
        decode_errors: Mutex::new(DecodeCounters::default()),
    });
    lock(&shared.conns).push(Arc::clone(&conn));
    let (s1, c1) = (Arc::clone(shared), Arc::clone(&conn));
    let reader =
        thread::Builder::new().name(format!("rtde-read-{}", id.0)).spawn(move || run_reader(&s1, &c1, reader_stream));
    let c2 = Arc::clone(&conn);
    let writer =
        thread::Builder::new().name(format!("rtde-write-{}", id.0)).spawn(move || run_writer(&c2, writer_stream));
    let mut threads = lock(&shared.threads);
    match (reader, writer) {
        (Ok(r), Ok(w)) => {
            shared.accepted.fetch_add(1, Ordering::Relaxed);
            threads.push(r);
            threads.push(w);
        }
        (r, w) => {
            shared.refused.fetch_add(1, Ordering::Relaxed);
            conn.close();
            drop(threads);
            remove_connection(shared, id);
            // A thread that did start exits on the closed socket; keep its handle.
            let mut threads = lock(&shared.threads);
            threads.extend(r.ok());
            threads.extend(w.ok());
        }
    }
}

fn remove_connection(shared: &Shared, id: ConnectionId) {
    let removed = {
        let mut conns = lock(&shared.conns);
        let before = conns.len();
        conns.retain(|c| c.id != id);
        before != conns.len()
    };
    if removed {
        shared.closed.fetch_add(1, Ordering::Relaxed);
    }
    let mut table = lock(&shared.inputs);
    table.owners.iter_mut().filter(|o| **o == Some(id)).for_each(|o| *o = None);
}

fn run_writer(conn: &Conn, mut stream: TcpStream) {
    let mut batch = Vec::new();
    loop {
        let mut n_data = 0u64;
        {
            let mut ob = lock(&conn.outbox);
            while ob.items.is_empty() && !ob.closed {
                ob = conn.wake.wait(ob).unwrap_or_else(|e| e.into_inner());
            }
            if ob.closed {
                break;
            }
            batch.clear();
            while batch.len() < 64 * 1024 {
                let Some((is_data, bytes)) = ob.items.pop_front() else {
                    break;
                };
                if is_data {
                    ob.data_count -= 1;
                    n_data += 1;
                }
                batch.extend_from_slice(&bytes);
            }
        }
        if stream.write_all(&batch).is_err() {
            conn.close();
            break;
        }
        conn.data_sent.fetch_add(n_data, Ordering::Relaxed);
    }
}

/// Per-connection protocol state owned by the reader thread.
struct Session {
    framer: Framer,
    version: ProtocolVersion,
    inputs: Vec<ServerInput>,
    next_output_id: u8,
}

struct ServerInput {
    recipe: Recipe,
    variables: Vec<InputVariable>,
}

fn run_reader(shared: &Arc<Shared>, conn: &Arc<Conn>, mut stream: TcpStream) {
    let mut framer = Framer::new(Sender::Client);
    framer.set_max_package_len(shared.config.max_package_len);
    let mut session = Session { framer, version: ProtocolVersion::V1, inputs: Vec::new(), next_output_id: 1 };
    let mut buf = vec![0u8; 16 * 1024];
    while !shared.shutdown.load(Ordering::SeqCst) && !lock(&conn.outbox).closed {
        match stream.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                session.framer.push(buf.get(..n).unwrap_or(&[]));
                if !session.process(shared, conn) {
                    break;
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                ) => {}
            Err(_) => break,
        }
    }
    conn.close();
    remove_connection(shared, conn.id);
}

impl Session {
    /// Handles every complete package; `false` when the connection must close.
    fn process(&mut self, shared: &Shared, conn: &Conn) -> bool {
        loop {
            let message = match self.framer.next_frame() {
                Ok(None) => return true,
                Ok(Some(frame)) => ClientMessage::decode(frame.package_type, frame.payload, self.version),
                Err(e) => Err(e),
            };
            match message {
                Ok(m) => self.handle(shared, conn, m),
                Err(e) => {
                    conn.record(&e);
                    if e.is_fatal() {
                        return false;
                    }
                }
            }
        }
    }

    fn reply(&self, shared: &Shared, conn: &Conn, message: &ControllerMessage) {
        let mut buf = Vec::new();
        if message.encode(self.version, &mut buf).is_ok() {
            conn.push(buf, false, shared.config.queue_capacity);
        }
    }

    fn text(&self, shared: &Shared, conn: &Conn, level: MessageLevel, text: String) {
        let message = TextMessage { message: truncate(text, 255), source: "RTDE".to_owned(), level };
        self.reply(shared, conn, &ControllerMessage::Text(message));
    }

    fn handle(&mut self, shared: &Shared, conn: &Conn, message: ClientMessage) {
        match message {
            ClientMessage::RequestProtocolVersion(n) => {
                let accepted = match ProtocolVersion::from_number(n) {
                    Some(v) if v <= shared.config.max_protocol_version => {
                        self.version = v;
                        self.framer.set_protocol_version(v);
                        lock(&conn.state).version = v;
                        true
                    }
                    _ => false,
                };
                self.reply(shared, conn, &ControllerMessage::ProtocolVersionReply { accepted });
            }
            ClientMessage::GetUrControlVersion => {
                self.reply(shared, conn, &ControllerMessage::UrControlVersion(shared.config.controller_version));
            }
            ClientMessage::SetupOutputs { frequency, names } => self.setup_outputs(shared, conn, frequency, names),
            ClientMessage::SetupInputs { names } => self.setup_inputs(shared, conn, names),
            ClientMessage::Start => {
                let mut state = lock(&conn.state);
                let accepted = state.output.is_some() || !self.inputs.is_empty();
                if accepted {
                    state.started = true;
                    state.countdown = 0;
                }
                // Reply under the state lock so that no data package precedes it.
                self.reply(shared, conn, &ControllerMessage::StartReply { accepted });
            }
            ClientMessage::Pause => {
                lock(&conn.state).started = false;
                self.reply(shared, conn, &ControllerMessage::PauseReply { accepted: true });
            }
            ClientMessage::Text(message) => {
                let mut texts = lock(&shared.texts);
                push_bounded(&mut texts, ReceivedText { connection: conn.id, at: Instant::now(), message }, 1024);
            }
            ClientMessage::Data(raw) => self.apply_inputs(shared, conn, raw),
        }
    }

    fn setup_outputs(&mut self, shared: &Shared, conn: &Conn, frequency: Option<f64>, names: Vec<String>) {
        let variables: Vec<Option<OutputVariable>> = names.iter().map(|n| OutputVariable::from_name(n)).collect();
        let slots: Vec<SetupSlot> =
            variables.iter().map(|v| v.map_or(SetupSlot::NotFound, |v| SetupSlot::Type(v.data_type()))).collect();
        let max = shared.config.max_frequency_hz;
        let f = frequency.unwrap_or(V1_FREQUENCY_HZ.min(max));
        let mut refusal = None;
        if !(f.is_finite() && f > 0.0 && f <= max) {
            refusal = Some(format!("output frequency {f} Hz is outside 0 < f <= {max} Hz"));
        } else if names.is_empty() {
            refusal = Some("output setup without variables".to_owned());
        }
        let found: Option<Vec<OutputVariable>> = variables.iter().copied().collect();
        let data_len: usize = slots.iter().map(|s| if let SetupSlot::Type(t) = s { t.size() } else { 0 }).sum();
        let id = self.next_output_id;
        let package_len = 3 + usize::from(self.version == ProtocolVersion::V2) + data_len;
        if refusal.is_none() && package_len > shared.config.max_package_len.min(crate::codec::MAX_PACKAGE_LEN) {
            refusal = Some(format!("output recipe of {package_len} bytes is too large"));
        }
        let mut state = lock(&conn.state);
        if refusal.is_none() && state.started {
            refusal = Some("cannot change the output recipe while started; pause first".to_owned());
        }
        let accepted_id = match (&refusal, found) {
            (None, Some(found)) => {
                let sources: Vec<OutputSource> = found.iter().map(|v| OutputSource::of(*v)).collect();
                let divisor = (shared.config.sample_rate_hz / f).round().max(1.0) as u64;
                state.output = Some(ServerOutput {
                    id: (self.version == ProtocolVersion::V2).then_some(id),
                    names: names.clone(),
                    frequency: f,
                    divisor,
                    needs_inputs: sources.iter().any(OutputSource::needs_inputs),
                    sources,
                    package_len,
                });
                self.next_output_id = self.next_output_id.checked_add(1).unwrap_or(1);
                id
            }
            _ => 0,
        };
        drop(state);
        log_setup(shared, conn.id, SetupKind::Outputs { frequency }, &names, accepted_id, &slots);
        let reply = ControllerMessage::SetupOutputsReply {
            recipe_id: (self.version == ProtocolVersion::V2).then_some(accepted_id),
            slots,
        };
        self.reply(shared, conn, &reply);
        if let Some(reason) = refusal {
            self.text(shared, conn, MessageLevel::Error, reason);
        }
    }

    fn setup_inputs(&mut self, shared: &Shared, conn: &Conn, names: Vec<String>) {
        let variables: Vec<Option<InputVariable>> = names.iter().map(|n| InputVariable::from_name(n)).collect();
        let mut table = lock(&shared.inputs);
        let slots: Vec<SetupSlot> = names
            .iter()
            .zip(&variables)
            .map(|(name, v)| match v {
                None => SetupSlot::NotFound,
                Some(_) if shared.reserved.contains(name) => SetupSlot::InUse,
                Some(v) => {
                    let owner = table.owners.get(v.index()).copied().flatten();
                    if shared.config.exclusive_inputs && owner.is_some_and(|o| o != conn.id) {
                        SetupSlot::InUse
                    } else {
                        SetupSlot::Type(v.data_type())
                    }
                }
            })
            .collect();
        let all_ok = !names.is_empty() && slots.iter().all(|s| matches!(s, SetupSlot::Type(_)));
        let mut id = 0u8;
        if all_ok && let Ok(next) = u8::try_from(self.inputs.len() + 1) {
            let types = slots.iter().filter_map(|s| if let SetupSlot::Type(t) = s { Some(*t) } else { None }).collect();
            if let Ok(recipe) = Recipe::new(Some(next), names.clone(), types) {
                let variables: Vec<InputVariable> = variables.iter().flatten().copied().collect();
                for v in &variables {
                    if let Some(o) = table.owners.get_mut(v.index()) {
                        *o = Some(conn.id);
                    }
                }
                self.framer.set_data_len(Some(next), recipe.data_len());
                self.framer.set_data_len(None, recipe.data_len());
                self.inputs.push(ServerInput { recipe, variables });
                conn.input_recipes.store(self.inputs.len(), Ordering::Relaxed);
                id = next;
            }
        }
        drop(table);
        log_setup(shared, conn.id, SetupKind::Inputs, &names, id, &slots);
        self.reply(shared, conn, &ControllerMessage::SetupInputsReply { recipe_id: id, slots });
    }

    fn apply_inputs(&mut self, shared: &Shared, conn: &Conn, raw: RawData) {
        let input = match raw.recipe_id {
            Some(id) => self.inputs.get(usize::from(id).wrapping_sub(1)),
            None => self.inputs.last(),
        };
        let Some(input) = input else {
            conn.record(&CodecError::UnknownRecipe(raw.recipe_id.unwrap_or(0)));
            return;
        };
        let values = match input.recipe.decode(&raw.payload) {
            Ok(v) => v,
            Err(e) => {
                conn.record(&e);
                return;
            }
        };
        if !lock(&conn.state).started {
            conn.inputs_ignored.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let mut table = lock(&shared.inputs);
        table.sequence += 1;
        let stamp = WriteStamp { at: Instant::now(), connection: conn.id, sequence: table.sequence };
        for (variable, value) in input.variables.iter().zip(values) {
            table.regs.set(*variable, value, stamp);
        }
        drop(table);
        conn.inputs_applied.fetch_add(1, Ordering::Relaxed);
    }
}

fn log_setup(
    shared: &Shared,
    connection: ConnectionId,
    kind: SetupKind,
    names: &[String],
    id: u8,
    slots: &[SetupSlot],
) {
    let record = SetupRecord { connection, kind, names: names.to_vec(), recipe_id: id, slots: slots.to_vec() };
    push_bounded(&mut lock(&shared.log), record, 1024);
}

/// Cuts `s` to at most `max` bytes on a character boundary.
fn truncate(mut s: String, max: usize) -> String {
    while s.len() > max {
        s.pop();
    }
    s
}
