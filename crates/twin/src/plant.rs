//! The simulated robot: a MuJoCo instance of the cell that plays the real UR10e.
//!
//! It is deliberately not the twin's model: link masses and joint damping can be scaled,
//! commands arrive after a latency and are followed through a lagging servo
//! (`ServoLag`), and measurements carry noise, so that the twin's
//! predictions can be checked against something that behaves differently. Commands go
//! through the MJCF's velocity actuators, like speedj on the robot; a command that
//! expires is replaced by zero velocity.
//!
//! The robot's joint controller holds a commanded velocity under load: the plant adds an
//! integral term to the actuators' proportional velocity servo, so that the mismatched
//! gravity compensation of a scaled mass shows in transients but leaves no steady
//! velocity error (which the position task, proportional only, would turn into a
//! standing offset of about a centimetre). The twin's ideal model needs no such term.

use std::collections::VecDeque;

use hrc_config::Seeded;
use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

use crate::{Scene, TwinError};

/// Joint names of the arm in the MJCF, base to wrist.
pub const JOINTS: [&str; 6] =
    ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"];

/// Where the arm and the mocap bodies sit in a compiled model of the cell, resolved once
/// by name (the plant and the predictor index their data through it).
#[derive(Debug, Clone)]
pub(crate) struct CellIndex {
    /// qpos address of each arm joint.
    pub qpos_adr: [usize; 6],
    /// qvel address of each arm joint.
    pub dof_adr: [usize; 6],
    /// Velocity actuator of each arm joint.
    pub actuator: [usize; 6],
    /// How far each arm actuator's command may be from the joint's velocity, rad/s
    /// (below, above): what its torque limit (the MJCF's `forcerange`) allows, applied
    /// by [`CellIndex::servo`] instead of MuJoCo's clamp.
    pub servo_band_radps: [(f64, f64); 6],
    /// The shoulder body, root of the arm's subtree.
    pub shoulder: usize,
    /// Whether each geom belongs to the arm (a contact between an arm geom and another
    /// is an arm contact, for the twin's verdict and the plant's protective stop alike).
    pub geom_is_arm: Vec<bool>,
    /// Mocap bodies: (body name, mocap index).
    pub mocap: Vec<(String, usize)>,
}

impl CellIndex {
    /// Finds the cell's joints, actuators and mocap bodies in `model`, and moves the arm
    /// actuators' torque limits from MuJoCo's clamp to [`CellIndex::servo`] (see there
    /// why): the model is changed, the limits themselves are not.
    pub(crate) fn resolve(model: &mut MjModel) -> Result<Self, TwinError> {
        let id = |kind, name: &str| {
            model
                .name_to_id(kind, name)
                .ok_or_else(|| TwinError::MissingName { kind: format!("{kind:?}"), name: name.to_owned() })
        };
        let mut qpos_adr = [0; 6];
        let mut dof_adr = [0; 6];
        let mut actuator = [0; 6];
        let mut servo_band_radps = [(f64::NEG_INFINITY, f64::INFINITY); 6];
        let h = model.ffi().opt.timestep;
        for (i, j) in JOINTS.iter().enumerate() {
            let jid = id(MjtObjBase::mjOBJ_JOINT, j)?;
            qpos_adr[i] = model.jnt_qposadr()[jid] as usize;
            dof_adr[i] = model.jnt_dofadr()[jid] as usize;
            let a = id(MjtObjBase::mjOBJ_ACTUATOR, &j.replace("_joint", ""))?;
            actuator[i] = a;
            let kv = model.actuator_gainprm()[a][0];
            let inertia = model.dof_m0()[dof_adr[i]];
            let [lo, hi] = model.actuator_forcerange()[a];
            if model.actuator_forcelimited()[a] && kv > 0.0 && inertia > 0.0 {
                // The implicit step gives the force kv (ctrl − qvel) I / (I + h kv): it
                // is the limit f at ctrl − qvel = f (1/kv + h/I).
                let band = |f: f64| f * (1.0 / kv + h / inertia);
                servo_band_radps[i] = (band(lo), band(hi));
            }
        }
        let shoulder = id(MjtObjBase::mjOBJ_BODY, "shoulder_link")?;
        let geom_is_arm = (0..model.ffi().ngeom as usize)
            .map(|g| is_arm_body(model, model.geom_bodyid()[g] as usize, shoulder))
            .collect();
        let mut mocap = Vec::new();
        for b in 0..model.ffi().nbody as usize {
            let m = model.body_mocapid()[b];
            if m >= 0
                && let Some(name) = model.id_to_name(MjtObjBase::mjOBJ_BODY, b)
            {
                mocap.push((name.to_owned(), m as usize));
            }
        }
        for &a in &actuator {
            model.actuator_forcelimited_mut()[a] = false;
        }
        Ok(CellIndex { qpos_adr, dof_adr, actuator, servo_band_radps, shoulder, geom_is_arm, mocap })
    }

    /// The velocity command of joint `i` for `desired_radps` at the joint's velocity
    /// `qvel_radps`, kept to what the actuator's torque limit allows.
    ///
    /// Why not MuJoCo's own clamp: a clamped actuator drops out of the implicit
    /// integrator's damping, and a wrist servo (kv 800 on a small inertia, 54 N·m) then
    /// overshoots by the whole torque limit every 1 ms step: its velocity alternated
    /// between two values 0.2–0.4 rad/s apart while its position barely moved (a
    /// simulated arm that reported 0.22 rad/s on a still wrist). Limiting the command
    /// instead keeps the servo's damping implicit, stable at any gain, and never
    /// overshoots. The band is computed with the joint's inertia at the model's
    /// reference pose (`dof_M0`, the arm stretched out, its largest for the shoulder
    /// and elbow): where the arm's inertia is smaller the torque stays below the limit,
    /// never above it (up to the coupling between joints). The plant and the twin both
    /// command through here.
    pub(crate) fn servo(&self, i: usize, desired_radps: f64, qvel_radps: f64) -> f64 {
        let (lo, hi) = self.servo_band_radps[i];
        desired_radps.clamp(qvel_radps + lo, qvel_radps + hi)
    }

    /// The mocap index of a body.
    pub(crate) fn mocap_id(&self, name: &str) -> Option<usize> {
        self.mocap.iter().find(|(n, _)| n == name).map(|(_, m)| *m)
    }
}

/// How a robot's dynamics differ from the scene's nominal model, as the plant plays them
/// and as a calibrated twin models them (`hrc calibrate` fits them to a log).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotDynamics {
    /// Delay between a command's arrival and its effect, s.
    pub latency_s: f64,
    /// Factor on every arm link's mass and inertia (the robot's gravity compensation
    /// assumes the nominal masses).
    pub mass_scale: f64,
    /// Factor on every arm joint's damping.
    pub damping_scale: f64,
    /// Time constant of the joint servo's response, s: the velocity the servo tracks
    /// follows the command in force as a first-order lag (`ServoLag`); 0 follows it at
    /// once.
    pub servo_time_constant_s: f64,
}

impl From<&hrc_config::RobotCalibration> for RobotDynamics {
    /// A calibration's model; what it did not identify stays nominal.
    fn from(c: &hrc_config::RobotCalibration) -> Self {
        RobotDynamics {
            latency_s: c.latency_s,
            mass_scale: c.mass_scale.unwrap_or(1.0),
            damping_scale: c.damping_scale.unwrap_or(1.0),
            servo_time_constant_s: c.servo_time_constant_s.unwrap_or(0.0),
        }
    }
}

impl RobotDynamics {
    /// The scene's own model: no latency, nominal masses and damping.
    pub const NOMINAL: RobotDynamics =
        RobotDynamics { latency_s: 0.0, mass_scale: 1.0, damping_scale: 1.0, servo_time_constant_s: 0.0 };

    /// Checks the ranges the plant and the twin take; the error names the field.
    pub fn validate(&self) -> Result<(), TwinError> {
        let bad = |field: &'static str, value: f64| TwinError::Config { field, value };
        if !(self.latency_s.is_finite() && (0.0..=1.0).contains(&self.latency_s)) {
            return Err(bad("latency_s", self.latency_s));
        }
        let tau = self.servo_time_constant_s;
        if !(tau.is_finite() && (0.0..=hrc_config::calibration::MAX_SERVO_TIME_CONSTANT_S).contains(&tau)) {
            return Err(bad("servo_time_constant_s", tau));
        }
        for (f, v) in [("mass_scale", self.mass_scale), ("damping_scale", self.damping_scale)] {
            if !(v.is_finite() && v > 0.1 && v < 10.0) {
                return Err(bad(f, v));
            }
        }
        Ok(())
    }
}

/// How the plant differs from the ideal model.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantConfig {
    /// Delay between a command's arrival and its effect, s.
    pub latency_s: f64,
    /// Standard deviation of joint position noise, rad.
    pub noise_q_rad: f64,
    /// Standard deviation of joint velocity noise, rad/s.
    pub noise_qd_radps: f64,
    /// Factor on every link mass and inertia.
    pub mass_scale: f64,
    /// Factor on joint damping (friction).
    pub damping_scale: f64,
    /// Time constant of the joint servo's response, s (0: immediate).
    pub servo_time_constant_s: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// Control period, s: one [`Plant::step`], during which a command holds; a whole
    /// multiple of the MJCF's physics time step (the cell's `cbf.dt_s`).
    pub period_s: f64,
}

impl PlantConfig {
    /// No latency, noise or mismatch.
    pub fn ideal() -> Self {
        PlantConfig {
            latency_s: 0.0,
            noise_q_rad: 0.0,
            noise_qd_radps: 0.0,
            mass_scale: 1.0,
            damping_scale: 1.0,
            servo_time_constant_s: 0.0,
            seed: 1,
            period_s: UR_PERIOD_S,
        }
    }

    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<(), TwinError> {
        let bad = |field: &'static str, value: f64| TwinError::Config { field, value };
        if !(self.period_s.is_finite() && self.period_s > 0.0 && self.period_s <= 0.1) {
            return Err(bad("period_s", self.period_s));
        }
        for (f, v) in [("noise_q_rad", self.noise_q_rad), ("noise_qd_radps", self.noise_qd_radps)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(f, v));
            }
        }
        self.dynamics().validate()
    }

    /// Its latency, masses, damping and servo response.
    pub fn dynamics(&self) -> RobotDynamics {
        RobotDynamics {
            latency_s: self.latency_s,
            mass_scale: self.mass_scale,
            damping_scale: self.damping_scale,
            servo_time_constant_s: self.servo_time_constant_s,
        }
    }

    /// The plant of these dynamics (noise, seed and period kept).
    pub fn with_dynamics(self, d: RobotDynamics) -> PlantConfig {
        PlantConfig {
            latency_s: d.latency_s,
            mass_scale: d.mass_scale,
            damping_scale: d.damping_scale,
            servo_time_constant_s: d.servo_time_constant_s,
            ..self
        }
    }
}

/// What the robot reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Simulation time, s.
    pub time_s: f64,
    /// Joint positions (measured, with noise), rad.
    pub q_rad: [f64; 6],
    /// Joint velocities (measured, with noise), rad/s.
    pub qd_radps: [f64; 6],
    /// TCP pose in the base frame: position m, rotation vector rad.
    pub tcp_pose_base: [f64; 6],
}

/// The simulated robot and scene.
pub struct Plant {
    data: MjData<Box<MjModel>>,
    index: CellIndex,
    tcp_site: usize,
    pending: VecDeque<(f64, f64, [f64; 6])>,
    active: Option<(f64, [f64; 6])>,
    /// The robot's joint velocity servo, and its response to the command.
    servo: Servo,
    lag: ServoLag,
    /// In a protective stop until this simulation time, s (`NEG_INFINITY`: not).
    protective_stop_until_s: f64,
    /// Physics steps per control period.
    substeps: usize,
    cfg: PlantConfig,
    /// The sensor noise's generator, seeded from `cfg.seed`.
    noise: Seeded,
}

/// The UR10e controller's period (RTDE at 500 Hz), s.
pub const UR_PERIOD_S: f64 = 0.002;

/// How long the simulated robot stays in a protective stop after its last arm contact, s.
pub const PROTECTIVE_STOP_S: f64 = 1.0;

/// Integral gain of the robot's joint velocity servo, 1/s (time constant 0.1 s).
pub const SERVO_INTEGRAL_GAIN_PER_S: f64 = 10.0;
/// Largest velocity correction the integral term may add, rad/s (anti-windup; a 5 %
/// mass error needs below 0.002 rad/s at the shoulder).
pub const SERVO_INTEGRAL_LIMIT_RADPS: f64 = 0.05;

impl std::fmt::Debug for Plant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plant").field("time_s", &self.time_s()).field("cfg", &self.cfg).finish()
    }
}

impl Plant {
    /// Loads the scene, applies the mismatch and puts the arm at `q0_rad` at rest.
    pub fn from_scene(scene: &Scene, cfg: PlantConfig, q0_rad: [f64; 6]) -> Result<Plant, TwinError> {
        cfg.validate()?;
        let mut model = scene.compile()?;
        let index = CellIndex::resolve(&mut model)?;
        let tcp_site = model
            .name_to_id(MjtObjBase::mjOBJ_SITE, "tcp")
            .ok_or_else(|| TwinError::MissingName { kind: "site".into(), name: "tcp".into() })?;
        apply_dynamics(&mut model, &index, cfg.mass_scale, cfg.damping_scale);
        let substeps = crate::substeps(cfg.period_s, model.ffi().opt.timestep)?;
        let mut data = MjData::new(Box::new(model));
        if data.model().ffi().nkey > 0 {
            let _ = data.reset_keyframe(0);
        }
        for (i, q) in q0_rad.iter().enumerate() {
            data.qpos_mut()[index.qpos_adr[i]] = *q;
            data.qvel_mut()[index.dof_adr[i]] = 0.0;
        }
        data.forward();
        let noise = Seeded::new(cfg.seed);
        let lag = ServoLag::new(cfg.servo_time_constant_s, data.model().ffi().opt.timestep);
        Ok(Plant {
            data,
            index,
            tcp_site,
            pending: VecDeque::new(),
            active: None,
            servo: Servo::default(),
            lag,
            protective_stop_until_s: f64::NEG_INFINITY,
            substeps,
            cfg,
            noise,
        })
    }

    /// Simulation time, s.
    pub fn time_s(&self) -> f64 {
        self.data.ffi().time
    }

    /// Time of one [`Plant::step`] (the control period), s.
    pub fn timestep_s(&self) -> f64 {
        self.cfg.period_s
    }

    /// A joint-velocity command arriving now; it takes effect after the latency and
    /// holds for `valid_for_s` (then zero velocity, as the robot's own watchdog does).
    pub fn command(&mut self, qd_radps: [f64; 6], valid_for_s: f64) {
        self.command_at(qd_radps, valid_for_s, self.time_s());
    }

    /// Puts the arm at `q_rad`, `qd_radps` now, with no command pending or in force, the
    /// servo's integral cleared and its response settled at `qd_radps`: the start of a
    /// window of a recorded run replayed through the plant (`hrc calibrate`; the plant's
    /// clock runs on).
    pub fn reset_to(&mut self, q_rad: &[f64; 6], qd_radps: &[f64; 6]) {
        for i in 0..6 {
            self.data.qpos_mut()[self.index.qpos_adr[i]] = q_rad[i];
            self.data.qvel_mut()[self.index.dof_adr[i]] = qd_radps[i];
        }
        self.data.forward();
        self.pending.clear();
        self.active = None;
        self.servo = Servo::default();
        self.lag.settle(qd_radps);
        self.protective_stop_until_s = f64::NEG_INFINITY;
    }

    /// Sets the command latency (s, in `[0, 1]`) for the commands that arrive from now on.
    pub fn set_latency(&mut self, latency_s: f64) -> Result<(), TwinError> {
        let d = RobotDynamics { latency_s, ..self.cfg.dynamics() };
        d.validate()?;
        self.cfg.latency_s = latency_s;
        Ok(())
    }

    /// Sets the joint servo's time constant (s, in `[0, MAX_SERVO_TIME_CONSTANT_S]`); its
    /// response settles at the joints' velocity.
    pub fn set_servo_time_constant(&mut self, time_constant_s: f64) -> Result<(), TwinError> {
        let d = RobotDynamics { servo_time_constant_s: time_constant_s, ..self.cfg.dynamics() };
        d.validate()?;
        self.cfg.servo_time_constant_s = time_constant_s;
        self.lag = ServoLag::new(time_constant_s, self.data.model().ffi().opt.timestep);
        self.lag.settle(&self.true_qd());
        Ok(())
    }

    /// A command that arrived at simulation time `arrival_s` (not before an earlier one):
    /// like [`Plant::command`], for replaying a recorded command stream.
    pub fn command_at(&mut self, qd_radps: [f64; 6], valid_for_s: f64, arrival_s: f64) {
        let apply = arrival_s + self.cfg.latency_s;
        let qd = if qd_radps.iter().all(|v| v.is_finite()) { qd_radps } else { [0.0; 6] };
        self.pending.push_back((apply, apply + valid_for_s.max(0.0), qd));
    }

    /// One control period: the physics steps it takes.
    pub fn step(&mut self) {
        for _ in 0..self.substeps {
            self.physics_step();
        }
    }

    fn physics_step(&mut self) {
        let now = self.time_s();
        while let Some(&(apply, until, qd)) = self.pending.front() {
            if apply > now + 1e-12 {
                break;
            }
            self.active = Some((until, qd));
            self.pending.pop_front();
        }
        let mut qd = match self.active {
            // A protective stop holds the arm whatever it is commanded.
            _ if self.protective_stop(now) => [0.0; 6],
            Some((until, qd)) if until >= now => qd,
            _ => [0.0; 6],
        };
        self.lag.follow(&mut qd);
        let dt = self.data.model().ffi().opt.timestep;
        let qd_true = self.true_qd();
        let ctrl = self.servo.ctrl(&self.index, &qd, &qd_true, dt);
        for (i, c) in ctrl.iter().enumerate() {
            self.data.ctrl_mut()[self.index.actuator[i]] = *c;
        }
        self.data.step();
        if self.arm_in_contact() {
            // As a UR10e does on a collision: a protective stop. The real robot waits
            // for an unlock on the pendant or the dashboard; the simulated one unlocks
            // itself PROTECTIVE_STOP_S after its last contact.
            self.protective_stop_until_s = self.time_s() + PROTECTIVE_STOP_S;
        }
    }

    /// Whether the arm touches anything (no allocation: checked every physics step).
    pub fn arm_in_contact(&self) -> bool {
        self.data.contact().iter().any(|c| {
            let arm = &self.index.geom_is_arm;
            let [a, b] = [arm[c.geom[0] as usize], arm[c.geom[1] as usize]];
            a != b
        })
    }

    /// Whether the simulated robot is in a protective stop at `time_s` (after a contact):
    /// it holds still and reports it in its safety mode.
    pub fn protective_stop(&self, time_s: f64) -> bool {
        time_s < self.protective_stop_until_s
    }

    /// Whether it is in a protective stop now.
    pub fn in_protective_stop(&self) -> bool {
        self.protective_stop(self.time_s())
    }

    /// The true joint positions, rad.
    pub fn true_q(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.data.qpos()[self.index.qpos_adr[i]])
    }

    /// The true joint velocities, rad/s.
    pub fn true_qd(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.data.qvel()[self.index.dof_adr[i]])
    }

    /// The true TCP position, world frame, m.
    pub fn tcp_world(&self) -> [f64; 3] {
        self.data.site_xpos()[self.tcp_site]
    }

    /// What the robot reports: state with measurement noise.
    pub fn measured_state(&mut self) -> PlantState {
        let mut q = self.true_q();
        let mut qd = self.true_qd();
        for i in 0..6 {
            if self.cfg.noise_q_rad > 0.0 {
                q[i] += self.cfg.noise_q_rad * self.noise.gauss();
            }
            if self.cfg.noise_qd_radps > 0.0 {
                qd[i] += self.cfg.noise_qd_radps * self.noise.gauss();
            }
        }
        let p = self.tcp_world();
        let m = self.data.site_xmat()[self.tcp_site];
        let rot = Rotation3::from_matrix_unchecked(Matrix3::new(m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]));
        let rv = UnitQuaternion::from_rotation_matrix(&rot).scaled_axis();
        PlantState {
            time_s: self.time_s(),
            q_rad: q,
            qd_radps: qd,
            tcp_pose_base: [p[0], p[1], p[2], rv.x, rv.y, rv.z],
        }
    }

    /// Names of the mocap bodies of the scene.
    pub fn mocap_bodies(&self) -> impl Iterator<Item = &str> {
        self.index.mocap.iter().map(|(n, _)| n.as_str())
    }

    /// Moves a mocap body (position m, quaternion w x y z, world frame).
    pub fn set_mocap_pose(&mut self, body: &str, pos: [f64; 3], quat_wxyz: [f64; 4]) -> Result<(), TwinError> {
        let m = self
            .index
            .mocap_id(body)
            .ok_or_else(|| TwinError::MissingName { kind: "mocap body".into(), name: body.to_owned() })?;
        if !(pos.iter().chain(quat_wxyz.iter()).all(|v| v.is_finite())) {
            return Err(TwinError::Config { field: "mocap pose", value: f64::NAN });
        }
        self.data.mocap_pos_mut()[m] = pos;
        self.data.mocap_quat_mut()[m] = quat_wxyz;
        Ok(())
    }

    /// A mocap body's pose (position, quaternion w x y z).
    pub fn mocap_pose(&self, body: &str) -> Option<([f64; 3], [f64; 4])> {
        let m = self.index.mocap_id(body)?;
        Some((self.data.mocap_pos()[m], self.data.mocap_quat()[m]))
    }

    /// Contacts between an arm geom and anything else, as (arm geom, other geom) names.
    pub fn arm_contacts(&self) -> Vec<(String, String)> {
        let model = self.data.model();
        let mut out = Vec::new();
        for c in self.data.contact() {
            let [g1, g2] = c.geom;
            let (arm1, arm2) = (self.index.geom_is_arm[g1 as usize], self.index.geom_is_arm[g2 as usize]);
            let name = |g: i32| model.id_to_name(MjtObjBase::mjOBJ_GEOM, g as usize).unwrap_or("?").to_owned();
            if arm1 && !arm2 {
                out.push((name(g1), name(g2)));
            } else if arm2 && !arm1 {
                out.push((name(g2), name(g1)));
            }
        }
        out
    }
}

/// The robot's joint velocity servo: the actuator's proportional servo (the MJCF's
/// velocity actuators, MuJoCo's implicit damping) with an integral term on the velocity
/// error, its output kept to the torque limit ([`CellIndex::servo`]). The plant commands
/// through it. The twin's rollouts use the proportional servo alone: with the integral
/// term in the twin too, `hrc fidelity --seed 2026` kept its 198/200 verdicts but its
/// mean time-to-goal error rose from 17.4 to 19.6 ms (p95 42 → 52 ms).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Servo {
    /// Integral of the joint velocity error, rad.
    integral_rad: [f64; 6],
}

impl Servo {
    /// The actuator commands of one physics step of `dt_s` for the desired joint
    /// velocities at the joints' velocities `qd_radps`.
    pub(crate) fn ctrl(&mut self, index: &CellIndex, desired: &[f64; 6], qd_radps: &[f64; 6], dt_s: f64) -> [f64; 6] {
        let limit = SERVO_INTEGRAL_LIMIT_RADPS / SERVO_INTEGRAL_GAIN_PER_S;
        std::array::from_fn(|i| {
            let acc = self.integral_rad[i] + (desired[i] - qd_radps[i]) * dt_s;
            self.integral_rad[i] = acc.clamp(-limit, limit);
            let ctrl = desired[i] + SERVO_INTEGRAL_GAIN_PER_S * self.integral_rad[i];
            index.servo(i, ctrl, qd_radps[i])
        })
    }
}

/// The joint servo's response to a velocity command: what it tracks follows the command
/// in force as a first-order lag, `x += (1 − e^(−h/τ)) (u − x)` per physics step of `h`
/// (exact for a command held over the step). A UR10e's joints do not take a new speedj
/// velocity at once; the time constant is what `hrc calibrate` fits besides the
/// latency. The plant and the twin both command through it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ServoLag {
    /// The fraction of the gap closed per physics step (1: no lag).
    alpha: f64,
    /// The velocities the servo tracks now, rad/s.
    tracked_radps: [f64; 6],
}

impl ServoLag {
    /// A servo of time constant `time_constant_s` at physics steps of `step_s`, settled
    /// at rest.
    pub(crate) fn new(time_constant_s: f64, step_s: f64) -> Self {
        let alpha = if time_constant_s > 0.0 { 1.0 - (-step_s / time_constant_s).exp() } else { 1.0 };
        ServoLag { alpha, tracked_radps: [0.0; 6] }
    }

    /// Settled at `qd_radps` (the joints' velocity, at the start of a rollout or window).
    pub(crate) fn settle(&mut self, qd_radps: &[f64; 6]) {
        self.tracked_radps = *qd_radps;
    }

    /// One physics step: `command` (rad/s) becomes what the servo tracks.
    pub(crate) fn follow(&mut self, command: &mut [f64; 6]) {
        if self.alpha >= 1.0 {
            return;
        }
        for (x, u) in self.tracked_radps.iter_mut().zip(command.iter_mut()) {
            *x += self.alpha * (*u - *x);
            *u = *x;
        }
    }
}

/// A robot heavier or lighter than the scene's nominal model, with more or less joint
/// friction: every arm link's mass and inertia times `mass_scale` (the robot's own
/// gravity compensation still assumes the nominal masses), every arm joint's damping
/// times `damping_scale`. The plant's mismatch and a calibrated twin are made so.
pub(crate) fn apply_dynamics(model: &mut MjModel, index: &CellIndex, mass_scale: f64, damping_scale: f64) {
    let nbody = model.ffi().nbody as usize;
    let arm_bodies: Vec<usize> = (0..nbody).filter(|&b| is_arm_body(model, b, index.shoulder)).collect();
    for &b in &arm_bodies {
        model.body_gravcomp_mut()[b] /= mass_scale;
        model.body_mass_mut()[b] *= mass_scale;
        for v in &mut model.body_inertia_mut()[b] {
            *v *= mass_scale;
        }
    }
    for &d in &index.dof_adr {
        model.dof_damping_mut()[d] *= damping_scale;
    }
}

/// Whether body `b` is in the arm's subtree (from the shoulder on).
pub(crate) fn is_arm_body(model: &MjModel, mut b: usize, shoulder: usize) -> bool {
    loop {
        if b == shoulder {
            return true;
        }
        if b == 0 {
            return false;
        }
        b = model.body_parentid()[b] as usize;
    }
}
