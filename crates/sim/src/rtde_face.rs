//! The simulated robot's RTDE face: what a UR10e controller serves on ports 30004 (RTDE)
//! and 30003 (program upload), fed from the MuJoCo plant every control period, so that
//! RTDE clients — the UR bridge, ur_rtde, a user's own — can be run against the twin as
//! against a robot.
//!
//! The plant calls [`SimRtdeRobot::step`] every 2 ms with what the robot measures; it
//! publishes the output sample and runs the bridge's `speedj` program
//! (`hrc_rtde::script::ScriptEmulator`) on the input registers, which gives the joint
//! velocity the arm must follow. Only the bridge's own program (the text of
//! `hrc_rtde::script::program` for [`hrc_bridge::ur::script_config`]) is run: any other upload
//! is logged and leaves the program stopped, as the emulator cannot run URScript. The
//! robot is always powered, running and in normal safety mode unless a test says
//! otherwise ([`SimRtdeRobot::set_safety_mode`]).

use std::io::Read;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use hrc_rtde::script::{self, Motion, ScriptConfig, ScriptEmulator};
use hrc_rtde::server::{OutputSample, RtdeServer, ServerConfig, codes};

/// What the robot measures in one control period (base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotSample {
    /// Controller time, s.
    pub time_s: f64,
    /// Joint positions, rad.
    pub q_rad: [f64; 6],
    /// Joint velocities, rad/s.
    pub qd_radps: [f64; 6],
    /// Tool pose: m, rotation vector rad.
    pub tcp_pose_base: [f64; 6],
}

/// What the program tells the arm to do this period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmCommand {
    /// Follow these joint velocities (rad/s) for `valid_s`.
    Velocity {
        /// Joint velocities, rad/s.
        qd_radps: [f64; 6],
        /// How long the command holds, s.
        valid_s: f64,
    },
    /// Stop (the program holds, stopped, or is not running).
    Stop,
}

/// Uploads and the RTDE server of the simulated controller.
pub struct SimRtdeRobot {
    server: RtdeServer,
    script_addr: Option<SocketAddr>,
    uploads: Arc<Mutex<Vec<String>>>,
    listener_stop: Arc<AtomicBool>,
    listener: Option<std::thread::JoinHandle<()>>,
    program: String,
    config: ScriptConfig,
    emulator: Option<ScriptEmulator>,
    apply_commands: bool,
    safety_mode: i32,
    /// The protective stop was the plant's (a contact), not set from outside.
    contact_stop: bool,
    sample: OutputSample,
    last_tcp: Option<(f64, [f64; 6])>,
    /// When the previous control period ran (wall clock).
    last_step: Option<Instant>,
    /// Periods after which the simulator's thread had not run for [`PAUSE`].
    pauses: u64,
}

/// A gap between two control periods after which the simulated controller counts as
/// paused (its thread was not scheduled): five 2 ms periods.
const PAUSE: std::time::Duration = std::time::Duration::from_millis(10);

impl std::fmt::Debug for SimRtdeRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimRtdeRobot")
            .field("rtde", &self.server.local_addr())
            .field("script", &self.script_addr)
            .finish()
    }
}

/// The simulated controller could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimRobotError {
    /// The RTDE server could not start.
    #[error("RTDE server: {0}")]
    Rtde(#[source] hrc_rtde::server::ServerError),
    /// The program upload port could not be bound or set up.
    #[error("script port {addr}: {source}")]
    ScriptPort {
        /// The address asked for.
        addr: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The bridge's program could not be made.
    #[error("program: {0}")]
    Program(#[source] hrc_rtde::script::ScriptError),
}

/// Largest program accepted on the script port, bytes.
const MAX_PROGRAM: u64 = 1 << 20;

impl SimRtdeRobot {
    /// Serves RTDE on `rtde_addr` and, if `script_addr` is given, accepts programs there.
    /// With `apply_commands` false the robot only reports (uploads are refused): another
    /// source commands the plant.
    pub fn bind(
        rtde_addr: &str,
        script_addr: Option<&str>,
        apply_commands: bool,
    ) -> Result<SimRtdeRobot, SimRobotError> {
        let server = RtdeServer::bind_with(rtde_addr, ServerConfig::default()).map_err(SimRobotError::Rtde)?;
        let uploads = Arc::new(Mutex::new(Vec::new()));
        let listener_stop = Arc::new(AtomicBool::new(false));
        let (script_addr, listener) = match script_addr {
            None => (None, None),
            Some(a) => {
                let port = |source| SimRobotError::ScriptPort { addr: a.to_owned(), source };
                let l = TcpListener::bind(a).map_err(port)?;
                let addr = l.local_addr().map_err(port)?;
                l.set_nonblocking(true).map_err(port)?;
                let (uploads, stop) = (uploads.clone(), listener_stop.clone());
                (Some(addr), Some(std::thread::spawn(move || accept_programs(&l, &uploads, &stop))))
            }
        };
        let config = hrc_bridge::ur::script_config();
        let program = script::program(&config).map_err(SimRobotError::Program)?;
        let sample = OutputSample {
            robot_mode: codes::ROBOT_MODE_RUNNING,
            safety_mode: codes::SAFETY_MODE_NORMAL,
            safety_status: codes::SAFETY_MODE_NORMAL,
            runtime_state: codes::RUNTIME_STATE_STOPPED,
            speed_scaling: 1.0,
            target_speed_fraction: 1.0,
            ..OutputSample::default()
        };
        Ok(SimRtdeRobot {
            server,
            script_addr,
            uploads,
            listener_stop,
            listener,
            program,
            config,
            emulator: None,
            apply_commands,
            safety_mode: codes::SAFETY_MODE_NORMAL,
            contact_stop: false,
            sample,
            last_tcp: None,
            last_step: None,
            pauses: 0,
        })
    }

    /// The RTDE address served.
    pub fn rtde_addr(&self) -> SocketAddr {
        self.server.local_addr()
    }

    /// The program upload address, if served.
    pub fn script_addr(&self) -> Option<SocketAddr> {
        self.script_addr
    }

    /// How many times the simulator's thread was found not to have run for five control
    /// periods (the program's watchdog window then started again).
    pub fn pauses(&self) -> u64 {
        self.pauses
    }

    /// The server (connections, statistics).
    pub fn server(&self) -> &RtdeServer {
        &self.server
    }

    /// Puts the robot in another safety mode (a protective stop, …): the program stops
    /// moving the arm as the controller's safety system would; normal again resumes.
    pub fn set_safety_mode(&mut self, mode: i32) {
        self.safety_mode = mode;
    }

    /// Stops the running program, as a stop on the teach pendant would.
    pub fn stop_program(&mut self) {
        if self.emulator.take().is_some() {
            tracing::info!("sim robot: the program was stopped");
        }
    }

    /// One control period at `now`: publishes `m`, runs the program, and says what the arm
    /// must do.
    pub fn step(&mut self, m: &RobotSample, now: Instant) -> ArmCommand {
        let uploaded = std::mem::take(&mut *self.uploads.lock().unwrap_or_else(PoisonError::into_inner));
        for text in uploaded {
            if !self.apply_commands {
                tracing::warn!("sim robot: a program was uploaded, but this robot is commanded over the bus; ignored");
            } else if text.trim() == self.program.trim() {
                match ScriptEmulator::new(self.config, now) {
                    Ok(e) => {
                        tracing::info!("sim robot: the bridge's speedj program started");
                        self.emulator = Some(e);
                    }
                    Err(e) => tracing::warn!("sim robot: program not started: {e}"),
                }
            } else {
                tracing::warn!(
                    "sim robot: a program of {} bytes was uploaded that is not the bridge's; the simulator \
                     cannot run URScript, the program is stopped",
                    text.len()
                );
                self.emulator = None;
            }
        }
        // A simulator thread that was not scheduled is a paused controller, not a silent
        // peer: the bridge answers the samples it is sent and none were sent meanwhile.
        let paused = self.last_step.is_some_and(|t| now.saturating_duration_since(t) > PAUSE);
        self.last_step = Some(now);
        if paused {
            self.pauses += 1;
            if let Some(e) = self.emulator.as_mut() {
                e.resume_after_pause(now);
            }
        }
        // The program reads the registers in place (no copy of the table every period).
        let tick = match self.emulator.as_mut() {
            Some(e) => Some(self.server.with_inputs(|inputs| e.tick(inputs, now))),
            None => None,
        };
        if tick.is_some_and(|t| t.stopped.is_some()) {
            tracing::warn!("sim robot: the program stopped: {:?}", tick.and_then(|t| t.stopped));
            self.emulator = None;
        }
        let s = &mut self.sample;
        s.timestamp = m.time_s;
        s.actual_q = m.q_rad;
        s.actual_qd = m.qd_radps;
        s.target_q = m.q_rad;
        s.target_qd = m.qd_radps;
        s.actual_tcp_pose = m.tcp_pose_base;
        s.target_tcp_pose = m.tcp_pose_base;
        s.actual_tcp_speed = match self.last_tcp {
            Some((t, p)) if m.time_s > t => tcp_twist(&p, &m.tcp_pose_base, m.time_s - t),
            _ => [0.0; 6],
        };
        self.last_tcp = Some((m.time_s, m.tcp_pose_base));
        s.safety_mode = self.safety_mode;
        s.safety_status = self.safety_mode;
        s.runtime_state =
            if self.emulator.is_some() { codes::RUNTIME_STATE_PLAYING } else { codes::RUNTIME_STATE_STOPPED };
        if let Some(t) = tick {
            s.output_int_registers[usize::from(script::STATUS_REGISTER)] = t.status;
            s.output_int_registers[usize::from(script::HEARTBEAT_REGISTER)] = t.heartbeat;
        }
        self.server.publish(s);
        match tick.map(|t| t.motion) {
            Some(Motion::SpeedJ { qd, .. }) if self.safety_mode == codes::SAFETY_MODE_NORMAL => {
                ArmCommand::Velocity { qd_radps: qd, valid_s: 2.0 * self.config.speedj_time_s() }
            }
            _ => ArmCommand::Stop,
        }
    }
}

/// The twin between two poses (m, rotation vector) `dt` apart: linear velocity, then the
/// angular velocity in the base frame (from the relative rotation, not the difference of
/// rotation vectors, which jumps where they wrap).
fn tcp_twist(from: &[f64; 6], to: &[f64; 6], dt: f64) -> [f64; 6] {
    use nalgebra::{Rotation3, Vector3};
    let r0 = Rotation3::new(Vector3::new(from[3], from[4], from[5]));
    let r1 = Rotation3::new(Vector3::new(to[3], to[4], to[5]));
    let w = (r1 * r0.inverse()).scaled_axis() / dt;
    [(to[0] - from[0]) / dt, (to[1] - from[1]) / dt, (to[2] - from[2]) / dt, w.x, w.y, w.z]
}

impl Drop for SimRtdeRobot {
    fn drop(&mut self) {
        self.listener_stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.listener.take() {
            let _ = h.join();
        }
    }
}

fn accept_programs(listener: &TcpListener, uploads: &Mutex<Vec<String>>, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
                let mut text = String::new();
                match stream.take(MAX_PROGRAM).read_to_string(&mut text) {
                    Ok(_) => uploads.lock().unwrap_or_else(PoisonError::into_inner).push(text),
                    Err(e) => tracing::warn!("sim robot: reading a program from {peer}: {e}"),
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => {
                tracing::warn!("sim robot: script port: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

/// One control period of the simulated robot's RTDE face: publishes what `plant`
/// measures and, with `apply_commands`, makes the plant follow the uploaded program.
pub fn serve_rtde(robot: &mut SimRtdeRobot, plant: &mut hrc_twin::Plant, apply_commands: bool) {
    // A contact puts the robot in a protective stop; its RTDE face reports it and the
    // program's commands are not applied (as a UR10e's).
    let stopped = plant.in_protective_stop();
    if stopped && !robot.contact_stop {
        robot.contact_stop = true;
        robot.set_safety_mode(codes::SAFETY_MODE_PROTECTIVE_STOP);
    } else if !stopped && robot.contact_stop {
        robot.contact_stop = false;
        robot.set_safety_mode(codes::SAFETY_MODE_NORMAL);
    }
    let s = plant.measured_state();
    let m = RobotSample { time_s: s.time_s, q_rad: s.q_rad, qd_radps: s.qd_radps, tcp_pose_base: s.tcp_pose_base };
    let cmd = robot.step(&m, Instant::now());
    if apply_commands {
        match cmd {
            ArmCommand::Velocity { qd_radps, valid_s } => plant.command(qd_radps, valid_s),
            ArmCommand::Stop => plant.command([0.0; 6], 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{SimRobotError, SimRtdeRobot, tcp_twist};
    use std::error::Error;

    #[test]
    fn a_port_taken_is_reported_with_the_os_error_as_its_source() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let addr = taken.local_addr().expect("addr").to_string();
        let e = SimRtdeRobot::bind(&addr, None, false).expect_err("the RTDE port is taken");
        assert!(matches!(e, SimRobotError::Rtde(_)), "{e:?}");
        assert!(e.source().is_some_and(|s| s.source().is_some()), "the server's error and its OS error: {e:?}");
        let e = SimRtdeRobot::bind("127.0.0.1:0", Some(&addr), true).expect_err("the script port is taken");
        assert!(matches!(&e, SimRobotError::ScriptPort { addr: a, .. } if *a == addr), "{e:?}");
        assert!(e.source().is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()), "{e:?}");
        assert!(e.to_string().starts_with(&format!("script port {addr}: ")), "{e}");
    }

    #[test]
    fn the_twist_is_the_angular_velocity_even_across_the_wrap() {
        // 0.01 rad about z in 2 ms, from just below π to just above it (where the rotation
        // vector flips sign).
        let pi = std::f64::consts::PI;
        let a = [0.0, 0.0, 0.0, 0.0, 0.0, pi - 0.005];
        let b = [0.001, 0.0, 0.0, 0.0, 0.0, -(pi - 0.005)];
        let w = tcp_twist(&a, &b, 0.002);
        assert!((w[0] - 0.5).abs() < 1e-9);
        assert!((w[5] - 5.0).abs() < 1e-6, "{w:?}");
        assert!(w[3].abs() < 1e-9 && w[4].abs() < 1e-9);
    }
}
