//! The bus over the real liblcm: memq, udpm on loopback, file logs, bad input,
//! overflow, threads and tokio.

use std::time::Duration;

use hrc_bus::{AnyOnChannel, AsyncDispatcher, Lcm, RecvError};
use hrc_msgs::{AnyMessage, Message, channels, hrc};

fn state(seq: i64) -> hrc::Ur10eState {
    hrc::Ur10eState { seq, utime: 1000 + seq, q_rad: [seq as f64; 6], ..Default::default() }
}

#[test]
fn memq_typed_roundtrip() {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let sub = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 16).expect("subscribe");
    for i in 0..5 {
        lcm.publish(channels::UR10E_STATE, &state(i)).expect("publish");
    }
    for i in 0..5 {
        let got = sub.recv_timeout(Duration::from_secs(2)).expect("handle").expect("message").expect("decodes");
        assert_eq!(got.msg, state(i));
        assert_eq!(got.channel, channels::UR10E_STATE);
    }
    assert_eq!(sub.stats().received, 5);
    assert_eq!(sub.stats().undecodable, 0);
}

#[test]
fn bad_bytes_are_counted_and_nothing_else_is_lost() {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let sub = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 64).expect("subscribe");
    let good = state(1).encode().expect("encodes");
    let mut wrong_fp = good.clone();
    wrong_fp[3] ^= 0x40;
    let mut huge_len = hrc::MocapFrame::default().encode().expect("encodes");
    // num_bodies sits right before the (empty) bodies at the end: claim 32767 bodies.
    let n = huge_len.len();
    huge_len[n - 2..].copy_from_slice(&i16::MAX.to_be_bytes());
    let inputs: Vec<Vec<u8>> = vec![
        good.clone(),
        good[..good.len() - 1].to_vec(),
        wrong_fp,
        Vec::new(),
        huge_len,
        [good.clone(), vec![0]].concat(),
        good.clone(),
    ];
    for b in &inputs {
        lcm.publish_raw(channels::UR10E_STATE, b).expect("publish");
    }
    let mut ok = 0;
    let mut bad = Vec::new();
    for _ in 0..inputs.len() {
        match sub.recv_timeout(Duration::from_secs(2)).expect("handle").expect("message") {
            Ok(m) => {
                assert_eq!(m.msg, state(1));
                ok += 1;
            }
            Err(RecvError::Decode { error, .. }) => bad.push(error.to_string()),
            Err(e) => panic!("unexpected {e}"),
        }
    }
    assert_eq!(ok, 2, "both good messages survive around the bad ones: {bad:?}");
    assert_eq!(bad.len(), 5);
    assert!(bad.iter().any(|e| e.contains("fingerprint")), "{bad:?}");
    assert_eq!(sub.stats().undecodable, 5);
    assert_eq!(sub.stats().received, 7);

    // Unknown channels, through a catch-all subscription of every project type.
    let any = lcm.subscribe_as::<AnyOnChannel>(".*", 16).expect("subscribe");
    lcm.publish_raw("SOMEONE_ELSES_CHANNEL", &good).expect("publish");
    lcm.publish(channels::MOCAP, &hrc::MocapFrame::default()).expect("publish");
    let first = any.recv_timeout(Duration::from_secs(2)).expect("handle").expect("message");
    assert!(matches!(first, Err(RecvError::UnknownChannel(c)) if c == "SOMEONE_ELSES_CHANNEL"));
    let second = any.recv_timeout(Duration::from_secs(2)).expect("handle").expect("message").expect("decodes");
    assert!(matches!(second.msg, AnyOnChannel(AnyMessage::Mocap(_))));
    assert_eq!(any.stats().undecodable, 1);
}

#[test]
fn full_queue_drops_oldest_and_counts() {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let sub = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 4).expect("subscribe");
    for i in 0..10 {
        lcm.publish(channels::UR10E_STATE, &state(i)).expect("publish");
    }
    while lcm.handle_timeout(Duration::from_millis(10)).expect("handle") {}
    assert_eq!(sub.stats(), hrc_bus::Stats { received: 10, undecodable: 0, dropped: 6 });
    let seqs: Vec<i64> = std::iter::from_fn(|| sub.try_recv()).map(|r| r.expect("decodes").msg.seq).collect();
    assert_eq!(seqs, [6, 7, 8, 9]);
}

#[test]
fn publishers_on_many_threads_and_a_dispatcher_thread() {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let sub = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 10_000).expect("subscribe");
    let dispatcher = lcm.spawn_dispatcher();
    std::thread::scope(|s| {
        for t in 0..4 {
            let lcm = lcm.clone();
            s.spawn(move || {
                for i in 0..500 {
                    lcm.publish(channels::UR10E_STATE, &state(t * 1000 + i)).expect("publish");
                }
            });
        }
    });
    let mut seen = Vec::new();
    while seen.len() < 2000 {
        match sub.recv_timeout(Duration::from_secs(5)).expect("handle") {
            Some(r) => seen.push(r.expect("decodes").msg.seq),
            None => break,
        }
    }
    dispatcher.stop();
    seen.sort_unstable();
    let want: Vec<i64> = (0..4).flat_map(|t| (0..500).map(move |i| t * 1000 + i)).collect();
    assert_eq!(seen, want);
    // Dropping a subscription while the instance lives on is fine.
    drop(sub);
    lcm.publish(channels::UR10E_STATE, &state(0)).expect("publish after unsubscribe");
    lcm.handle_timeout(Duration::from_millis(20)).expect("handle after unsubscribe");
}

#[test]
fn udpm_between_two_instances_on_loopback() {
    // A port of this test's own, so that parallel tests cannot hear each other.
    let url = "udpm://239.255.76.67:17671?ttl=0";
    let rx = Lcm::new(Some(url)).expect("udpm (is there a multicast route? see README)");
    let tx = Lcm::new(Some(url)).expect("udpm");
    let sub = rx.subscribe::<hrc::MocapFrame>(channels::MOCAP, 64).expect("subscribe");
    let frame = hrc::MocapFrame {
        seq: 42,
        num_bodies: 1,
        bodies: vec![hrc::RigidBody { id: 3, name: "turtlebot".into(), tracking_valid: true, ..Default::default() }],
        ..Default::default()
    };
    // udpm has no delivery guarantee; loopback delivers, but allow a retry.
    let mut got = None;
    for _ in 0..20 {
        tx.publish(channels::MOCAP, &frame).expect("publish");
        if let Some(r) = sub.recv_timeout(Duration::from_millis(200)).expect("handle") {
            got = Some(r.expect("decodes"));
            break;
        }
    }
    let got = got.expect("a frame arrives over loopback multicast");
    assert_eq!(got.msg, frame);
    assert!(got.recv_utime > 0);
}

#[test]
fn file_provider_writes_a_log_and_reads_it_back() {
    let dir = std::env::temp_dir().join(format!("hrc-bus-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let path = dir.join("t.lcmlog");
    {
        let w = Lcm::new(Some(&format!("file://{}?mode=w", path.display()))).expect("file writer");
        for i in 0..20 {
            w.publish(channels::UR10E_STATE, &state(i)).expect("write");
        }
        w.publish(channels::ROBOT_UTTERANCE, &hrc::RobotUtterance { text: "hello".into(), ..Default::default() })
            .expect("write");
    }
    let r = Lcm::new(Some(&format!("file://{}?mode=r&speed=0", path.display()))).expect("file reader");
    let states = r.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 100).expect("subscribe");
    let words = r.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 100).expect("subscribe");
    while let Ok(true) = r.handle_timeout(Duration::from_millis(200)) {}
    let seqs: Vec<i64> = std::iter::from_fn(|| states.try_recv()).map(|m| m.expect("decodes").msg.seq).collect();
    assert_eq!(seqs, (0..20).collect::<Vec<_>>());
    assert_eq!(words.try_recv().expect("one").expect("decodes").msg.text, "hello");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_urls_and_channels_are_errors() {
    assert!(Lcm::new(Some("nonsense://x")).is_err());
    assert!(Lcm::new(Some("a\0b")).is_err());
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    assert!(lcm.publish_raw("A\0B", b"x").is_err());
    let bad = hrc::MocapFrame { num_bodies: 2, ..Default::default() };
    let e = lcm.publish(channels::MOCAP, &bad).expect_err("inconsistent");
    assert!(e.to_string().contains("bodies"), "{e}");
}

#[test]
fn async_receive_under_tokio() {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let url = "udpm://239.255.76.67:17672?ttl=0";
        let rx = Lcm::new(Some(url)).expect("udpm");
        let tx = Lcm::new(Some(url)).expect("udpm");
        let sub = rx.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 16).expect("subscribe");
        let _d = AsyncDispatcher::spawn(&rx).expect("register fd");
        let u = hrc::RobotUtterance {
            utterance_id: 9,
            text: "shall I?".into(),
            expects_answer: true,
            ..Default::default()
        };
        let publisher = tokio::spawn({
            let u = u.clone();
            async move {
                for _ in 0..50 {
                    tx.publish(channels::ROBOT_UTTERANCE, &u).expect("publish");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            }
        });
        let got = tokio::time::timeout(Duration::from_secs(5), sub.recv()).await.expect("in time").expect("decodes");
        assert_eq!(got.msg, u);
        publisher.abort();
    });
}
