//! The UR bridge against controllers that refuse it: registers held by a fieldbus
//! (`IN_USE`) and a CB3-era controller (125 Hz). It reports why, forwards nothing, and keeps
//! trying without flooding the log.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hrc_bridge::ur::{UrBridgeConfig, run, script_config};
use hrc_bus::Lcm;
use hrc_msgs::{channels, hrc};
use hrc_rtde::ControllerVersion;
use hrc_rtde::server::{RtdeServer, ServerConfig};

fn bridge(lcm: &Lcm, addr: String, stop: &Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    let ctx = hrc_node::NodeContext::new(
        lcm,
        hrc_node::NodeKind::BridgeUr,
        &hrc_node::Shutdown::from_flag(stop.clone()),
        None,
    );
    let cfg = UrBridgeConfig {
        rtde_addr: addr,
        script_addr: None,
        script: script_config(),
        timeout: Duration::from_millis(500),
        retry: Duration::from_millis(100),
    };
    std::thread::spawn(move || {
        run(&ctx, &cfg).expect("the bridge itself does not fail");
    })
}

#[test]
fn registers_in_use_are_reported_by_name() {
    let cfg = ServerConfig { reserved_inputs: vec!["input_double_register_27".into()], ..ServerConfig::default() };
    let server = RtdeServer::bind_with("127.0.0.1:0", cfg).expect("bind");
    let lcm = Lcm::new(Some("memq://")).expect("lcm");
    let statuses = lcm.subscribe::<hrc::BridgeStatus>(channels::BRIDGE_STATUS, 256).expect("sub");
    let stop = Arc::new(AtomicBool::new(false));
    let b = bridge(&lcm, server.local_addr().to_string(), &stop);
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut seen = Vec::new();
    while Instant::now() < deadline && seen.len() < 3 {
        if let Some(Ok(s)) = statuses.recv_timeout(Duration::from_millis(50)).expect("recv")
            && s.msg.connection == hrc::BridgeStatus::CONNECTION_DISCONNECTED
        {
            seen.push(s.msg);
        }
    }
    stop.store(true, Ordering::Relaxed);
    b.join().expect("bridge thread");
    assert!(seen.len() >= 3, "the bridge kept trying: {} attempts seen", seen.len());
    for s in &seen {
        assert!(s.detail.contains("input_double_register_27") && s.detail.contains("IN_USE"), "{}", s.detail);
        assert!(!s.forwarding);
        assert_eq!(s.samples, 0, "no state was published");
    }
    assert!(server.stats().accepted >= 3, "{:?}", server.stats());
}

#[test]
fn an_older_controller_streams_at_125_hz() {
    let cfg = ServerConfig {
        controller_version: ControllerVersion { major: 3, minor: 15, bugfix: 7, build: 0 },
        sample_rate_hz: 500.0,
        max_frequency_hz: 125.0,
        ..ServerConfig::default()
    };
    let server = Arc::new(RtdeServer::bind_with("127.0.0.1:0", cfg).expect("bind"));
    let lcm = Lcm::new(Some("memq://")).expect("lcm");
    let states = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 4096).expect("sub");
    let stop = Arc::new(AtomicBool::new(false));
    let feeder = {
        let (server, stop) = (server.clone(), stop.clone());
        std::thread::spawn(move || {
            let start = Instant::now();
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let s = hrc_rtde::server::OutputSample { timestamp: k as f64 * 0.002, ..Default::default() };
                server.publish(&s);
                k += 1;
                std::thread::sleep((start + Duration::from_micros(2000 * k)).saturating_duration_since(Instant::now()));
            }
        })
    };
    let b = bridge(&lcm, server.local_addr().to_string(), &stop);
    let mut stamps = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && stamps.len() < 50 {
        if let Some(Ok(s)) = states.recv_timeout(Duration::from_millis(50)).expect("recv") {
            stamps.push(s.msg.controller_time_s);
        }
    }
    stop.store(true, Ordering::Relaxed);
    b.join().expect("bridge thread");
    feeder.join().expect("feeder");
    assert!(stamps.len() >= 50, "{} states", stamps.len());
    // Every fourth sample of the 500 Hz robot: 8 ms apart.
    for w in stamps.windows(2) {
        let d = w[1] - w[0];
        assert!((d - 0.008).abs() < 1e-9, "states {d} s apart");
    }
}

#[test]
fn a_program_that_cannot_be_made_fails_the_bridge_with_the_script_error_as_its_source() {
    let lcm = Lcm::new(Some("memq://")).expect("lcm");
    let ctx = hrc_node::NodeContext::new(&lcm, hrc_node::NodeKind::BridgeUr, &hrc_node::Shutdown::new(), None);
    let cfg = UrBridgeConfig {
        rtde_addr: "127.0.0.1:9".into(),
        script_addr: None,
        script: hrc_rtde::script::ScriptConfig { speedj_periods: 0, ..script_config() },
        timeout: Duration::from_millis(100),
        retry: Duration::from_millis(100),
    };
    let e = run(&ctx, &cfg).expect_err("speedj_periods = 0 is refused");
    assert!(matches!(e, hrc_bridge::natnet::BridgeError::Program(_)), "{e:?}");
    let source = std::error::Error::source(&e).expect("the script error is the source");
    assert!(source.to_string().contains("speedj_periods"), "{source}");
}
