//! `hrc validate`: every motion of a recorded run predicted again in the twin from what
//! the log shows at its start, and compared with what the log shows happened.
//!
//! **Episodes.** An episode starts with the first `HRC_ACTIVE_TASK` of a new task id and
//! ends at the next new id or at the end of the log. Position and home tasks are motion
//! episodes; holds and stops end one and are counted, not predicted.
//!
//! **The prediction** starts from the twin's own synchronised view at the moment the task
//! was logged: every state and mocap frame before it goes through
//! `hrc_twin::twin_node::TwinSync` exactly as on the bus (ages from the samples' own
//! stamps, with the logger's receive time as "now"), the task through the controller's
//! task rules (`hrc_control::task_from_msg`), and the nominal rollout is traced
//! (`Predictor::trace`). A twin that would have refused (stale input, a task the rules
//! reject) gives an episode that is reported with the reason and left out of the
//! agreement.
//!
//! **What happened** comes from the log alone, not from the controller's own report: the
//! tool centre point by forward kinematics of the logged joint positions (the model the
//! twin and the controller use), the clearances from those positions and the tracked
//! bodies (`hrc_config::Clearances`), time from the robot controller's own clock
//! (`controller_time_s`: RTDE's timestamp on a UR10e, simulated time on the simulated
//! robot, so that a run faster than real time is judged on its own time) since the
//! newest state before the task.
//!
//! **Compared over one window**, `[0, horizon]` from the task's snapshot, or to the
//! episode's end when that comes first: reached (the tool within the task's tolerance of
//! the goal) and when; the smallest clearance to the objects and to the operator up to
//! the reach, or over the whole window when not reached (the rollout ends at the reach
//! too); the distance from the goal at the window's end; and the RMS distance between the
//! predicted and the recorded tool path at the recorded states' times (the predicted
//! path holds its last point after it ends). The verdicts agree when the prediction was
//! feasible exactly when the recorded motion reached its goal without leaving the robot's
//! normal safety mode.

use std::path::Path;

use hrc_bus::log::LogError;
use hrc_config::{Clearances, fill_obstacles};
use hrc_msgs::{AnyMessage, ChannelError, hrc};
use hrc_twin::predictor::{PredictError, PredictionSpec, Predictor, Snapshot, TracePoint, Traced};
use hrc_twin::twin_node::TwinSync;

/// How episodes are compared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The window each episode is predicted and judged over, s.
    pub horizon_s: f64,
}

/// The outcome of one motion, predicted or recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The tool came within the task's tolerance of the goal in the window.
    pub reached: bool,
    /// When, s after the snapshot.
    pub time_to_goal_s: Option<f64>,
    /// Smallest arm–object surface distance, m (∞ without objects).
    pub min_clearance_m: f64,
    /// Smallest arm–operator surface distance, m.
    pub min_operator_distance_m: f64,
    /// Distance from the goal at the window's end, m.
    pub final_error_m: f64,
    /// The motion succeeded: for a prediction its verdict (reached, no limit crossed, no
    /// contact); for a recording, reached without leaving normal safety mode.
    pub success: bool,
}

/// One motion episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The task id.
    pub task_id: i64,
    /// The task's label.
    pub label: String,
    /// When the task was logged, µs since the epoch.
    pub start_utime: i64,
    /// The goal, world frame, m.
    pub goal_m: [f64; 3],
    /// What the twin predicted, or why it would not have predicted.
    pub predicted: Result<Outcome, String>,
    /// What the log shows.
    pub actual: Outcome,
    /// The verdicts match (`None` when there is no prediction).
    pub agree: Option<bool>,
    /// RMS distance between the predicted and the recorded tool path, m.
    pub tcp_rms_error_m: Option<f64>,
    /// The predicted path, one point per control period (empty without a prediction).
    pub predicted_path: Vec<TracePoint>,
    /// The recorded path, one point per state in the window (time since the newest
    /// state before the task).
    pub actual_path: Vec<TracePoint>,
    /// The twin's view the prediction started from (`None` without a prediction).
    pub start: Option<Snapshot>,
    /// The clearance in force per configured object, m (configuration order).
    pub clearance_m: Vec<f64>,
}

/// What a validation read and found.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Report {
    /// Every motion episode, in log order; their paths and start are left empty (each
    /// episode is handed, paths and all, to the caller as it ends).
    pub episodes: Vec<Episode>,
    /// Tasks that were holds or stops.
    pub other_tasks: u64,
    /// Events read.
    pub events: u64,
    /// Robot states read.
    pub states: u64,
    /// Mocap frames read.
    pub mocap_frames: u64,
    /// Active tasks read (repeats included).
    pub tasks: u64,
    /// Events of channels this project has no type for.
    pub foreign_events: u64,
    /// Events of project channels that did not decode.
    pub undecodable: u64,
    /// Damaged stretches of the log skipped, and their bytes.
    pub damaged_regions: u64,
    /// Bytes skipped in them.
    pub bytes_skipped: u64,
    /// Bytes of the log.
    pub log_bytes: u64,
}

impl Report {
    /// Episodes whose verdicts agree, and episodes with a prediction.
    pub fn agreement(&self) -> (usize, usize) {
        let judged = self.episodes.iter().filter_map(|e| e.agree);
        let (mut matched, mut total) = (0, 0);
        for a in judged {
            total += 1;
            matched += usize::from(a);
        }
        (matched, total)
    }
}

/// Why a log cannot be validated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ValidateError {
    /// The log could not be opened or read.
    #[error("cannot read the log: {0}")]
    Log(#[from] LogError),
    /// The log lacks what an episode needs.
    #[error("{} has no {}: nothing to validate (it holds {})", log, missing.join(", no "), describe(found))]
    Missing {
        /// The log.
        log: String,
        /// What is missing: "robot state (HRC_UR10E_STATE)", …
        missing: Vec<&'static str>,
        /// The channels it has, with their event counts.
        found: Vec<(String, u64)>,
    },
    /// The horizon is not a positive duration the predictor accepts.
    #[error("the horizon must be in (0, {max}] s, got {value}")]
    Horizon {
        /// The value given.
        value: f64,
        /// The longest the predictor simulates.
        max: f64,
    },
}

fn describe(found: &[(String, u64)]) -> String {
    if found.is_empty() {
        return "no events".to_owned();
    }
    found.iter().map(|(c, n)| format!("{n} × {c}")).collect::<Vec<_>>().join(", ")
}

/// The episode being recorded.
struct Open {
    episode: Episode,
    tolerance_m: f64,
    /// The robot controller's time of the newest state before the task, s (the time
    /// origin of the window).
    t0_s: f64,
    /// The robot left normal safety mode before reaching.
    safety_stop: bool,
}

/// Replays a log into the twin's view of the cell and validates each motion episode.
pub struct Validator<'p> {
    predictor: &'p Predictor,
    settings: Settings,
    sync: TwinSync,
    clearances: Clearances,
    obstacles: Vec<hrc_cbf::Obstacle>,
    distances: Vec<f64>,
    /// The robot controller's time of the newest state, s.
    last_state_time_s: Option<f64>,
    /// The configured clearance of every object (the distances do not depend on it).
    clearance_m: Vec<f64>,
    task_id: Option<i64>,
    open: Option<Open>,
    report: Report,
}

impl std::fmt::Debug for Validator<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Validator").field("settings", &self.settings).field("task_id", &self.task_id).finish()
    }
}

impl<'p> Validator<'p> {
    /// A validator that predicts with `predictor` (its configuration is the cell's).
    pub fn new(predictor: &'p Predictor, settings: Settings) -> Result<Validator<'p>, ValidateError> {
        let max = hrc_twin::predictor::MAX_HORIZON_S;
        if !(settings.horizon_s.is_finite() && settings.horizon_s > 0.0 && settings.horizon_s <= max) {
            return Err(ValidateError::Horizon { value: settings.horizon_s, max });
        }
        let cfg = predictor.config();
        let n = cfg.tracked_bodies().count();
        let clearance_m = cfg.obstacles.iter().map(|o| o.clearance_m).collect();
        Ok(Validator {
            predictor,
            sync: TwinSync::new(cfg),
            clearances: Clearances::new(predictor.robot_model().clone()),
            obstacles: Vec::with_capacity(n),
            distances: Vec::with_capacity(n),
            settings,
            last_state_time_s: None,
            clearance_m,
            task_id: None,
            open: None,
            report: Report::default(),
        })
    }

    /// Takes one decoded message logged at `log_utime`; an episode that ends with it is
    /// handed to `done`.
    pub fn on_message(&mut self, message: &AnyMessage, log_utime: i64, done: &mut dyn FnMut(&Episode)) {
        match message {
            AnyMessage::Ur10eState(s) => {
                self.report.states += 1;
                self.sync.on_state(s, log_utime);
                if s.q_rad.iter().all(|v| v.is_finite()) && s.controller_time_s.is_finite() {
                    self.record(s);
                    self.last_state_time_s = Some(s.controller_time_s);
                }
            }
            AnyMessage::Mocap(f) => {
                self.report.mocap_frames += 1;
                self.sync.on_mocap(f, log_utime);
            }
            AnyMessage::ActiveTask(t) => {
                self.report.tasks += 1;
                if self.task_id != Some(t.task_id) {
                    self.task_id = Some(t.task_id);
                    self.close(done);
                    self.start(t, log_utime);
                }
            }
            _ => {}
        }
    }

    /// Ends the open episode (the end of the log) and returns the report.
    pub fn finish(mut self, done: &mut dyn FnMut(&Episode)) -> Report {
        self.close(done);
        self.report
    }

    fn start(&mut self, t: &hrc::ActiveTask, log_utime: i64) {
        if !matches!(t.kind, hrc::ActiveTask::KIND_POSITION | hrc::ActiveTask::KIND_HOME) {
            self.report.other_tasks += 1;
            return;
        }
        let nan = f64::NAN;
        let mut episode = Episode {
            task_id: t.task_id,
            label: t.label.clone(),
            start_utime: log_utime,
            goal_m: t.goal_m,
            predicted: Err(String::new()),
            actual: Outcome {
                reached: false,
                time_to_goal_s: None,
                min_clearance_m: f64::INFINITY,
                min_operator_distance_m: f64::INFINITY,
                final_error_m: nan,
                success: false,
            },
            agree: None,
            tcp_rms_error_m: None,
            predicted_path: Vec::new(),
            actual_path: Vec::new(),
            start: None,
            clearance_m: Vec::new(),
        };
        let mut tolerance_m = t.goal_tolerance_m;
        episode.predicted = match hrc_control::task_from_msg(self.predictor.config(), t) {
            Err(e) => Err(format!("the task rules reject it: {}", e.reason)),
            Ok(task) => {
                tolerance_m = task.tolerance_m;
                match self.sync.staleness(log_utime) {
                    Some(why) => Err(format!("the twin would not predict: {why}")),
                    None => {
                        let spec = PredictionSpec {
                            goal_m: t.goal_m,
                            tolerance_m: task.tolerance_m,
                            speed_scale: task.speed_scale,
                            clearance_m: task.clearance_m,
                            horizon_s: self.settings.horizon_s,
                            allow_relaxation: false,
                            max_alternatives: 0,
                        };
                        let snapshot = self.sync.snapshot();
                        match self.predictor.trace(&snapshot, &spec) {
                            Ok(traced) => {
                                let outcome = predicted_outcome(&traced);
                                episode.predicted_path = traced.points;
                                episode.start = Some(snapshot);
                                episode.clearance_m = spec.clearance_m;
                                Ok(outcome)
                            }
                            Err(e @ PredictError::NonFinite(_)) => Err(format!("the twin would not predict: {e}")),
                            Err(e) => Err(format!("the twin refuses the task: {e}")),
                        }
                    }
                }
            }
        };
        let Some(t0_s) = self.last_state_time_s else {
            episode.predicted = Err("no robot state before the task".to_owned());
            self.open = Some(Open { episode, tolerance_m, t0_s: f64::INFINITY, safety_stop: false });
            return;
        };
        self.open = Some(Open { episode, tolerance_m, t0_s, safety_stop: false });
    }

    /// A state inside the open episode's window: the recorded path and outcome.
    fn record(&mut self, s: &hrc::Ur10eState) {
        let Some(open) = self.open.as_mut() else { return };
        let t_s = s.controller_time_s - open.t0_s;
        if !(0.0..=self.settings.horizon_s).contains(&t_s) {
            return;
        }
        let bodies = self.sync.bodies();
        if bodies.iter().any(|b| b.last_utime.is_none()) {
            return;
        }
        fill_obstacles(self.predictor.config(), &self.clearance_m, |k| bodies[k].pose(), &mut self.obstacles);
        self.clearances.distances(&s.q_rad, &self.obstacles, &mut self.distances);
        let tcp_m = self.clearances.tcp_world_m();
        let goal_error_m = distance(&tcp_m, &open.episode.goal_m);
        let operator_distance_m = self.distances.first().copied().unwrap_or(f64::INFINITY);
        let object_distance_m = self.distances.iter().skip(1).copied().fold(f64::INFINITY, f64::min);
        let q_rad = s.q_rad;
        open.episode.actual_path.push(TracePoint {
            t_s,
            q_rad,
            tcp_m,
            goal_error_m,
            object_distance_m,
            operator_distance_m,
        });
        let a = &mut open.episode.actual;
        a.final_error_m = goal_error_m;
        if a.reached {
            return;
        }
        open.safety_stop |= s.safety_mode != hrc::Ur10eState::SAFETY_MODE_NORMAL;
        a.min_clearance_m = a.min_clearance_m.min(object_distance_m);
        a.min_operator_distance_m = a.min_operator_distance_m.min(operator_distance_m);
        if goal_error_m <= open.tolerance_m {
            a.reached = true;
            a.time_to_goal_s = Some(t_s);
        }
    }

    fn close(&mut self, done: &mut dyn FnMut(&Episode)) {
        let Some(open) = self.open.take() else { return };
        let mut e = open.episode;
        e.actual.success = e.actual.reached && !open.safety_stop;
        if let Ok(p) = &e.predicted {
            e.agree = Some(p.success == e.actual.success);
            e.tcp_rms_error_m = rms_path_error(&e.predicted_path, &e.actual_path);
        }
        done(&e);
        e.predicted_path = Vec::new();
        e.actual_path = Vec::new();
        e.start = None;
        self.report.episodes.push(e);
    }
}

fn predicted_outcome(traced: &Traced) -> Outcome {
    let r = &traced.rollout;
    Outcome {
        reached: r.reached,
        time_to_goal_s: r.time_to_goal_s,
        min_clearance_m: r.min_distance_m.iter().copied().fold(f64::INFINITY, f64::min),
        min_operator_distance_m: r.min_operator_distance_m,
        final_error_m: r.final_error_m,
        success: traced.feasible,
    }
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

/// The point of a traced path nearest `t_s` (the path sampled at its own period, held at
/// its last point after it ends); `None` for an empty path.
pub fn point_at(path: &[TracePoint], t_s: f64) -> Option<&TracePoint> {
    let (first, last) = (path.first()?, path.last()?);
    let dt = if path.len() > 1 { (last.t_s - first.t_s) / (path.len() - 1) as f64 } else { 1.0 };
    let k = ((t_s - first.t_s) / dt).round().max(0.0) as usize;
    path.get(k.min(path.len() - 1))
}

/// RMS of the distance between the recorded tool and the predicted one at the same time.
fn rms_path_error(predicted: &[TracePoint], actual: &[TracePoint]) -> Option<f64> {
    let squares: Vec<f64> = actual
        .iter()
        .map(|a| point_at(predicted, a.t_s).map(|p| distance(&p.tcp_m, &a.tcp_m).powi(2)))
        .collect::<Option<_>>()?;
    (!squares.is_empty()).then(|| (squares.iter().sum::<f64>() / squares.len() as f64).sqrt())
}

/// Validates every motion episode of the log at `path`: streamed, a damaged log salvaged
/// (the damage is in the report), each episode handed to `done` as it ends (with its
/// paths, which the report leaves out); `progress` gets (bytes read, bytes in all).
pub fn validate_log(
    path: &Path,
    predictor: &Predictor,
    settings: Settings,
    done: &mut dyn FnMut(&Episode),
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Report, ValidateError> {
    let mut v = Validator::new(predictor, settings)?;
    let (mut foreign, mut undecodable) = (0u64, 0u64);
    let mut found: std::collections::BTreeMap<String, u64> = std::collections::BTreeMap::new();
    let streamed = crate::stream(path, progress, |event| {
        if found.len() < 64 || found.contains_key(&event.channel) {
            *found.entry(event.channel.clone()).or_default() += 1;
        }
        match AnyMessage::decode(&event.channel, &event.data) {
            Ok(m) => v.on_message(&m, event.utime, done),
            Err(ChannelError::UnknownChannel(_)) => foreign += 1,
            Err(_) => undecodable += 1,
        }
        Ok::<(), ValidateError>(())
    })?;
    let (states, frames, tasks) = (v.report.states, v.report.mocap_frames, v.report.tasks);
    let mut missing = Vec::new();
    if states == 0 {
        missing.push("robot state (HRC_UR10E_STATE)");
    }
    if frames == 0 && predictor.config().tracked_bodies().next().is_some() {
        missing.push("mocap (HRC_MOCAP)");
    }
    if tasks == 0 {
        missing.push("tasks (HRC_ACTIVE_TASK)");
    }
    if !missing.is_empty() {
        return Err(ValidateError::Missing {
            log: path.display().to_string(),
            missing,
            found: found.into_iter().collect(),
        });
    }
    let mut report = v.finish(done);
    report.events = streamed.events;
    report.foreign_events = foreign;
    report.undecodable = undecodable;
    report.damaged_regions = streamed.damaged_regions;
    report.bytes_skipped = streamed.bytes_skipped;
    report.log_bytes = streamed.log_bytes;
    Ok(report)
}
