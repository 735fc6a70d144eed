//! The live view: MuJoCo renderings of the twin's synced state, made on a thread of
//! their own.
//!
//! **Why renderings and not a 3D view drawn in the page.** The picture is made by the
//! same renderer, from the same compiled scene and with the same overlay, as `hrc predict
//! --render`: the arm's capsules, the TurtleBot's shape and the clearance zones are the
//! ones the barriers use, and the proposal's path is a rollout the twin traced. A view
//! drawn in JavaScript would need a second model of the cell (meshes, frames, the
//! capsules, the zones' shapes) kept in step with the scene by hand, which is how the
//! two would drift apart. The cost is CPU on a machine without a GPU, which the frame
//! budget bounds.
//!
//! **It never slows the cell.** The thread runs under `SCHED_IDLE` (Linux's policy for
//! work that runs only when nothing else wants the CPU; nice 19 where that is refused),
//! and so do the rasteriser threads Mesa's software renderer starts from it. It renders
//! only while a page asked for a frame in the last [`WATCHED_FOR`], the newest synced
//! state only (nothing queues), and keeps to its budget: after a frame that took `c` of
//! CPU time — its own and its rasteriser threads' (`/proc/self/task/*/schedstat`), the
//! proposal's trace included — it waits until `c / budget` has passed since the frame
//! began, so at most `budget` of one core goes to it. A frame time that passes whole
//! meanwhile is dropped and counted.

use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use hrc_bus::now_utime;
use hrc_config::{CellConfig, SolverChoice};
use hrc_msgs::hrc;
use hrc_node::NodeContext;
use hrc_twin::predictor::{Predictor, Snapshot};
use hrc_twin::render::{CellRenderer, Finish, LiveOverlay};
use hrc_twin::twin_node::{TwinSync, alternative_spec};
use hrc_twin::{RobotDynamics, Scene};
use hyper::body::Bytes;

/// A page that asked for a frame within this long is watching.
pub const WATCHED_FOR: Duration = Duration::from_secs(5);

/// The twin the live view pictures: the cell's scene, configuration and robot model,
/// the same the twin node predicts with.
#[derive(Debug, Clone)]
pub struct TwinModel {
    /// The scene.
    pub scene: Scene,
    /// The cell configuration (the zones, the predictor of the proposal's path).
    pub cfg: CellConfig,
    /// The robot's model (calibrated or nominal).
    pub dynamics: RobotDynamics,
}

/// How the live view renders.
#[derive(Debug, Clone)]
pub struct LiveSetup {
    /// The camera (`None`: the scene's `overview`).
    pub camera: Option<String>,
    /// Picture width, px.
    pub width: usize,
    /// Picture height, px.
    pub height: usize,
    /// Time between frames while watched.
    pub period: Duration,
    /// Share of one core the thread may use, (0, 1].
    pub budget: f64,
}

impl Default for LiveSetup {
    /// 640 × 360 from the `overview` camera at 2 frames per second, within a quarter of
    /// one core.
    fn default() -> LiveSetup {
        LiveSetup { camera: None, width: 640, height: 360, period: Duration::from_millis(500), budget: 0.25 }
    }
}

/// One picture of the cell.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Its number, from 1.
    pub seq: u64,
    /// The PNG.
    pub png: Bytes,
    /// When it was rendered, µs since the Unix epoch.
    pub rendered_utime: i64,
    /// Rendering, ms.
    pub render_ms: f64,
    /// PNG encoding, ms.
    pub encode_ms: f64,
}

/// Whether the live view runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LiveStatus {
    /// Off (the panel was started without one).
    Off,
    /// Opening the renderer.
    Starting,
    /// Rendering when watched.
    Running,
    /// No renderer: the reason (no EGL, no camera); the rest of the panel works.
    Unavailable(String),
}

/// What the live view shares with the server.
#[derive(Debug)]
pub struct Live {
    frame: Mutex<Option<Arc<Frame>>>,
    status: Mutex<LiveStatus>,
    watched_utime: AtomicI64,
    /// Frames rendered.
    pub frames: AtomicU64,
    /// Frame periods dropped for the budget.
    pub dropped: AtomicU64,
    /// CPU time spent rendering, encoding and tracing (the rasteriser's threads
    /// included), µs.
    pub busy_us: AtomicU64,
}

impl Live {
    /// A live view that has rendered nothing yet.
    pub fn new(status: LiveStatus) -> Live {
        Live {
            frame: Mutex::new(None),
            status: Mutex::new(status),
            watched_utime: AtomicI64::new(i64::MIN),
            frames: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            busy_us: AtomicU64::new(0),
        }
    }

    /// The newest frame.
    pub fn frame(&self) -> Option<Arc<Frame>> {
        self.frame.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    /// Its status.
    pub fn status(&self) -> LiveStatus {
        self.status.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    pub(crate) fn set_status(&self, s: LiveStatus) {
        *self.status.lock().unwrap_or_else(PoisonError::into_inner) = s;
    }

    pub(crate) fn set_frame(&self, f: Frame) {
        *self.frame.lock().unwrap_or_else(PoisonError::into_inner) = Some(Arc::new(f));
    }

    /// A page asked for a frame at `now_utime`.
    pub fn watched(&self, now_utime: i64) {
        self.watched_utime.store(now_utime, Ordering::Relaxed);
    }

    fn is_watched(&self, now_utime: i64) -> bool {
        let since = now_utime.saturating_sub(self.watched_utime.load(Ordering::Relaxed));
        since >= 0 && since <= WATCHED_FOR.as_micros() as i64
    }
}

/// The proposal traced: its id and what is drawn for it.
struct Traced {
    id: i64,
    shown: LiveOverlay,
}

/// Puts the calling thread (and the threads it starts from now on) under `SCHED_IDLE`,
/// or at nice 19 where that is refused.
fn lowest_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain system calls on the calling thread (pid 0 and its own id).
    let idle = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0;
    if !idle {
        // SAFETY: as above.
        let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 19) };
        if r != 0 {
            tracing::debug!("panel: could not lower the live view's priority: {}", std::io::Error::last_os_error());
        }
    }
}

/// The threads whose CPU time a frame costs: this one and the software rasteriser's
/// (Mesa names them `llvmpipe-N`; with a GPU there are none).
fn render_threads() -> Vec<String> {
    // SAFETY: a plain system call.
    let own = unsafe { libc::gettid() }.to_string();
    let mut tids = vec![own];
    if let Ok(tasks) = std::fs::read_dir("/proc/self/task") {
        for t in tasks.flatten() {
            let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
            if comm.starts_with("llvmpipe") {
                tids.push(t.file_name().to_string_lossy().into_owned());
            }
        }
    }
    tids
}

/// CPU time the threads `tids` have run, ns (`None` without `/proc`).
fn cpu_ns(tids: &[String]) -> Option<u64> {
    let mut sum = 0;
    for t in tids {
        let stat = std::fs::read_to_string(format!("/proc/self/task/{t}/schedstat")).ok()?;
        sum += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(sum)
}

/// The render loop, until `ctx`'s shutdown: opens the renderer (a failure is the
/// status, not an error of the panel), then renders while watched.
pub(crate) fn run(
    ctx: &NodeContext,
    (setup, twin): (LiveSetup, TwinModel),
    newest: Arc<Mutex<Newest>>,
    out: std::sync::mpsc::SyncSender<Out>,
    live: Arc<Live>,
) {
    lowest_priority();
    let opened =
        CellRenderer::with_size(&twin.scene, setup.camera.as_deref(), setup.width, setup.height, Finish::Draft)
            .map_err(|e| e.to_string())
            .and_then(|r| {
                let robot = hrc_config::ur10e_model().map_err(|e| e.to_string())?;
                Predictor::with_dynamics(
                    &twin.scene,
                    twin.cfg.clone(),
                    robot,
                    1,
                    SolverChoice::ActiveSet,
                    twin.dynamics,
                )
                .map(|p| (r, p))
                .map_err(|e| e.to_string())
            });
    let (mut renderer, predictor) = match opened {
        Ok(v) => v,
        Err(why) => {
            tracing::warn!("panel: no live view: {why}");
            let _ = out.send(Out::Status(LiveStatus::Unavailable(why)));
            return;
        }
    };
    let _ = out.send(Out::Status(LiveStatus::Running));
    let threads = render_threads();
    let cfg = &twin.cfg;
    let mut sync = TwinSync::new(cfg);
    let nominal: Vec<f64> = cfg.obstacles.iter().map(|o| o.clearance_m).collect();
    // Without a proposal: the nominal zones and no path.
    let bare = LiveOverlay { goal_m: None, clearance_m: nominal.clone(), path: Vec::new() };
    let mut traced: Option<Traced> = None;
    let mut next = Instant::now();
    let budget = setup.budget.clamp(0.01, 1.0);
    while !ctx.shutdown.is_set() {
        let now = now_utime();
        // The proposal's id, and the proposal itself only when it is not the one traced.
        let (state, frame, proposal_id, new_proposal) = {
            let mut n = newest.lock().unwrap_or_else(PoisonError::into_inner);
            let id = n.proposal.as_ref().map(|p| p.0);
            let new = n.proposal.as_ref().filter(|p| traced.as_ref().is_none_or(|t| t.id != p.0)).cloned();
            (n.state.take(), n.mocap.take(), id, new)
        };
        if let Some(s) = state {
            sync.on_state(&s, now);
        }
        if let Some(f) = frame {
            sync.on_mocap(&f, now);
        }
        if Instant::now() < next || !live.is_watched(now) || sync.state_age_s(now) > 1.0 {
            ctx.shutdown.sleep(Duration::from_millis(20));
            continue;
        }
        let started = Instant::now();
        let cpu_before = cpu_ns(&threads);
        let snap = sync.snapshot();
        if proposal_id.is_none() {
            traced = None;
        }
        if let Some((id, request, alternative)) = new_proposal {
            traced = Some(Traced { id, shown: trace(&predictor, &snap, cfg, &request, &alternative, &nominal) });
        }
        let shown = traced.as_ref().map_or(&bare, |t| &t.shown);
        let rendered = Instant::now();
        let picture = hrc_twin::render::live(&mut renderer, cfg, &snap, shown);
        let render_ms = rendered.elapsed().as_secs_f64() * 1e3;
        let encoded = Instant::now();
        let png = picture
            .map_err(|e| e.to_string())
            .and_then(|p| hrc_plot::encode_rgb(p.width as u32, p.height as u32, &p.rgb).map_err(|e| e.to_string()));
        let encode_ms = encoded.elapsed().as_secs_f64() * 1e3;
        match png {
            Ok(png) => {
                let seq = live.frames.fetch_add(1, Ordering::Relaxed) + 1;
                let frame = Frame { seq, png: Bytes::from(png), rendered_utime: now, render_ms, encode_ms };
                // A full channel (the feed thread has not taken the last one) drops it.
                let _ = out.try_send(Out::Frame(frame));
            }
            Err(why) => tracing::warn!("panel: a live frame failed: {why}"),
        }
        // The frame's CPU time, its wall time where /proc cannot say.
        let cost = match (cpu_before, cpu_ns(&threads)) {
            (Some(a), Some(b)) => Duration::from_nanos(b.saturating_sub(a)),
            _ => started.elapsed(),
        };
        live.busy_us.fetch_add(cost.as_micros() as u64, Ordering::Relaxed);
        let due = started + setup.period;
        next = due.max(started + cost.div_f64(budget));
        // Frame times passed over whole: a frame only late is not dropped.
        let missed = (next - due).as_secs_f64() / setup.period.as_secs_f64();
        live.dropped.fetch_add(missed.floor() as u64, Ordering::Relaxed);
    }
}

/// The newest state, mocap frame and proposal, left by the panel's feed thread for the
/// live view.
///
/// The live view shares no lock with anything but the feed thread, which never waits for
/// it (`try_lock`): it takes no bus subscription of its own — a subscription's queue is
/// locked by the bus's dispatcher for every message, and a thread of the lowest priority
/// preempted while holding that lock holds up the dispatch of every stream, the
/// controller's states included (this priority inversion doubled the controller's
/// state-to-command p99 when the live view read its own queues) — and it does not touch
/// the board or the frame the server reads (its frames and status go out through
/// [`Out`] on a channel).
#[derive(Debug, Default)]
pub(crate) struct Newest {
    pub(crate) state: Option<hrc::Ur10eState>,
    pub(crate) mocap: Option<hrc::MocapFrame>,
    /// The proposal shown: its id, the request checked and the alternative offered.
    pub(crate) proposal: Option<(i64, hrc::PredictionRequest, hrc::Alternative)>,
}

/// What the live view hands the feed thread.
#[derive(Debug)]
pub(crate) enum Out {
    /// Its status changed.
    Status(LiveStatus),
    /// A frame.
    Frame(Frame),
}

/// What is drawn for a proposal: its goal, its relaxed zones and the path of the
/// alternative it offers, traced from the synced state (the arm holds while the robot
/// asks). A request the twin would refuse draws the nominal zones only.
fn trace(
    predictor: &Predictor,
    snap: &Snapshot,
    cfg: &CellConfig,
    request: &hrc::PredictionRequest,
    alternative: &hrc::Alternative,
    nominal: &[f64],
) -> LiveOverlay {
    let Ok(spec) = alternative_spec(cfg, request, alternative) else {
        return LiveOverlay { goal_m: None, clearance_m: nominal.to_vec(), path: Vec::new() };
    };
    let path = match predictor.trace(snap, &spec) {
        Ok(t) => t.points.iter().map(|p| p.tcp_m).collect(),
        Err(e) => {
            tracing::warn!("panel: cannot trace the proposal: {e}");
            Vec::new()
        }
    };
    LiveOverlay { goal_m: Some(spec.goal_m), clearance_m: spec.clearance_m, path }
}
