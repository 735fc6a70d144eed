//! The URScript bridge program: its text, its upload, and the emulator of its effect.

use std::io::Read;
use std::net::TcpListener;
use std::thread;
use std::time::{Duration, Instant};

use hrc_rtde::Value;
use hrc_rtde::script::{
    self, Motion, ScriptConfig, ScriptEmulator, ScriptError, StopReason, command, program, status, upload_script,
};
use hrc_rtde::server::{ConnectionId, InputRegisters, WriteStamp};
use hrc_rtde::vars::{InputVariable, input_type};

fn config() -> ScriptConfig {
    ScriptConfig {
        watchdog_min_hz: 50.0,
        speedj_periods: 1,
        max_joint_speed: 2.5,
        max_joint_acceleration: 40.0,
        hold_deceleration: 2.0,
    }
}

/// Writes the bridge's input recipe into `regs` as an input package at `at` would.
fn feed(regs: &mut InputRegisters, at: Instant, cmd: i32, qd: [f64; 6], a: f64) {
    let stamp = WriteStamp { at, connection: ConnectionId(1), sequence: 1 };
    assert!(regs.set(InputVariable::IntRegister(script::COMMAND_REGISTER), Value::Int32(cmd), stamp));
    for (r, v) in script::QD_REGISTERS.iter().zip(qd) {
        assert!(regs.set(InputVariable::DoubleRegister(*r), Value::Double(v), stamp));
    }
    assert!(regs.set(InputVariable::DoubleRegister(script::ACCELERATION_REGISTER), Value::Double(a), stamp));
}

#[test]
fn register_map_is_the_upper_range_and_the_recipe_is_valid() {
    assert_eq!(script::INPUT_RECIPE[0], script::WATCHDOG_VARIABLE);
    assert_eq!(script::INPUT_RECIPE[0], format!("input_int_register_{}", script::COMMAND_REGISTER));
    for (name, r) in script::INPUT_RECIPE[1..7].iter().zip(script::QD_REGISTERS) {
        assert_eq!(*name, format!("input_double_register_{r}"));
    }
    assert_eq!(script::INPUT_RECIPE[7], format!("input_double_register_{}", script::ACCELERATION_REGISTER));
    assert!(script::INPUT_RECIPE.iter().all(|n| input_type(n).is_some()));
    assert_eq!(script::OUTPUT_REGISTERS, ["output_int_register_24", "output_int_register_25"]);
    let registers = [script::COMMAND_REGISTER, script::ACCELERATION_REGISTER, script::STATUS_REGISTER];
    assert!(registers.iter().chain(&script::QD_REGISTERS).all(|r| (24..48).contains(r)));
}

#[test]
fn program_text_uses_the_register_map_and_is_block_balanced() {
    let text = program(&ScriptConfig { speedj_periods: 4, ..config() }).expect("program");
    for line in [
        "def hrc_speedj_bridge():",
        "rtde_set_watchdog(\"input_int_register_24\", 50.0, \"stop\")",
        "cmd = read_input_integer_register(24)",
        "a = read_input_float_register(30)",
        "v = read_input_float_register(24 + i)",
        "speedj(qd, a, 0.008)",
        "speedj(zero, 2.0, 0.008)",
        "write_output_integer_register(24, 2)",
        "write_output_integer_register(25, heartbeat)",
        "if heartbeat >= 1000000:",
        "v = 2.5",
        "v = -2.5",
        "a = 40.0",
        "stopj(2.0)",
        "halt",
    ] {
        assert!(text.lines().any(|l| l.trim() == line), "missing {line:?} in\n{text}");
    }
    // Every def/if/while opens a block that one `end` closes.
    let opens = text
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with("def ") || l.starts_with("if ") || l.starts_with("while "))
        .count();
    let ends = text.lines().filter(|l| l.trim() == "end").count();
    assert_eq!(opens, ends, "{text}");
    assert!(text.ends_with("end\n"));
    assert!(!text.contains('\t'));
}

#[test]
fn invalid_configurations_are_refused() {
    for bad in [
        ScriptConfig { watchdog_min_hz: 0.0, ..config() },
        ScriptConfig { watchdog_min_hz: 600.0, ..config() },
        ScriptConfig { speedj_periods: 0, ..config() },
        ScriptConfig { speedj_periods: 51, ..config() },
        ScriptConfig { max_joint_speed: f64::NAN, ..config() },
        ScriptConfig { max_joint_acceleration: -1.0, ..config() },
        ScriptConfig { hold_deceleration: f64::INFINITY, ..config() },
    ] {
        assert!(matches!(program(&bad), Err(ScriptError::Config { .. })), "{bad:?}");
        assert!(ScriptEmulator::new(bad, Instant::now()).is_err());
    }
}

#[test]
fn a_refused_configuration_names_the_field_and_its_value() {
    let e = program(&ScriptConfig { speedj_periods: 51, ..config() }).unwrap_err();
    assert!(
        matches!(e, ScriptError::Config { field: "speedj_periods", value, expected: "in 1..=50" } if value == 51.0),
        "{e:?}"
    );
    assert_eq!(e.to_string(), "invalid script configuration: speedj_periods must be in 1..=50, is 51");
    let e = program(&ScriptConfig { watchdog_min_hz: 600.0, ..config() }).unwrap_err();
    assert!(matches!(e, ScriptError::Config { field: "watchdog_min_hz", value, .. } if value == 600.0), "{e:?}");
    let e = program(&ScriptConfig { max_joint_speed: -1.0, ..config() }).unwrap_err();
    assert!(e.to_string().contains("max_joint_speed must be a positive number, is -1"), "{e}");
}

/// A loopback port that refuses connections for as long as the returned socket lives:
/// bound, not listening. A port freed at once can be taken by another test's server
/// before the connection is tried.
fn refusing_port() -> (tokio::net::TcpSocket, std::net::SocketAddr) {
    let reserved = tokio::net::TcpSocket::new_v4().expect("socket");
    reserved.bind("127.0.0.1:0".parse().expect("addr")).expect("bind");
    let addr = reserved.local_addr().expect("addr");
    (reserved, addr)
}

#[test]
fn a_failed_upload_keeps_the_os_error_as_its_source() {
    let (_reserved, addr) = refusing_port();
    let e = upload_script(addr, "def p():\nend\n", Duration::from_secs(1)).unwrap_err();
    assert!(matches!(e, ScriptError::Io(_)), "{e:?}");
    let source = std::error::Error::source(&e).expect("the OS error is the source");
    assert!(source.downcast_ref::<std::io::Error>().is_some(), "{source:?}");
}

#[test]
fn upload_sends_the_text_and_closes() {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    let receiver = thread::spawn(move || {
        let (mut s, _) = listener.accept().expect("accept");
        let mut got = String::new();
        s.read_to_string(&mut got).expect("read");
        got
    });
    let text = program(&config()).expect("program");
    upload_script(addr, &text, Duration::from_secs(5)).expect("upload");
    assert_eq!(receiver.join().expect("receiver"), text);

    // A text without a final newline gets one; a closed port is an I/O error.
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    let receiver = thread::spawn(move || {
        let (mut s, _) = listener.accept().expect("accept");
        let mut got = String::new();
        s.read_to_string(&mut got).expect("read");
        got
    });
    upload_script(addr, "textmsg(\"hi\")", Duration::from_secs(5)).expect("upload");
    assert_eq!(receiver.join().expect("receiver"), "textmsg(\"hi\")\n");
    // Held until the end of the test (the socket shadowed by its address was dropped at
    // once, freeing the port).
    let (_reserved, closed) = refusing_port();
    assert!(matches!(upload_script(closed, "x", Duration::from_millis(500)), Err(ScriptError::Io(_))));
}

#[test]
fn emulator_waits_for_hold_then_tracks_clamped_speedj() {
    let t0 = Instant::now();
    let mut emu = ScriptEmulator::new(config(), t0).expect("emulator");
    let mut regs = InputRegisters::default();
    let ms = |n: u64| t0 + Duration::from_millis(n);

    // A stale SPEEDJ left in the registers is not obeyed before a HOLD.
    feed(&mut regs, ms(1), command::SPEEDJ, [1.0; 6], 1.0);
    let tick = emu.tick(&regs, ms(2));
    assert_eq!(tick.status, status::WAITING);
    assert_eq!(tick.motion, Motion::Hold { deceleration: 2.0 });
    assert_eq!(tick.heartbeat, 1);

    feed(&mut regs, ms(3), command::HOLD, [0.0; 6], 1.0);
    let tick = emu.tick(&regs, ms(4));
    assert_eq!((tick.status, tick.heartbeat), (status::READY, 2));

    feed(&mut regs, ms(5), command::SPEEDJ, [0.1, -5.0, 5.0, 0.0, -0.2, 3.0], 100.0);
    let tick = emu.tick(&regs, ms(6));
    assert_eq!(tick.status, status::MOVING);
    assert_eq!(tick.motion, Motion::SpeedJ { qd: [0.1, -2.5, 2.5, 0.0, -0.2, 2.5], acceleration: 40.0 });
    assert_eq!(tick.stopped, None);
    assert!(emu.running());
}

#[test]
fn emulator_samples_once_per_speedj_time() {
    let t0 = Instant::now();
    let mut emu = ScriptEmulator::new(ScriptConfig { speedj_periods: 4, ..config() }, t0).expect("emulator");
    let mut regs = InputRegisters::default();
    feed(&mut regs, t0 + Duration::from_millis(1), command::HOLD, [0.0; 6], 1.0);
    let mut heartbeats = Vec::new();
    for cycle in 0..8u64 {
        if cycle == 1 {
            feed(&mut regs, t0 + Duration::from_millis(2), command::SPEEDJ, [0.5; 6], 1.0);
        }
        let tick = emu.tick(&regs, t0 + Duration::from_millis(2 + 2 * cycle));
        heartbeats.push(tick.heartbeat);
        let expected = if cycle < 4 { status::READY } else { status::MOVING };
        assert_eq!(tick.status, expected, "cycle {cycle}");
    }
    assert_eq!(heartbeats, [1, 1, 1, 1, 2, 2, 2, 2]);
}

#[test]
fn emulator_stops_on_watchdog_bad_commands_and_bad_values() {
    let t0 = Instant::now();
    let ms = |n: u64| t0 + Duration::from_millis(n);

    // Watchdog at 50 Hz: more than 20 ms without a write of input_int_register_24.
    let mut emu = ScriptEmulator::new(config(), t0).expect("emulator");
    let mut regs = InputRegisters::default();
    feed(&mut regs, ms(1), command::HOLD, [0.0; 6], 1.0);
    assert_eq!(emu.tick(&regs, ms(20)).stopped, None);
    let tick = emu.tick(&regs, ms(22));
    assert_eq!(tick.stopped, Some(StopReason::Watchdog));
    assert_eq!(tick.status, status::READY, "a stopped program writes nothing");
    assert_eq!(tick.motion, Motion::Stop { deceleration: 2.0 });
    feed(&mut regs, ms(23), command::HOLD, [0.0; 6], 1.0);
    assert_eq!(emu.tick(&regs, ms(24)).stopped, Some(StopReason::Watchdog), "stays stopped");
    assert!(!emu.running());

    // A controller that was itself paused (its thread not scheduled for 29 ms) does not
    // blame the peer for the cycles that did not run; the window starts again.
    let mut emu = ScriptEmulator::new(config(), t0).expect("emulator");
    let mut regs = InputRegisters::default();
    feed(&mut regs, ms(1), command::HOLD, [0.0; 6], 1.0);
    assert_eq!(emu.tick(&regs, ms(2)).stopped, None);
    emu.resume_after_pause(ms(31));
    assert_eq!(emu.tick(&regs, ms(31)).stopped, None);
    assert_eq!(emu.tick(&regs, ms(51)).stopped, None);
    assert_eq!(emu.tick(&regs, ms(52)).stopped, Some(StopReason::Watchdog), "no write within the new window");

    // Writes from before the program started do not feed the watchdog.
    let mut emu = ScriptEmulator::new(config(), ms(100)).expect("emulator");
    assert_eq!(emu.tick(&regs, ms(110)).stopped, None);
    assert_eq!(emu.tick(&regs, ms(121)).stopped, Some(StopReason::Watchdog));

    let cases = [
        (7, [0.0; 6], 1.0, StopReason::UnknownCommand(7)),
        (command::SPEEDJ, [0.0; 6], 0.0, StopReason::BadAcceleration),
        (command::SPEEDJ, [0.0; 6], f64::NAN, StopReason::BadAcceleration),
        (command::SPEEDJ, [0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0], 1.0, StopReason::NanVelocity),
    ];
    for (cmd, qd, a, reason) in cases {
        let mut emu = ScriptEmulator::new(config(), t0).expect("emulator");
        let mut regs = InputRegisters::default();
        feed(&mut regs, ms(1), command::HOLD, [0.0; 6], 1.0);
        emu.tick(&regs, ms(2));
        feed(&mut regs, ms(3), cmd, qd, a);
        let tick = emu.tick(&regs, ms(4));
        assert_eq!((tick.stopped, tick.status), (Some(reason), status::FAULT), "{cmd} {qd:?} {a}");
        assert_eq!(tick.motion, Motion::Stop { deceleration: 2.0 });
    }
}
