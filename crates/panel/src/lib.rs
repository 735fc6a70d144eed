//! The operator panel: a web page, served on hyper in the process of `hrc voice` or
//! `hrc up`, that shows the cell and takes the operator's yes, no and stop.
//!
//! - [`board`]: the panel's view of the cell from the bus (dialog, decision state and job
//!   progress, node health, the proposal with the prediction it came from); pure and
//!   bounded;
//! - [`live`]: the live view, MuJoCo renderings of the twin's synced state on a thread
//!   of their own within a frame budget (the module says why renderings);
//! - [`http`]: the page, its state, the frame and the actions, behind the token and the
//!   same-origin checks (the module says which).
//!
//! [`start`] runs it: a bus thread that feeds the board, the live view's thread, and the
//! server on the caller's runtime (`hrc_comms::server`, the skill endpoint's connection
//! handling). [`check_address`] is the rule for where it may listen: off a loopback
//! address only with a token given by the operator.
//!
//! The page and its script are written here (`assets/`), with no library.

pub mod board;
pub mod http;
pub mod live;

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use hrc_comms::BusGateway;
use hrc_comms::server::Limits;
use hrc_msgs::{channels, hrc};
use hrc_node::NodeContext;

pub use board::Board;
pub use http::PanelStats;
pub use live::{Live, LiveSetup, LiveStatus, TwinModel};

/// Shortest token accepted, characters.
pub const MIN_TOKEN_CHARS: usize = 16;

/// Why the panel cannot start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PanelError {
    /// A public address without a token the operator chose.
    #[error(
        "the panel would listen on {addr}, which is not a loopback address, without a token: give --panel-token (at least {MIN_TOKEN_CHARS} characters) or listen on 127.0.0.1"
    )]
    PublicWithoutToken {
        /// The address.
        addr: SocketAddr,
    },
    /// The token is too short or has characters a header cannot carry.
    #[error(
        "the panel token must be at least {MIN_TOKEN_CHARS} characters of letters, digits, '-', '_' or '.' (got {chars} characters)"
    )]
    BadToken {
        /// Its length.
        chars: usize,
    },
    /// The listening socket could not be used.
    #[error("panel socket: {0}")]
    Socket(#[source] std::io::Error),
    /// A thread could not be started.
    #[error("cannot start the panel's threads: {0}")]
    Thread(#[source] std::io::Error),
    /// Subscribing failed.
    #[error("panel: {0}")]
    Bus(#[from] hrc_bus::BusError),
}

/// The secret every `/api/` request carries. Its `Debug` does not show it.
#[derive(Clone)]
pub struct Token(String);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(…)")
    }
}

impl Token {
    /// A token the operator chose: at least [`MIN_TOKEN_CHARS`] of `[A-Za-z0-9._-]`.
    pub fn new(token: String) -> Result<Token, PanelError> {
        let ok = token.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !ok || token.chars().count() < MIN_TOKEN_CHARS {
            return Err(PanelError::BadToken { chars: token.chars().count() });
        }
        Ok(Token(token))
    }

    /// 32 random bytes from the system's generator, base64url.
    pub fn generate() -> Token {
        use base64::Engine as _;
        let mut b = [0u8; 32];
        if ring::rand::SecureRandom::fill(&ring::rand::SystemRandom::new(), &mut b).is_err() {
            // No entropy source at all: ids of the node's own generator, time-seeded.
            for chunk in b.chunks_mut(8) {
                chunk.copy_from_slice(&hrc_node::random_id().to_le_bytes());
            }
        }
        Token(base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b))
    }

    /// The token.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Whether `given` is the token, compared in time independent of where they differ.
    pub fn matches(&self, given: &str) -> bool {
        let (a, b) = (self.0.as_bytes(), given.as_bytes());
        a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }
}

/// Whether the panel may listen on `addr`: a loopback address always (with a token it
/// generates when none is given), any other only with a token the operator gave.
pub fn check_address(addr: SocketAddr, token_given: bool) -> Result<(), PanelError> {
    if addr.ip().is_loopback() || token_given { Ok(()) } else { Err(PanelError::PublicWithoutToken { addr }) }
}

/// How the panel is run.
pub struct PanelSetup {
    /// Where it listens (bound by the caller, so that errors come early).
    pub listener: std::net::TcpListener,
    /// Its token.
    pub token: Token,
    /// The live view, and the twin it pictures (`None`: no pictures; the rest of the
    /// page works).
    pub live: Option<(LiveSetup, TwinModel)>,
    /// Connection limits.
    pub limits: Limits,
    /// How long an action waits for the decision layer's reply.
    pub reply_timeout: Duration,
}

impl std::fmt::Debug for PanelSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PanelSetup")
            .field("listener", &self.listener.local_addr().ok())
            .field("live", &self.live.is_some())
            .field("limits", &self.limits)
            .finish_non_exhaustive()
    }
}

impl PanelSetup {
    /// The defaults: 128 connections, 64 from one address (fifty tabs, each on a
    /// connection of its own, fit; a browser shares a few between its tabs), 15 s idle,
    /// 5 s to read headers, 8 s for a reply.
    pub fn new(listener: std::net::TcpListener, token: Token, live: Option<(LiveSetup, TwinModel)>) -> PanelSetup {
        PanelSetup {
            listener,
            token,
            live,
            limits: Limits {
                read_timeout: Duration::from_secs(5),
                max_connections: 128,
                max_connections_per_client: 64,
                idle_timeout: Duration::from_secs(15),
                tls: None,
            },
            reply_timeout: Duration::from_secs(8),
        }
    }
}

/// A panel as the operator asks for it, before it knows the twin it pictures.
#[derive(Debug)]
pub struct PanelOptions {
    /// Where it listens.
    pub listener: std::net::TcpListener,
    /// Its token.
    pub token: Token,
    /// How the live view renders (`None`: no live view).
    pub live: Option<LiveSetup>,
}

impl PanelOptions {
    /// The panel's setup, its live view picturing `twin` (the twin node's own model).
    pub fn with_twin(self, twin: TwinModel) -> PanelSetup {
        PanelSetup::new(self.listener, self.token, self.live.map(|l| (l, twin)))
    }
}

/// A running panel.
#[derive(Debug)]
pub struct Panel {
    /// Where it listens.
    pub addr: SocketAddr,
    /// Its server's counters.
    pub stats: Arc<PanelStats>,
    /// Its live view.
    pub live: Arc<Live>,
    server: tokio::task::JoinHandle<std::io::Result<()>>,
    threads: Vec<JoinHandle<()>>,
}

impl Panel {
    /// Waits for the panel to end (after the context's shutdown).
    pub fn join(self, rt: &tokio::runtime::Runtime) -> std::io::Result<()> {
        for t in self.threads {
            let _ = t.join();
        }
        match rt.block_on(self.server) {
            Ok(r) => r,
            Err(e) => Err(std::io::Error::other(e)),
        }
    }
}

/// Starts the panel on `rt` for the node of `ctx` (its shutdown ends it), sending the
/// operator's actions through `gateway`.
pub fn start(
    ctx: &NodeContext,
    rt: &tokio::runtime::Runtime,
    gateway: Arc<BusGateway>,
    setup: PanelSetup,
) -> Result<Panel, PanelError> {
    let PanelSetup { listener, token, live: live_setup, limits, reply_timeout } = setup;
    let addr = listener.local_addr().map_err(PanelError::Socket)?;
    let board = Arc::new(Mutex::new(Board::new()));
    let live = Arc::new(Live::new(if live_setup.is_some() { LiveStatus::Starting } else { LiveStatus::Off }));
    let stats = Arc::new(PanelStats::default());
    let mut threads = Vec::with_capacity(2);
    let feed = match live_setup {
        None => Feed { board: board.clone(), live: None },
        Some(view) => {
            let newest = Arc::new(Mutex::new(live::Newest::default()));
            let (tx, rx) = std::sync::mpsc::sync_channel(2);
            let (ctx, newest_live, live_live) = (ctx.clone(), newest.clone(), live.clone());
            threads.push(
                std::thread::Builder::new()
                    .name("panel-live".into())
                    .spawn(move || live::run(&ctx, view, newest_live, tx, live_live))
                    .map_err(PanelError::Thread)?,
            );
            Feed { board: board.clone(), live: Some((newest, rx, live.clone())) }
        }
    };
    threads.push(feed_thread(ctx, feed)?);
    let service = Arc::new(http::PanelService {
        board,
        live: live.clone(),
        gateway,
        token,
        hosts: http::hosts_for(addr),
        stats: stats.clone(),
        reply_timeout,
        read_timeout: limits.read_timeout,
    });
    listener.set_nonblocking(true).map_err(PanelError::Socket)?;
    let server = {
        let _enter = rt.enter();
        let listener = tokio::net::TcpListener::from_std(listener).map_err(PanelError::Socket)?;
        let shutdown = ctx.shutdown.clone();
        let stop = hrc_comms::server::until(move || shutdown.is_set());
        rt.spawn(hrc_comms::server::serve(listener, limits, service, stop))
    };
    Ok(Panel { addr, stats, live, server, threads })
}

/// The live view's side of the feed thread: what it leaves for the live view, what the
/// live view hands back, and where frames go.
type LiveFeed = (Arc<Mutex<live::Newest>>, std::sync::mpsc::Receiver<live::Out>, Arc<Live>);

/// What the feed thread serves: the board, and the live view's hand-over.
struct Feed {
    board: Arc<Mutex<Board>>,
    live: Option<LiveFeed>,
}

/// The thread that feeds the board from the bus: requests (guarded as the decision
/// layer takes them), speech, decision states, node statuses, prediction requests and
/// results; and for a live view the newest state and mocap frame (one source each, as
/// the twin takes them) and the proposal, in, and its frames and status, out.
fn feed_thread(ctx: &NodeContext, feed: Feed) -> Result<JoinHandle<()>, PanelError> {
    let Feed { board, live: view } = feed;
    let lcm = &ctx.lcm;
    let requests = lcm.subscribe_guarded::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 64, ctx.guard())?;
    let speech = lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 64)?;
    let decision = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 64)?;
    let nodes = lcm.subscribe::<hrc::NodeStatus>(channels::NODE_STATUS, 256)?;
    let asked = lcm.subscribe::<hrc::PredictionRequest>(channels::PREDICTION_REQUEST, 16)?;
    let answered = lcm.subscribe_guarded::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 16, ctx.guard())?;
    let streams = match &view {
        Some(_) => Some((
            ctx.subscribe_one_source::<hrc::Ur10eState>(channels::UR10E_STATE, 64)?,
            ctx.subscribe_one_source::<hrc::MocapFrame>(channels::MOCAP, 64)?,
        )),
        None => None,
    };
    let shutdown = ctx.shutdown.clone();
    std::thread::Builder::new()
        .name("panel-feed".into())
        .spawn(move || {
            let mut pending: (Option<hrc::Ur10eState>, Option<hrc::MocapFrame>) = (None, None);
            while !shutdown.sleep(Duration::from_millis(20)) {
                let now = hrc_bus::now_utime();
                if let (Some((states, mocap)), Some((_, out, live))) = (&streams, &view) {
                    while let Some(r) = states.try_recv() {
                        pending.0 = r.ok().map(|m| m.msg).or(pending.0.take());
                    }
                    while let Some(r) = mocap.try_recv() {
                        pending.1 = r.ok().map(|m| m.msg).or(pending.1.take());
                    }
                    while let Ok(o) = out.try_recv() {
                        match o {
                            live::Out::Status(s) => live.set_status(s),
                            live::Out::Frame(f) => live.set_frame(f),
                        }
                    }
                }
                let mut b = board.lock().unwrap_or_else(PoisonError::into_inner);
                // Requests before results, results before the speech that proposes from
                // them, as the decision layer saw them.
                while let Some(Ok(m)) = asked.try_recv() {
                    b.on_prediction_request(&m.msg);
                }
                while let Some(Ok(m)) = answered.try_recv() {
                    b.on_prediction_result(&m.msg);
                }
                while let Some(r) = requests.try_recv() {
                    if let Ok(m) = r {
                        b.on_request(&m.msg);
                    }
                }
                while let Some(Ok(m)) = speech.try_recv() {
                    b.on_utterance(&m.msg);
                }
                while let Some(Ok(m)) = decision.try_recv() {
                    b.on_decision(&m.msg);
                }
                while let Some(Ok(m)) = nodes.try_recv() {
                    b.on_node_status(&m.msg, now);
                }
                // Handed over only if the live view does not hold the lock: this thread
                // never waits for it.
                if let Some((newest, _, _)) = &view
                    && let Ok(mut n) = newest.try_lock()
                {
                    n.state = pending.0.take().or(n.state.take());
                    n.mocap = pending.1.take().or(n.mocap.take());
                    // Copied only when it is another one.
                    if n.proposal.as_ref().map(|p| p.0) != b.proposal().map(|p| p.id) {
                        n.proposal = b.proposal().map(|p| (p.id, p.request.clone(), p.alternative.clone()));
                    }
                }
            }
        })
        .map_err(PanelError::Thread)
}
