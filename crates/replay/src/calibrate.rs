//! `hrc calibrate`: the twin's model of the robot fitted to a recorded run.
//!
//! **What is replayed.** Short windows of the log (0.3 s, 150 control periods): the
//! logged joint state at a window's start, then the logged command stream, each command
//! arriving when the state it answers was sampled (`state_seq`, on the robot
//! controller's clock: no wall clock, so a run faster than real time replays on its own
//! time), through a [`Plant`] with the candidate dynamics; its joint positions are
//! compared with the logged ones period by period. The commands of the latency before a
//! window are queued too, so that what is in flight at its start acts in it.
//!
//! **What is fitted** ([`RobotDynamics`]), the objective being the RMS joint error over
//! the fit windows:
//! 1. the command latency, with an immediate servo: a scan in 5 ms steps to 0.2 s,
//!    refined to 1 ms;
//! 2. the joint servo's response, the time constant τ of a first-order lag: a lag of τ
//!    delays a ramp by τ, so τ and the latency trade along a valley of the objective
//!    and only the corners of the command (starts, stops, a barrier braking) tell them
//!    apart. The search therefore moves along the valley, keeping latency + τ: a grid
//!    of τ from 0 to 160 ms, each with the sum scanned ±4 ms, then a golden-section
//!    search between the best point's neighbours and the latency refined to 1 ms;
//! 3. the joint-damping factor (a golden-section search on its logarithm), then the
//!    latency again.
//!
//! **Identified or not.** A fitted parameter is identified when moving it off the fit
//! (latency ±4 ms; damping ×/÷ 1.5; τ ×/÷ 1.5 ∓ 2 ms along the valley, the latency
//! taking up the difference) raises the objective by at least 2 % in both directions;
//! otherwise the log does not tell it (a velocity servo hides its damping), it is
//! reported as not identified and the calibration file leaves it out. A servo response
//! not identified leaves the whole delay to the latency.
//!
//! **The link masses are not fitted.** The robot's servo integrates its velocity error,
//! which cancels a gravity-compensation error within a tenth of a second; a replay that
//! starts a window without knowing that integral state sees the same arm whatever the
//! masses. Fitted anyway, on plants with masses ×0.8, ×1.0, ×1.1 and ×1.3, the factor
//! came out at 0.976–0.992 every time, each time with a sharp minimum: a value of the
//! replay's model, not of the robot. It is reported as not identified.
//!
//! **Held out.** Every third motion episode (by task id) is left out of the fit: its
//! windows measure the replay error before (nominal model) and after, and its episodes
//! are validated ([`crate::validate`]) with the nominal and with the calibrated twin.
//!
//! Memory is bounded for a log of any length: windows are kept at a stride that doubles
//! whenever more than [`MAX_WINDOWS`] have been collected.

use std::collections::VecDeque;
use std::path::Path;

use hrc_bus::log::LogError;
use hrc_msgs::{AnyMessage, hrc};
use hrc_twin::{Plant, PlantConfig, RobotDynamics, Scene, TwinError};

/// Control periods per window.
pub const WINDOW_PERIODS: usize = 150;
/// Most windows kept per part (fit, held out).
pub const MAX_WINDOWS: usize = 48;
/// The longest latency searched, s.
pub const MAX_LATENCY_S: f64 = 0.2;

/// A window of a recorded run.
#[derive(Debug, Clone, PartialEq)]
struct Window {
    /// Logged joint positions and velocities at the start.
    q0: [f64; 6],
    qd0: [f64; 6],
    /// The logged joint positions after each period.
    q: Vec<[f64; 6]>,
    /// Commands: (arrival after the window's start, s — negative before it; valid for,
    /// s; joint velocities).
    commands: Vec<(f64, f64, [f64; 6])>,
}

/// What the log gave.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Windows {
    fit: Vec<Window>,
    held_out: Vec<Window>,
    /// Task ids of the held-out motion episodes.
    pub held_out_tasks: Vec<i64>,
    /// Control period of the log, s (median spacing of the states).
    pub period_s: f64,
}

impl Windows {
    /// Windows in the fit and held out.
    pub fn counts(&self) -> (usize, usize) {
        (self.fit.len(), self.held_out.len())
    }
}

/// Why a log cannot be calibrated from.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrateError {
    /// The log could not be opened or read.
    #[error("cannot read the log: {0}")]
    Log(#[from] LogError),
    /// Too few windows of motion with commands to fit or to hold out.
    #[error(
        "the log has {fit} windows of commanded motion to fit and {held_out} to hold out; at least 4 and 1 are needed \
         (it needs HRC_UR10E_STATE and HRC_JOINT_VELOCITY_COMMAND during tasks on HRC_ACTIVE_TASK; it has {states} states, \
         {commands} commands, {tasks} task ids)"
    )]
    TooLittle {
        /// Fit windows.
        fit: usize,
        /// Held-out windows.
        held_out: usize,
        /// States read.
        states: u64,
        /// Commands read.
        commands: u64,
        /// Distinct task ids.
        tasks: u64,
    },
    /// The replay plant could not be built.
    #[error("cannot build the replay plant: {0}")]
    Twin(#[from] TwinError),
}

/// A state as the windows need it.
#[derive(Debug, Clone, Copy)]
struct StateRow {
    seq: i64,
    time_s: f64,
    q: [f64; 6],
    qd: [f64; 6],
    normal: bool,
}

/// A command: the state it answers, how long it is valid, the velocities.
#[derive(Debug, Clone, Copy)]
struct CommandRow {
    state_seq: i64,
    valid_for_s: f64,
    qd: [f64; 6],
}

/// Windows kept from a stream of them: every `stride`-th, the stride doubling (and every
/// other window dropped) whenever more than [`MAX_WINDOWS`] are held.
#[derive(Debug)]
struct Sample {
    windows: Vec<Window>,
    stride: usize,
    seen: usize,
}

impl Sample {
    fn new() -> Self {
        Sample { windows: Vec::new(), stride: 1, seen: 0 }
    }

    fn offer(&mut self, w: Window) {
        self.seen += 1;
        if !(self.seen - 1).is_multiple_of(self.stride) {
            return;
        }
        self.windows.push(w);
        if self.windows.len() > MAX_WINDOWS {
            let mut k = 0;
            self.windows.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            self.stride *= 2;
        }
    }
}

/// Collects windows while the log streams by.
struct Collector {
    /// The newest states, enough for a window and the latency before it.
    states: VecDeque<StateRow>,
    commands: VecDeque<CommandRow>,
    task_id: Option<i64>,
    task_index: usize,
    motion: bool,
    /// States since the last window was cut.
    since_cut: usize,
    fit: Sample,
    held_out: Sample,
    held_out_tasks: Vec<i64>,
    spacing: Vec<f64>,
    counts: (u64, u64, u64),
}

/// Whether motion episode `index` (0-based) is held out of the fit.
fn held_out(index: usize) -> bool {
    index % 3 == 2
}

impl Collector {
    fn new() -> Self {
        Collector {
            states: VecDeque::new(),
            commands: VecDeque::new(),
            task_id: None,
            task_index: 0,
            motion: false,
            since_cut: 0,
            fit: Sample::new(),
            held_out: Sample::new(),
            held_out_tasks: Vec::new(),
            spacing: Vec::new(),
            counts: (0, 0, 0),
        }
    }

    fn on_message(&mut self, m: &AnyMessage) {
        match m {
            AnyMessage::ActiveTask(t) if self.task_id != Some(t.task_id) => {
                self.counts.2 += 1;
                self.task_id = Some(t.task_id);
                let was_motion = self.motion;
                self.motion = matches!(t.kind, hrc::ActiveTask::KIND_POSITION | hrc::ActiveTask::KIND_HOME);
                if was_motion {
                    self.task_index += 1;
                }
                if self.motion && held_out(self.task_index) {
                    self.held_out_tasks.push(t.task_id);
                }
                self.since_cut = 0;
            }
            AnyMessage::Ur10eState(s) => {
                self.counts.0 += 1;
                if !(s.q_rad.iter().chain(&s.qd_radps).all(|v| v.is_finite()) && s.controller_time_s.is_finite()) {
                    return;
                }
                if let Some(last) = self.states.back()
                    && (s.seq != last.seq + 1 || s.controller_time_s <= last.time_s)
                {
                    // A gap: windows never span one.
                    self.states.clear();
                    self.since_cut = 0;
                }
                if let Some(last) = self.states.back()
                    && self.spacing.len() < 4096
                {
                    self.spacing.push(s.controller_time_s - last.time_s);
                }
                self.states.push_back(StateRow {
                    seq: s.seq,
                    time_s: s.controller_time_s,
                    q: s.q_rad,
                    qd: s.qd_radps,
                    normal: s.safety_mode == hrc::Ur10eState::SAFETY_MODE_NORMAL,
                });
                let keep = 2 * WINDOW_PERIODS + 1;
                while self.states.len() > keep {
                    self.states.pop_front();
                }
                self.since_cut += 1;
                if self.motion && self.since_cut > WINDOW_PERIODS && self.states.len() >= keep {
                    self.cut();
                }
            }
            AnyMessage::JointVelocityCommand(c) => {
                self.counts.1 += 1;
                self.commands.push_back(CommandRow {
                    state_seq: c.state_seq,
                    valid_for_s: (c.valid_until_utime - c.utime) as f64 * 1e-6,
                    qd: c.qd_radps,
                });
                while self.commands.len() > 4 * WINDOW_PERIODS {
                    self.commands.pop_front();
                }
            }
            _ => {}
        }
    }

    /// The newest `WINDOW_PERIODS + 1` states as a window, with the states before them
    /// as the latency's lead-in.
    fn cut(&mut self) {
        self.since_cut = 0;
        let n = self.states.len();
        let start = n - (WINDOW_PERIODS + 1);
        let s0 = self.states[start];
        let rows: Vec<StateRow> = self.states.iter().skip(start).copied().collect();
        if rows.iter().any(|r| !r.normal) {
            return;
        }
        let lead_in_s = MAX_LATENCY_S + 0.01;
        let time_of = |seq: i64| self.states.iter().find(|r| r.seq == seq).map(|r| r.time_s);
        let commands: Vec<(f64, f64, [f64; 6])> = self
            .commands
            .iter()
            .filter_map(|c| time_of(c.state_seq).map(|t| (t - s0.time_s, c.valid_for_s, c.qd)))
            .filter(|(t, _, _)| *t >= -lead_in_s && *t < rows[WINDOW_PERIODS].time_s - s0.time_s)
            .collect();
        let moving = commands.iter().any(|(t, _, qd)| *t >= 0.0 && qd.iter().any(|v| v.abs() > 0.05));
        if !moving || commands.iter().filter(|(t, _, _)| *t >= 0.0).count() < WINDOW_PERIODS / 2 {
            return;
        }
        let w = Window { q0: s0.q, qd0: s0.qd, q: rows[1..].iter().map(|r| r.q).collect(), commands };
        if held_out(self.task_index) { self.held_out.offer(w) } else { self.fit.offer(w) }
    }
}

/// Reads the windows of the log at `path` (streamed; a damaged log salvaged).
pub fn windows(path: &Path, progress: &mut dyn FnMut(u64, u64)) -> Result<Windows, CalibrateError> {
    let mut c = Collector::new();
    crate::stream(path, progress, |event| {
        if let Ok(m) = AnyMessage::decode(&event.channel, &event.data) {
            c.on_message(&m);
        }
        Ok::<(), CalibrateError>(())
    })?;
    let (fit, held) = (c.fit.windows.len(), c.held_out.windows.len());
    if fit < 4 || held < 1 {
        return Err(CalibrateError::TooLittle {
            fit,
            held_out: held,
            states: c.counts.0,
            commands: c.counts.1,
            tasks: c.counts.2,
        });
    }
    c.spacing.sort_by(f64::total_cmp);
    let period_s = c.spacing.get(c.spacing.len() / 2).copied().unwrap_or(hrc_twin::plant::UR_PERIOD_S);
    Ok(Windows { fit: c.fit.windows, held_out: c.held_out.windows, held_out_tasks: c.held_out_tasks, period_s })
}

/// The replay error of a set of windows under some dynamics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayError {
    /// RMS joint position error, rad.
    pub joint_rms_rad: f64,
}

/// Replays windows through plants of given dynamics; one plant per mass and damping,
/// its latency set per evaluation.
struct Replayer<'a> {
    scene: &'a Scene,
    period_s: f64,
    plant: Option<(f64, f64, Plant)>,
    evaluations: usize,
}

impl Replayer<'_> {
    fn error(&mut self, windows: &[Window], d: RobotDynamics) -> Result<ReplayError, CalibrateError> {
        self.evaluations += 1;
        let rebuild = !matches!(&self.plant, Some((m, k, _)) if *m == d.mass_scale && *k == d.damping_scale);
        if rebuild {
            let cfg = PlantConfig {
                mass_scale: d.mass_scale,
                damping_scale: d.damping_scale,
                period_s: self.period_s,
                ..PlantConfig::ideal()
            };
            let plant = Plant::from_scene(self.scene, cfg, hrc_config::HOME_Q_RAD)?;
            self.plant = Some((d.mass_scale, d.damping_scale, plant));
        }
        let Some((_, _, plant)) = self.plant.as_mut() else { unreachable!("built above") };
        plant.set_latency(d.latency_s)?;
        plant.set_servo_time_constant(d.servo_time_constant_s)?;
        let (mut sum, mut n) = (0.0, 0usize);
        for w in windows {
            plant.reset_to(&w.q0, &w.qd0);
            let t0 = plant.time_s();
            for (t, valid_for, qd) in &w.commands {
                plant.command_at(*qd, *valid_for, t0 + t);
            }
            for q_logged in &w.q {
                plant.step();
                let q = plant.true_q();
                sum += q.iter().zip(q_logged).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
                n += 6;
            }
        }
        Ok(ReplayError { joint_rms_rad: (sum / n.max(1) as f64).sqrt() })
    }
}

/// A fitted parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fitted {
    /// Its value (the nominal one when not identified).
    pub value: f64,
    /// Whether the log identified it.
    pub identified: bool,
    /// How much the objective rose when the parameter was moved off the fit, the smaller
    /// of the two directions (0.05: 5 %); `None` for a parameter not fitted.
    pub sensitivity: Option<f64>,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The command latency, s.
    pub latency_s: Fitted,
    /// The link-mass factor (not fitted: see the module documentation).
    pub mass_scale: Fitted,
    /// The joint-damping factor.
    pub damping_scale: Fitted,
    /// The time constant of the joints' response, s.
    pub servo_time_constant_s: Fitted,
    /// The dynamics the twin takes: identified parameters fitted, the rest nominal.
    pub dynamics: RobotDynamics,
    /// Replay error of the fit windows, nominal and fitted.
    pub fit_error: (ReplayError, ReplayError),
    /// Replay error of the held-out windows, nominal and fitted.
    pub held_out_error: (ReplayError, ReplayError),
    /// Plant replays of all windows the search ran.
    pub evaluations: usize,
}

/// Relative rise of the objective that makes a parameter identified.
pub const IDENTIFIED_RISE: f64 = 0.02;

/// Servo time constants tried first, s (each with the latency that keeps their sum).
const SERVO_GRID_S: [f64; 8] = [0.0, 0.002, 0.005, 0.01, 0.02, 0.04, 0.08, 0.16];

/// Fits the dynamics to the windows.
pub fn fit(scene: &Scene, w: &Windows) -> Result<Fit, CalibrateError> {
    let mut r = Replayer { scene, period_s: w.period_s, plant: None, evaluations: 0 };
    let windows = &w.fit;
    let mut d = RobotDynamics::NOMINAL;
    let nominal_fit = r.error(windows, d)?;
    d.latency_s = scan_latency(&mut r, windows, d, 0.0, MAX_LATENCY_S, 0.005)?;
    d.latency_s = scan_latency(&mut r, windows, d, d.latency_s - 0.004, d.latency_s + 0.004, 0.001)?;
    d = fit_servo(&mut r, windows, d)?;
    let rise = |r: &mut Replayer<'_>, best: RobotDynamics, a: RobotDynamics, b: RobotDynamics| {
        let best = r.error(windows, best)?.joint_rms_rad;
        let (ea, eb) = (r.error(windows, a)?.joint_rms_rad, r.error(windows, b)?.joint_rms_rad);
        Ok::<f64, CalibrateError>(ea.min(eb) / best.max(1e-12) - 1.0)
    };
    // The damping, judged at its own fit; kept (and the delay fitted again with it) only
    // if the log identifies it, so that the latency is never fitted to a damping the
    // calibration then leaves out.
    let damped = RobotDynamics {
        damping_scale: golden(&mut r, windows, d, |d, v| RobotDynamics { damping_scale: v, ..d }, 0.2, 5.0)?,
        ..d
    };
    let k = damped.damping_scale;
    let s_damp = rise(
        &mut r,
        damped,
        RobotDynamics { damping_scale: k / 1.5, ..damped },
        RobotDynamics { damping_scale: k * 1.5, ..damped },
    )?;
    if s_damp >= IDENTIFIED_RISE {
        d = fit_servo(&mut r, windows, damped)?;
    }
    let s_lat = rise(
        &mut r,
        d,
        RobotDynamics { latency_s: (d.latency_s - 0.004).max(0.0), ..d },
        RobotDynamics { latency_s: d.latency_s + 0.004, ..d },
    )?;
    // Along the valley: the latency takes up what the time constant gives away.
    let tau = d.servo_time_constant_s;
    let s_servo = rise(&mut r, d, along_valley(d, (tau / 1.5 - 0.002).max(0.0)), along_valley(d, tau * 1.5 + 0.002))?;
    let fitted = |value: f64, nominal: f64, sensitivity: f64| {
        let identified = sensitivity >= IDENTIFIED_RISE;
        Fitted { value: if identified { value } else { nominal }, identified, sensitivity: Some(sensitivity) }
    };
    let mut latency_s = fitted(d.latency_s, 0.0, s_lat);
    let mass_scale = Fitted { value: 1.0, identified: false, sensitivity: None };
    let damping_scale = fitted(k, 1.0, s_damp);
    let servo_time_constant_s = fitted(tau, 0.0, s_servo);
    if !servo_time_constant_s.identified {
        // The servo left immediate: the latency alone stands for the delay.
        latency_s.value = along_valley(d, 0.0).latency_s;
    }
    let dynamics = RobotDynamics {
        latency_s: latency_s.value,
        mass_scale: mass_scale.value,
        damping_scale: damping_scale.value,
        servo_time_constant_s: servo_time_constant_s.value,
    };
    let fit_error = (nominal_fit, r.error(windows, dynamics)?);
    let held_out_error = (r.error(&w.held_out, RobotDynamics::NOMINAL)?, r.error(&w.held_out, dynamics)?);
    Ok(Fit {
        latency_s,
        mass_scale,
        damping_scale,
        servo_time_constant_s,
        dynamics,
        fit_error,
        held_out_error,
        evaluations: r.evaluations,
    })
}

/// `d` with the servo time constant `tau_s` and the latency that keeps their sum (to
/// first order, a lag of τ delays a ramp by τ: the two trade along a valley of the
/// objective), the latency kept within `[0, MAX_LATENCY_S]`.
fn along_valley(d: RobotDynamics, tau_s: f64) -> RobotDynamics {
    let sum = d.latency_s + d.servo_time_constant_s;
    RobotDynamics { latency_s: (sum - tau_s).clamp(0.0, MAX_LATENCY_S), servo_time_constant_s: tau_s, ..d }
}

/// The servo time constant and latency that replay `windows` best, from `d` (its
/// latency fitted with an immediate servo). First the grid [`SERVO_GRID_S`] along the
/// valley, each with the sum scanned ±4 ms in 2 ms steps; then a golden-section search
/// along the valley between the best point's neighbours, and the sum to 1 ms. The
/// valley is narrow across (1 ms off the sum doubles the error) and the latency acts in
/// whole physics steps, so a search along it at a sum 1 ms off settles τ several ms
/// off: last, each latency in 1 ms steps within ±5 ms of that point gets its own
/// golden-section search of τ within ±4 ms of what keeps the sum.
fn fit_servo(r: &mut Replayer<'_>, windows: &[Window], d: RobotDynamics) -> Result<RobotDynamics, CalibrateError> {
    let mut best = (f64::INFINITY, d, 0);
    for (k, &tau) in SERVO_GRID_S.iter().enumerate() {
        let mut c = along_valley(d, tau);
        c.latency_s = scan_latency(r, windows, c, c.latency_s - 0.004, c.latency_s + 0.004, 0.002)?;
        let e = r.error(windows, c)?.joint_rms_rad;
        if e < best.0 {
            best = (e, c, k);
        }
    }
    let (mut e_best, mut d, k) = best;
    if k == 0 {
        d.latency_s = scan_latency(r, windows, d, d.latency_s - 0.003, d.latency_s + 0.003, 0.001)?;
        return Ok(d);
    }
    let max_tau = hrc_config::calibration::MAX_SERVO_TIME_CONSTANT_S;
    // Along the valley between the grid's neighbours of the best, then the sum to 1 ms.
    let (lo, hi) = (SERVO_GRID_S[k - 1].max(0.001), SERVO_GRID_S.get(k + 1).copied().unwrap_or(max_tau));
    d = along_valley(d, golden(r, windows, d, along_valley, lo, hi)?);
    d.latency_s = scan_latency(r, windows, d, d.latency_s - 0.003, d.latency_s + 0.003, 0.001)?;
    e_best = e_best.min(r.error(windows, d)?.joint_rms_rad);
    let sum = d.latency_s + d.servo_time_constant_s;
    let center_ms = (d.latency_s * 1e3).round() as i64;
    for l_ms in center_ms - 5..=center_ms + 5 {
        let latency_s = l_ms as f64 * 1e-3;
        let (lo, hi) = ((sum - latency_s - 0.004).max(0.0005), (sum - latency_s + 0.004).min(max_tau));
        if !(0.0..=MAX_LATENCY_S).contains(&latency_s) || hi <= lo {
            continue;
        }
        let c = RobotDynamics { latency_s, ..d };
        let tau = golden(r, windows, c, |d, v| RobotDynamics { servo_time_constant_s: v, ..d }, lo, hi)?;
        let c = RobotDynamics { servo_time_constant_s: tau, ..c };
        let e = r.error(windows, c)?.joint_rms_rad;
        if e < e_best {
            (e_best, d) = (e, c);
        }
    }
    Ok(d)
}

/// The latency in `[from, to]` (within `[0, MAX_LATENCY_S]`) at `step` that replays
/// `windows` best, the rest of `d` kept.
fn scan_latency(
    r: &mut Replayer<'_>,
    windows: &[Window],
    d: RobotDynamics,
    from: f64,
    to: f64,
    step: f64,
) -> Result<f64, CalibrateError> {
    let mut best = (f64::INFINITY, d.latency_s);
    let mut k = 0;
    loop {
        let l = from.max(0.0) + k as f64 * step;
        if l > to.min(MAX_LATENCY_S) + 1e-9 {
            break;
        }
        let e = r.error(windows, RobotDynamics { latency_s: l, ..d })?.joint_rms_rad;
        if e < best.0 {
            best = (e, l);
        }
        k += 1;
    }
    Ok(best.1)
}

/// Golden-section search of `set(d, v)` for `v` in `[lo, hi]` on a log scale.
fn golden(
    r: &mut Replayer<'_>,
    windows: &[Window],
    d: RobotDynamics,
    set: impl Fn(RobotDynamics, f64) -> RobotDynamics,
    lo: f64,
    hi: f64,
) -> Result<f64, CalibrateError> {
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    let mut j = |v: f64| r.error(windows, set(d, v.exp())).map(|e| e.joint_rms_rad);
    let (mut a, mut b) = (lo.ln(), hi.ln());
    let mut c = b - phi * (b - a);
    let mut e = a + phi * (b - a);
    let (mut fc, mut fe) = (j(c)?, j(e)?);
    for _ in 0..14 {
        if fc < fe {
            b = e;
            e = c;
            fe = fc;
            c = b - phi * (b - a);
            fc = j(c)?;
        } else {
            a = c;
            c = e;
            fc = fe;
            e = a + phi * (b - a);
            fe = j(e)?;
        }
    }
    Ok(((a + b) / 2.0).exp())
}
