//! The NatNet bridge against the project's NatNet test server over loopback (NatNet 4.1,
//! unicast): frames reach the bus named and in the world frame, a bad packet is counted
//! and never published, a silent server is reported and the bridge connects again.

use std::net::{Ipv4Addr, SocketAddrV4};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hrc_bridge::Calibration;
use hrc_bridge::natnet::{NatNetBridgeConfig, run};
use hrc_bus::Lcm;
use hrc_msgs::{channels, hrc};
use hrc_natnet::client::{ClientConfig, Transport};
use hrc_natnet::server::{ServerConfig, TestServer};
use hrc_natnet::{
    DataDescription, FrameOfData, ModelDefinitions, PrecisionTimestamp, RigidBody, RigidBodyDescription, Version,
};

fn models() -> ModelDefinitions {
    let rb = |id: i32, name: &str| {
        DataDescription::RigidBody(RigidBodyDescription {
            name: name.into(),
            id,
            parent_id: -1,
            offset: [0.0; 3],
            orientation_offset: None,
            markers: Vec::new(),
        })
    };
    ModelDefinitions { descriptions: vec![rb(1, "TurtleBot3"), rb(2, "Hand")] }
}

fn frame(i: u64) -> FrameOfData {
    FrameOfData {
        frame_number: i as i32,
        rigid_bodies: vec![
            RigidBody {
                id: 1,
                position: [0.001 * i as f32, 0.1, 0.2],
                orientation: [0.0, 0.0, 0.0, 1.0],
                mean_error: 0.0004,
                params: RigidBody::TRACKING_VALID,
            },
            RigidBody {
                id: 2,
                position: [0.5, 1.0, -0.3],
                orientation: [0.0, 0.0, 0.0, 1.0],
                mean_error: 0.0,
                params: 0,
            },
        ],
        camera_mid_exposure: 1_000_000,
        transmit: 1_050_000,
        precision_timestamp: Some(PrecisionTimestamp { seconds: 1_700_000_000 + i as u32, fraction: 0 }),
        ..Default::default()
    }
}

/// Serves frames every 8 ms until `stop`; sends one truncated frame after frame 20.
fn serve(port: u16, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let mut cfg = ServerConfig::new(SocketAddrV4::new(Ipv4Addr::LOCALHOST, port), Version::V4_1);
        cfg.models = models();
        let mut server = TestServer::bind(cfg).expect("bind the test server");
        let mut i = 0u64;
        let mut next = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            let _ = server.poll(Duration::from_millis(2));
            if Instant::now() >= next && !server.clients().is_empty() {
                next += Duration::from_millis(8);
                server.send_frame(&frame(i)).expect("send");
                if i == 20 {
                    let bytes = hrc_natnet::encode_frame(&frame(i), Version::V4_1).expect("encode");
                    // The header still announces the whole payload: a truncated packet.
                    server.send_raw(&bytes[..bytes.len() - 7]).expect("send raw");
                }
                i += 1;
            }
        }
        i
    })
}

fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).expect("bind");
    s.local_addr().expect("addr").port()
}

#[test]
fn frames_reach_the_bus_and_a_silent_server_is_reported() {
    let port = free_udp_port();
    let stop_server = Arc::new(AtomicBool::new(false));
    let server = serve(port, stop_server.clone());

    let lcm = Lcm::new(Some("memq://")).expect("lcm");
    let mocap = lcm.subscribe::<hrc::MocapFrame>(channels::MOCAP, 4096).expect("sub");
    let statuses = lcm.subscribe::<hrc::BridgeStatus>(channels::BRIDGE_STATUS, 256).expect("sub");
    let mut client = ClientConfig::new(Ipv4Addr::LOCALHOST, Ipv4Addr::LOCALHOST);
    client.command_port = port;
    client.transport = Transport::Unicast;
    client.bitstream_version = Some(Version::V4_1);
    let calibration = Calibration::from_toml(
        "[transform]\nrotation_wxyz = [0.7071067811865476, 0.7071067811865476, 0.0, 0.0]\n\
         translation_m = [-0.4, 0.0, 0.0]\n[bodies]\n\"TurtleBot3\" = \"turtlebot\"\n",
    )
    .expect("calibration");
    let cfg = NatNetBridgeConfig { client, calibration, retry: Duration::from_millis(200) };
    let stop_bridge = Arc::new(AtomicBool::new(false));
    let bridge = {
        let shutdown = hrc_node::Shutdown::from_flag(stop_bridge.clone());
        let ctx = hrc_node::NodeContext::new(&lcm, hrc_node::NodeKind::BridgeNatnet, &shutdown, None);
        std::thread::spawn(move || run(&ctx, &cfg))
    };

    // Frames: named, in the world frame, with the tracking flags; never a half frame.
    let mut frames = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while frames.len() < 100 && Instant::now() < deadline {
        if let Some(Ok(m)) = mocap.recv_timeout(Duration::from_millis(100)).expect("recv") {
            frames.push(m.msg);
        }
    }
    assert!(frames.len() >= 100, "{} frames in 20 s", frames.len());
    for f in &frames {
        assert_eq!(f.source, hrc::MocapFrame::SOURCE_NATNET);
        assert_eq!(f.bodies.len(), 2, "frame {}", f.frame_number);
        let (tb, hand) = (&f.bodies[0], &f.bodies[1]);
        assert_eq!((tb.name.as_str(), hand.name.as_str()), ("turtlebot", "Hand"));
        assert!(tb.tracking_valid && !hand.tracking_valid);
        // Capture (x, 0.1, 0.2), y up → world (x - 0.4, -0.2, 0.1).
        let x = 0.001 * f.frame_number as f64;
        assert!((tb.position_m[0] - (x - 0.4)).abs() < 1e-6, "{:?} at frame {}", tb.position_m, f.frame_number);
        assert!((tb.position_m[1] + 0.2).abs() < 1e-6 && (tb.position_m[2] - 0.1).abs() < 1e-6);
        assert!((tb.mean_error_m - 0.0004).abs() < 1e-9);
        assert!((f.latency_ms - 5.0).abs() < 1e-3, "50 000 ticks of a 10 MHz clock: {}", f.latency_ms);
    }
    for w in frames.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1);
        assert!(w[1].frame_number > w[0].frame_number);
    }
    // The truncated packet was counted, not published.
    let mut connected = None;
    let deadline = Instant::now() + Duration::from_secs(10);
    while connected.is_none() && Instant::now() < deadline {
        if let Some(Ok(s)) = statuses.recv_timeout(Duration::from_millis(100)).expect("recv")
            && s.msg.connection == hrc::BridgeStatus::CONNECTION_CONNECTED
            && s.msg.decode_errors >= 1
            && s.msg.samples >= 50
        {
            connected = Some(s.msg);
        }
    }
    let s = connected.expect("a connected status with the decode error");
    assert_eq!(s.bridge, "natnet");
    assert_eq!(s.decode_errors, 1);
    assert!(s.forwarding);
    assert!(s.rate_hz > 50.0 && s.rate_hz < 200.0, "rate {}", s.rate_hz);
    assert!((0..100_000).contains(&s.last_sample_age_us), "age {}", s.last_sample_age_us);

    // The server goes away: the bridge reports the silence and keeps trying.
    stop_server.store(true, Ordering::Relaxed);
    let sent = server.join().expect("server thread");
    assert!(sent >= 100);
    let mut lost = None;
    let deadline = Instant::now() + Duration::from_secs(10);
    while lost.is_none() && Instant::now() < deadline {
        if let Some(Ok(s)) = statuses.recv_timeout(Duration::from_millis(100)).expect("recv")
            && s.msg.connection == hrc::BridgeStatus::CONNECTION_DISCONNECTED
        {
            lost = Some(s.msg);
        }
    }
    let lost = lost.expect("a disconnected status after the server stopped");
    assert!(lost.detail.contains("no frame"), "{}", lost.detail);
    assert!(!lost.forwarding);

    // It comes back on the same port: frames flow again.
    let stop_server = Arc::new(AtomicBool::new(false));
    let server = serve(port, stop_server.clone());
    // What the first server sent before it stopped.
    let mut before = frames.last().map_or(0, |f| f.seq);
    while let Some(m) = mocap.try_recv() {
        before = before.max(m.expect("decodes").msg.seq);
    }
    let mut again = None;
    let deadline = Instant::now() + Duration::from_secs(20);
    while again.is_none() && Instant::now() < deadline {
        if let Some(Ok(m)) = mocap.recv_timeout(Duration::from_millis(100)).expect("recv")
            && m.msg.seq > before
            && m.msg.frame_number > 25
        {
            again = Some(m.msg);
        }
    }
    assert!(again.is_some(), "no frame from the restarted server (after its bad packet)");
    stop_bridge.store(true, Ordering::Relaxed);
    stop_server.store(true, Ordering::Relaxed);
    let stats = bridge.join().expect("bridge thread").expect("bridge ran");
    server.join().expect("server thread");
    assert!(stats.connects >= 2, "{stats:?}");
    assert_eq!(stats.decode_errors, 2, "one truncated packet per server run: {stats:?}");
}
