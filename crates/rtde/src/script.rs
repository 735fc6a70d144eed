//! The URScript program that turns RTDE input registers into `speedj` (approach A), its
//! exact register map, an emulator of its effect for the simulated robot, and the upload.
//!
//! # Register map (upper range, 24..=47, free of fieldbus use)
//!
//! | register | direction | meaning |
//! |---|---|---|
//! | `input_int_register_24` | PC → robot | command: [`command::HOLD`] 0, [`command::SPEEDJ`] 1; anything else faults. Also the watchdog variable. |
//! | `input_double_register_24..=29` | PC → robot | joint velocity targets qd \[rad/s\], base … wrist 3 |
//! | `input_double_register_30` | PC → robot | acceleration a \[rad/s²\] for `speedj` (must be > 0) |
//! | `output_int_register_24` | robot → PC | status: [`status::READY`] 1, [`status::MOVING`] 2, [`status::FAULT`] 3, [`status::WAITING`] 4 (0 = program never ran) |
//! | `output_int_register_25` | robot → PC | heartbeat: +1 per loop iteration, wraps to 0 at [`HEARTBEAT_MODULUS`] |
//!
//! # Program behaviour (mirrored exactly by [`ScriptEmulator`])
//!
//! On start it writes status WAITING and heartbeat 0, then sets
//! `rtde_set_watchdog("input_int_register_24", watchdog_min_hz, "stop")`: the program
//! stops when that register is not updated at least that often, so **the bridge must
//! already be streaming its input recipe before uploading**. Each loop iteration
//! increments the heartbeat, reads the command and:
//! * HOLD: arms the program, status READY, `speedj(zero, hold_deceleration, t)`;
//! * SPEEDJ before any HOLD was seen (a stale command left in the registers): status
//!   WAITING, `speedj(zero, hold_deceleration, t)`;
//! * SPEEDJ when armed: each qd clamped to ±`max_joint_speed`, a capped at
//!   `max_joint_acceleration`, status MOVING, `speedj(qd, a, t)`; a NaN qd or a ≤ 0 (or
//!   NaN) faults;
//! * any other command, or a fault: status FAULT, `stopj(hold_deceleration)`, `halt`.
//!
//! `t` = `speedj_periods` × 2 ms; `speedj` with `t` returns after `t`, so each iteration
//! lasts exactly `speedj_periods` controller cycles (no extra `sync()` is needed, and
//! none is issued: every branch spends time in `speedj` or ends the program).

use std::io::{self, Read, Write};
use std::net::{Shutdown, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use crate::server::InputRegisters;
use crate::vars::InputVariable;

/// The controller's realtime interface port, which runs a `def … end` program sent to it.
pub const REALTIME_PORT: u16 = 30003;
/// The controller cycle \[s\] (500 Hz on e-Series).
pub const CONTROL_PERIOD_S: f64 = 0.002;
/// `input_int_register_N` holding the command (and watched by the watchdog).
pub const COMMAND_REGISTER: u8 = 24;
/// `input_double_register_N` holding qd of joint 0 … 5.
pub const QD_REGISTERS: [u8; 6] = [24, 25, 26, 27, 28, 29];
/// `input_double_register_N` holding the acceleration.
pub const ACCELERATION_REGISTER: u8 = 30;
/// `output_int_register_N` where the program reports its status.
pub const STATUS_REGISTER: u8 = 24;
/// `output_int_register_N` where the program reports its heartbeat.
pub const HEARTBEAT_REGISTER: u8 = 25;
/// The heartbeat counts 1, 2, … and wraps to 0 on reaching this value.
pub const HEARTBEAT_MODULUS: i32 = 1_000_000;
/// The watchdog variable.
pub const WATCHDOG_VARIABLE: &str = "input_int_register_24";
/// The bridge's input recipe, in order: command, qd 0 … 5, acceleration (56-byte `U`).
pub const INPUT_RECIPE: [&str; 8] = [
    "input_int_register_24",
    "input_double_register_24",
    "input_double_register_25",
    "input_double_register_26",
    "input_double_register_27",
    "input_double_register_28",
    "input_double_register_29",
    "input_double_register_30",
];
/// The program's output registers, in order: status, heartbeat.
pub const OUTPUT_REGISTERS: [&str; 2] = ["output_int_register_24", "output_int_register_25"];

/// Command codes in `input_int_register_24`.
pub mod command {
    /// Decelerate to and hold zero joint velocity; arms the program.
    pub const HOLD: i32 = 0;
    /// Track the joint velocities in `input_double_register_24..=29`.
    pub const SPEEDJ: i32 = 1;
}

/// Status codes in `output_int_register_24`.
pub mod status {
    /// The program has not run (register default).
    pub const NOT_RUNNING: i32 = 0;
    /// Armed and holding zero velocity.
    pub const READY: i32 = 1;
    /// Executing `speedj` with the commanded velocities.
    pub const MOVING: i32 = 2;
    /// Stopped with `stopj` and halted (bad command code, NaN velocity, a ≤ 0).
    pub const FAULT: i32 = 3;
    /// Holding; waits for a HOLD command before it accepts SPEEDJ.
    pub const WAITING: i32 = 4;
}

/// The program's parameters; all must be given (no defaults for safety limits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptConfig {
    /// Watchdog: the command register must be updated at least this often \[Hz\].
    pub watchdog_min_hz: f64,
    /// `speedj` time t in controller cycles (t = n × 2 ms, 1..=50).
    pub speedj_periods: u32,
    /// Commanded joint speeds are clamped to ± this \[rad/s\].
    pub max_joint_speed: f64,
    /// The commanded acceleration is capped at this \[rad/s²\].
    pub max_joint_acceleration: f64,
    /// Deceleration for HOLD, WAITING and `stopj` on a fault \[rad/s²\].
    pub hold_deceleration: f64,
}

impl ScriptConfig {
    /// `speedj`'s t \[s\].
    pub fn speedj_time_s(&self) -> f64 {
        f64::from(self.speedj_periods) * CONTROL_PERIOD_S
    }

    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), ScriptError> {
        let positive = |value: f64, field: &'static str| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ScriptError::Config { field, value, expected: "a positive number" })
            }
        };
        positive(self.watchdog_min_hz, "watchdog_min_hz")?;
        positive(self.max_joint_speed, "max_joint_speed")?;
        positive(self.max_joint_acceleration, "max_joint_acceleration")?;
        positive(self.hold_deceleration, "hold_deceleration")?;
        if !(1..=50).contains(&self.speedj_periods) {
            return Err(ScriptError::Config {
                field: "speedj_periods",
                value: f64::from(self.speedj_periods),
                expected: "in 1..=50",
            });
        }
        if self.watchdog_min_hz > 500.0 {
            return Err(ScriptError::Config {
                field: "watchdog_min_hz",
                value: self.watchdog_min_hz,
                expected: "at most the 500 Hz controller rate",
            });
        }
        Ok(())
    }
}

/// Why a program could not be made or uploaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScriptError {
    /// A [`ScriptConfig`] value is unusable.
    #[error("invalid script configuration: {field} must be {expected}, is {value}")]
    Config {
        /// The [`ScriptConfig`] field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// Connecting or sending failed.
    #[error("script upload failed: {0}")]
    Io(#[from] io::Error),
}

/// The program's text (a `def … end` block to send to [`REALTIME_PORT`]).
pub fn program(config: &ScriptConfig) -> Result<String, ScriptError> {
    config.validate()?;
    let t = num(config.speedj_time_s());
    let vmax = num(config.max_joint_speed);
    let amax = num(config.max_joint_acceleration);
    let hold = num(config.hold_deceleration);
    let wd = num(config.watchdog_min_hz);
    let c = COMMAND_REGISTER;
    let q0 = QD_REGISTERS[0];
    let acc = ACCELERATION_REGISTER;
    let st = STATUS_REGISTER;
    let hb = HEARTBEAT_REGISTER;
    let (hold_c, speedj_c) = (command::HOLD, command::SPEEDJ);
    let (ready, moving, fault, waiting) = (status::READY, status::MOVING, status::FAULT, status::WAITING);
    let hbmod = HEARTBEAT_MODULUS;
    Ok(format!(
        r#"def hrc_speedj_bridge():
  # Generated by hrc-rtde (crates/rtde/src/script.rs); the register map is documented there.
  zero = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  def fault_stop(reason):
    write_output_integer_register({st}, {fault})
    textmsg("hrc_speedj_bridge: fault: ", reason)
    stopj({hold})
    halt
  end
  write_output_integer_register({st}, {waiting})
  write_output_integer_register({hb}, 0)
  rtde_set_watchdog("{watchdog}", {wd}, "stop")
  textmsg("hrc_speedj_bridge: running")
  armed = False
  heartbeat = 0
  qd = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  while True:
    heartbeat = heartbeat + 1
    if heartbeat >= {hbmod}:
      heartbeat = 0
    end
    write_output_integer_register({hb}, heartbeat)
    cmd = read_input_integer_register({c})
    if cmd == {hold_c}:
      armed = True
      write_output_integer_register({st}, {ready})
      speedj(zero, {hold}, {t})
    elif cmd == {speedj_c}:
      if armed:
        a = read_input_float_register({acc})
        if not (a > 0.0):
          fault_stop("acceleration not positive")
        end
        if a > {amax}:
          a = {amax}
        end
        i = 0
        while i < 6:
          v = read_input_float_register({q0} + i)
          if not (v == v):
            fault_stop("velocity is NaN")
          end
          if v > {vmax}:
            v = {vmax}
          end
          if v < -{vmax}:
            v = -{vmax}
          end
          qd[i] = v
          i = i + 1
        end
        write_output_integer_register({st}, {moving})
        speedj(qd, a, {t})
      else:
        write_output_integer_register({st}, {waiting})
        speedj(zero, {hold}, {t})
      end
    else:
      fault_stop(cmd)
    end
  end
end
"#,
        watchdog = WATCHDOG_VARIABLE,
    ))
}

/// Sends `text` to `addr` (normally the controller's [`REALTIME_PORT`]) over plain TCP,
/// adding a final newline if missing, and closes the connection. The controller replaces
/// any running program with it. `timeout` bounds the connect and each write.
pub fn upload_script(addr: impl ToSocketAddrs, text: &str, timeout: Duration) -> Result<(), ScriptError> {
    let timeout = timeout.max(Duration::from_millis(1));
    let mut last = io::Error::new(io::ErrorKind::InvalidInput, "no address to connect to");
    for a in addr.to_socket_addrs()? {
        match TcpStream::connect_timeout(&a, timeout) {
            Ok(mut stream) => {
                stream.set_write_timeout(Some(timeout))?;
                stream.write_all(text.as_bytes())?;
                if !text.ends_with('\n') {
                    stream.write_all(b"\n")?;
                }
                stream.flush()?;
                let _ = stream.shutdown(Shutdown::Write);
                // The realtime port streams robot state as soon as one connects; closing
                // with that unread would reset the connection, which can discard the
                // program's tail on the robot's side. Read it away for a moment first.
                let _ = stream.set_read_timeout(Some(Duration::from_millis(20)));
                let until = std::time::Instant::now() + Duration::from_millis(100);
                let mut sink = [0u8; 4096];
                while std::time::Instant::now() < until {
                    match stream.read(&mut sink) {
                        Ok(0) => break,
                        Ok(_) => {}
                        Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {}
                        Err(_) => break,
                    }
                }
                return Ok(());
            }
            Err(e) => last = e,
        }
    }
    Err(ScriptError::Io(last))
}

/// What the robot does during one controller cycle under the program.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// `speedj(qd, a, t)`: accelerate (leading axis at `acceleration`) to `qd`.
    SpeedJ {
        /// Target joint velocities \[rad/s\] (already clamped).
        qd: [f64; 6],
        /// Acceleration \[rad/s²\] (already capped).
        acceleration: f64,
    },
    /// `speedj(zero, deceleration, t)`: decelerate to and hold zero velocity.
    Hold {
        /// Deceleration \[rad/s²\].
        deceleration: f64,
    },
    /// The program has ended: `stopj(deceleration)` after a fault, or the watchdog's
    /// "stop" (the program is gone; the robot decelerates to a stop).
    Stop {
        /// Deceleration \[rad/s²\].
        deceleration: f64,
    },
}

/// Why the emulated program ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The command register was not updated within 1 / `watchdog_min_hz`.
    Watchdog,
    /// A command code other than HOLD or SPEEDJ.
    UnknownCommand(i32),
    /// SPEEDJ with acceleration ≤ 0 or NaN.
    BadAcceleration,
    /// SPEEDJ with a NaN velocity.
    NanVelocity,
}

/// The emulator's output for one controller cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// What the arm does.
    pub motion: Motion,
    /// The value of `output_int_register_24` ([`status`]); unchanged after a watchdog
    /// stop, as the program cannot write any more.
    pub status: i32,
    /// The value of `output_int_register_25`.
    pub heartbeat: i32,
    /// `None` while the program runs.
    pub stopped: Option<StopReason>,
}

/// The program's effect, computed from the input registers once per controller cycle,
/// for a simulated robot. Construct it when the program "starts" (upload), call
/// [`tick`](Self::tick) every 2 ms and write `status` / `heartbeat` into the output
/// registers.
#[derive(Debug, Clone)]
pub struct ScriptEmulator {
    config: ScriptConfig,
    started_at: Instant,
    cycle: u64,
    armed: bool,
    heartbeat: i32,
    last: Tick,
}

impl ScriptEmulator {
    /// The program as started at `now`.
    pub fn new(config: ScriptConfig, now: Instant) -> Result<ScriptEmulator, ScriptError> {
        config.validate()?;
        let hold = Motion::Hold { deceleration: config.hold_deceleration };
        Ok(ScriptEmulator {
            config,
            started_at: now,
            cycle: 0,
            armed: false,
            heartbeat: 0,
            last: Tick { motion: hold, status: status::WAITING, heartbeat: 0, stopped: None },
        })
    }

    /// The simulated controller's own thread did not run since its previous cycle (its
    /// host did not schedule it). A real controller's clock never stops, so the peer
    /// could not have answered cycles that did not happen: the watchdog's window starts
    /// again at `now`, and the peer has the whole window to write the register again.
    pub fn resume_after_pause(&mut self, now: Instant) {
        self.started_at = self.started_at.max(now);
    }

    /// Whether the program still runs.
    pub fn running(&self) -> bool {
        self.last.stopped.is_none()
    }

    /// One controller cycle at `now`. The registers are sampled at the first cycle of
    /// each loop iteration (every `speedj_periods` cycles); in between the iteration's
    /// motion continues. The watchdog is checked every cycle against the last write of
    /// `input_int_register_24` (or program start, if later).
    pub fn tick(&mut self, inputs: &InputRegisters, now: Instant) -> Tick {
        if self.last.stopped.is_some() {
            return self.last;
        }
        let command_var = InputVariable::IntRegister(COMMAND_REGISTER);
        let fed = inputs.last_write(command_var).map(|s| s.at).filter(|at| *at > self.started_at);
        let since = now.saturating_duration_since(fed.unwrap_or(self.started_at));
        if since.as_secs_f64() > 1.0 / self.config.watchdog_min_hz {
            return self.stop(StopReason::Watchdog, self.last.status);
        }
        let period = u64::from(self.config.speedj_periods.max(1));
        let new_iteration = self.cycle.is_multiple_of(period);
        self.cycle += 1;
        if !new_iteration {
            return self.last;
        }
        self.heartbeat += 1;
        if self.heartbeat >= HEARTBEAT_MODULUS {
            self.heartbeat = 0;
        }
        let hold = Motion::Hold { deceleration: self.config.hold_deceleration };
        let reg = |n: u8| inputs.double_registers.get(usize::from(n)).copied().unwrap_or(0.0);
        let cmd = inputs.int_registers.get(usize::from(COMMAND_REGISTER)).copied().unwrap_or(0);
        let (motion, st) = match cmd {
            command::HOLD => {
                self.armed = true;
                (hold, status::READY)
            }
            command::SPEEDJ if !self.armed => (hold, status::WAITING),
            command::SPEEDJ => {
                let a = reg(ACCELERATION_REGISTER);
                if a.is_nan() || a <= 0.0 {
                    return self.stop(StopReason::BadAcceleration, status::FAULT);
                }
                let a = a.min(self.config.max_joint_acceleration);
                let mut qd = [0.0; 6];
                for (q, r) in qd.iter_mut().zip(QD_REGISTERS) {
                    let v = reg(r);
                    if v.is_nan() {
                        return self.stop(StopReason::NanVelocity, status::FAULT);
                    }
                    *q = v.clamp(-self.config.max_joint_speed, self.config.max_joint_speed);
                }
                (Motion::SpeedJ { qd, acceleration: a }, status::MOVING)
            }
            other => return self.stop(StopReason::UnknownCommand(other), status::FAULT),
        };
        self.last = Tick { motion, status: st, heartbeat: self.heartbeat, stopped: None };
        self.last
    }

    fn stop(&mut self, reason: StopReason, st: i32) -> Tick {
        self.last = Tick {
            motion: Motion::Stop { deceleration: self.config.hold_deceleration },
            status: st,
            heartbeat: self.heartbeat,
            stopped: Some(reason),
        };
        self.last
    }
}

/// A number as URScript reads it: plain decimal with a point, no exponent.
fn num(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0');
    if s.ends_with('.') { format!("{s}0") } else { s.to_owned() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_plain_decimals() {
        assert_eq!(num(50.0), "50.0");
        assert_eq!(num(0.002), "0.002");
        assert_eq!(num(2.5), "2.5");
        assert_eq!(num(0.0000001), "0.0");
    }
}
