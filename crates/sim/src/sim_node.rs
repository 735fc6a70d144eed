//! The simulated robot on the bus: publishes UR10e state every step (500 Hz) and mocap
//! frames of every mocap body (120 Hz by default), applies joint-velocity commands.
//!
//! Pacing: [`Pace::RealTime`] steps on the wall clock and applies the newest command;
//! [`Pace::Lockstep`] waits (up to a timeout) for the command computed from the state it
//! just published, so a run goes as fast as the controller allows and every step sees
//! the controller's answer to the previous one.
//!
//! Commands are followed from one controller at a time (by the sender of
//! `joint_velocity_command_t`): a second controller's commands are refused, counted and
//! reported in the node's status, and another controller is followed only after the
//! first one has been silent for `hrc_node::SOURCE_SWITCH_US`.

use std::time::{Duration, Instant};

use hrc_bus::now_utime;
use hrc_msgs::{channels, hrc};
use hrc_node::{Direction, NodeContext, Stream};
use hrc_twin::TwinError;
use hrc_twin::plant::Plant;

/// A robot that has had commands and gets none for this long reports it.
const CONTROLLER_SILENCE: Duration = Duration::from_millis(500);

/// A stream handle that counts nothing (a face that is not on the bus).
const NOT_ON_BUS: Stream = Stream::NONE;

/// How the simulation keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// One step per wall-clock step.
    RealTime,
    /// One step per command answered (faster than real time where the controller is).
    Lockstep,
    /// Lockstep on simulated time: every message carries `t0_utime` plus the simulated
    /// time, so that a run does not depend on the wall clock (the experiment).
    Simulated {
        /// The `utime` of simulated time zero, µs.
        t0_utime: i64,
    },
}

impl Pace {
    fn stamp(self, plant: &Plant) -> i64 {
        match self {
            Pace::Simulated { t0_utime } => t0_utime + (plant.time_s() * 1e6).round() as i64,
            _ => now_utime(),
        }
    }
}

/// Settings of the simulated robot node.
#[derive(Debug, Clone, PartialEq)]
pub struct SimNodeConfig {
    /// Pacing.
    pub pace: Pace,
    /// Mocap frame rate, Hz.
    pub mocap_hz: f64,
    /// Stop after this much simulated time, s (`None`: until stopped).
    pub duration_s: Option<f64>,
    /// Lockstep: how long to wait for a command before stepping with the last one.
    pub command_timeout: Duration,
    /// Publish the robot's state on the bus and apply the bus's joint-velocity commands.
    /// False when the robot speaks only another protocol (RTDE, from `on_step`) and a
    /// bridge puts it on the bus; real-time pacing only.
    pub robot_on_bus: bool,
    /// Publish mocap frames on the bus. False when the mocap goes out over NatNet (and a
    /// bridge puts it on the bus) or comes from a real capture system.
    pub mocap_on_bus: bool,
}

/// Counters of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SimStats {
    /// Steps simulated.
    pub steps: u64,
    /// Mocap frames published.
    pub mocap_frames: u64,
    /// Commands applied.
    pub commands: u64,
    /// Commands dropped because they had expired on arrival.
    pub expired_commands: u64,
    /// Lockstep waits that timed out.
    pub command_timeouts: u64,
    /// Commands refused because another controller was followed.
    pub second_controller_commands: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time, s.
    pub wall_time_s: f64,
}

/// Runs the plant on the bus. `on_step` runs after every physics step (scripted scene
/// changes: moving the TurtleBot, the operator's hand).
pub fn run_sim(
    ctx: &NodeContext,
    plant: &mut Plant,
    cfg: &SimNodeConfig,
    mut on_step: impl FnMut(&mut Plant),
) -> Result<SimStats, TwinError> {
    let bus = TwinError::Bus;
    let lcm = &ctx.lcm;
    if !cfg.robot_on_bus && cfg.pace != Pace::RealTime {
        return Err(TwinError::Config { field: "robot_on_bus = false needs real-time pacing", value: 0.0 });
    }
    let commands =
        ctx.subscribe_one_source::<hrc::JointVelocityCommand>(channels::JOINT_VELOCITY_COMMAND, 64).map_err(bus)?;
    let h = &ctx.health;
    // Only what it really reads and writes on the bus is reported.
    let in_cmd = if cfg.robot_on_bus { h.stream(channels::JOINT_VELOCITY_COMMAND, Direction::In) } else { NOT_ON_BUS };
    let out_state = if cfg.robot_on_bus { h.stream(channels::UR10E_STATE, Direction::Out) } else { NOT_ON_BUS };
    let out_mocap = if cfg.mocap_on_bus { h.stream(channels::MOCAP, Direction::Out) } else { NOT_ON_BUS };
    // When the followed controller fell silent (real time, on the bus).
    let mut last_command: Option<Instant> = None;
    let mut silent = false;
    let refused = h.counter("commands_of_a_second_controller");
    let mut reported_second = 0u64;
    let mut last_refusal_step: Option<u64> = None;
    let dt = plant.timestep_s();
    let mocap_period = 1.0 / cfg.mocap_hz;
    let mut stats = SimStats::default();
    let mut state = hrc::Ur10eState {
        robot_mode: hrc::Ur10eState::ROBOT_MODE_RUNNING,
        safety_mode: hrc::Ur10eState::SAFETY_MODE_NORMAL,
        runtime_state: hrc::Ur10eState::RUNTIME_PLAYING,
        source: hrc::Ur10eState::SOURCE_SIMULATED,
        ..Default::default()
    };
    let names: Vec<String> = plant.mocap_bodies().map(str::to_owned).collect();
    let mut frame = hrc::MocapFrame {
        source: hrc::MocapFrame::SOURCE_SIMULATED,
        num_bodies: names.len() as i16,
        bodies: names
            .iter()
            .enumerate()
            .map(|(i, n)| hrc::RigidBody {
                id: i as i32 + 1,
                name: n.clone(),
                tracking_valid: true,
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    let start = Instant::now();
    let mut next_mocap = 0.0;
    let mut seq = 0i64;
    let pace = cfg.pace;
    h.ready();
    let apply = |c: &hrc::JointVelocityCommand, plant: &mut Plant, stats: &mut SimStats| {
        h.count(in_cmd);
        let now = pace.stamp(plant);
        if c.valid_until_utime < now {
            stats.expired_commands += 1;
            return;
        }
        // As the UR bridge: a command may not claim to hold for longer than a dead
        // controller's may (a forged one valid for an hour is refused).
        let valid_s = (c.valid_until_utime - c.utime).max(0) as f64 * 1e-6;
        if valid_s > hrc_bridge::ur::MAX_VALIDITY_S {
            stats.expired_commands += 1;
            return;
        }
        plant.command(c.qd_radps, valid_s);
        stats.commands += 1;
    };
    while !ctx.shutdown.is_set() && cfg.duration_s.is_none_or(|d| plant.time_s() < d) {
        h.beat(now_utime());
        // Publish what the robot measures now: the mocap frame (when one is due) before
        // the state, so that a controller woken by the state has the frame already — on
        // simulated time the run must not depend on which thread dispatched first.
        let s = plant.measured_state();
        seq += 1;
        state.utime = cfg.pace.stamp(plant);
        state.seq = seq;
        // After an arm contact the simulated robot is in a protective stop, as a UR10e.
        state.safety_mode = if plant.in_protective_stop() {
            hrc::Ur10eState::SAFETY_MODE_PROTECTIVE_STOP
        } else {
            hrc::Ur10eState::SAFETY_MODE_NORMAL
        };
        state.q_rad = s.q_rad;
        state.qd_radps = s.qd_radps;
        state.tcp_pose_base = s.tcp_pose_base;
        state.controller_time_s = s.time_s;
        if plant.time_s() + 1e-9 >= next_mocap {
            frame.utime = state.utime;
            frame.seq += 1;
            frame.frame_number = frame.seq;
            for (b, n) in frame.bodies.iter_mut().zip(&names) {
                if let Some((p, q)) = plant.mocap_pose(n) {
                    b.position_m = p;
                    b.quaternion_wxyz = q;
                }
            }
            if cfg.mocap_on_bus {
                ctx.publish(channels::MOCAP, &frame).map_err(bus)?;
                h.count(out_mocap);
            }
            stats.mocap_frames += 1;
            next_mocap += mocap_period;
        }
        if cfg.robot_on_bus {
            ctx.publish(channels::UR10E_STATE, &state).map_err(bus)?;
            h.count(out_state);
        }
        // Commands.
        let commands_before = stats.commands;
        match cfg.pace {
            Pace::RealTime if !cfg.robot_on_bus => while commands.try_recv().is_some() {},
            Pace::Lockstep | Pace::Simulated { .. } => {
                let deadline = Instant::now() + cfg.command_timeout;
                let mut answered = false;
                while !answered && Instant::now() < deadline && !ctx.shutdown.is_set() {
                    let left = deadline.saturating_duration_since(Instant::now());
                    if let Some(Ok(c)) = commands.recv_timeout(left.min(Duration::from_millis(5))).map_err(bus)? {
                        answered = c.msg.state_seq >= seq;
                        apply(&c.msg, plant, &mut stats);
                    }
                }
                if !answered {
                    stats.command_timeouts += 1;
                }
            }
            Pace::RealTime => {
                while let Some(c) = commands.try_recv() {
                    if let Ok(c) = c {
                        apply(&c.msg, plant, &mut stats);
                    }
                }
            }
        }
        if stats.commands > commands_before {
            last_command = Some(Instant::now());
        }
        let now_silent = cfg.robot_on_bus
            && cfg.pace == Pace::RealTime
            && last_command.is_some_and(|t| t.elapsed() > CONTROLLER_SILENCE);
        if now_silent != silent {
            silent = now_silent;
            if silent {
                h.degraded("no command from a controller for 0.5 s: the arm holds");
            } else {
                h.recovered();
            }
        }
        h.guarded(in_cmd, commands.guard_stats());
        if let Some(g) = commands.guard_stats() {
            if g.second_source > reported_second {
                h.add(refused, g.second_source - reported_second);
                reported_second = g.second_source;
                stats.second_controller_commands = g.second_source;
                last_refusal_step = Some(stats.steps);
                h.degraded(&format!(
                    "refusing the commands of a second controller ({:x}); following {:x}",
                    g.last_second_source, g.followed
                ));
            } else if last_refusal_step.is_some_and(|s| stats.steps - s > 500) {
                // A second of simulated time without one.
                last_refusal_step = None;
                h.recovered();
            }
        }
        plant.step();
        on_step(plant);
        stats.steps += 1;
        if cfg.pace == Pace::RealTime {
            let target = start + Duration::from_secs_f64(stats.steps as f64 * dt);
            loop {
                let now = Instant::now();
                if now >= target {
                    break;
                }
                // Dispatch while waiting so commands are not delayed by the sleep.
                lcm.handle_timeout((target - now).min(Duration::from_millis(1))).map_err(bus)?;
            }
        }
    }
    stats.sim_time_s = plant.time_s();
    stats.wall_time_s = start.elapsed().as_secs_f64();
    Ok(stats)
}
