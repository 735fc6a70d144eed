//! Client ↔ server on 127.0.0.1 ephemeral ports.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use hrc_rtde::client::{ClientError, Received, RtdeClient};
use hrc_rtde::server::{OutputSample, RtdeServer, ServerConfig, SetupKind, codes};
use hrc_rtde::vars::InputVariable;
use hrc_rtde::{
    ClientMessage, CodecErrorKind, ControllerMessage, ControllerVersion, Framer, MessageLevel, ProtocolVersion, Sender,
    SetupSlot, TextMessage, Value, script,
};

const T: Duration = Duration::from_secs(5);
const OUTPUTS: [&str; 7] =
    ["timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "robot_mode", "safety_mode", "runtime_state"];

fn server_with(config: ServerConfig) -> RtdeServer {
    RtdeServer::bind_with("127.0.0.1:0", config).expect("bind")
}

fn server() -> RtdeServer {
    server_with(ServerConfig { queue_capacity: 4096, ..ServerConfig::default() })
}

fn connect(server: &RtdeServer) -> RtdeClient {
    RtdeClient::connect(server.local_addr(), T).expect("connect")
}

/// Sample `i` of a deterministic trajectory.
fn sample(i: u64) -> OutputSample {
    let x = i as f64;
    OutputSample {
        timestamp: x * 0.002,
        actual_q: std::array::from_fn(|j| x * 0.001 + j as f64),
        actual_qd: std::array::from_fn(|j| -(j as f64) * 0.5),
        actual_tcp_pose: [0.5, -0.2, 0.3, 0.0, 3.1, 0.0],
        robot_mode: codes::ROBOT_MODE_RUNNING,
        safety_mode: codes::SAFETY_MODE_NORMAL,
        runtime_state: codes::RUNTIME_STATE_PLAYING,
        ..OutputSample::default()
    }
}

fn timestamp_of(r: Received) -> f64 {
    match r {
        Received::Data(d) => d.values[0].as_f64().expect("timestamp"),
        Received::Text(t) => panic!("unexpected text {t:?}"),
    }
}

fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + T;
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting until {what}");
        thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_refused_server_configuration_names_the_field() {
    use hrc_rtde::server::ServerError;
    let e = RtdeServer::bind_with("127.0.0.1:0", ServerConfig { sample_rate_hz: 0.0, ..ServerConfig::default() })
        .unwrap_err();
    assert!(matches!(e, ServerError::Config { field: "sample_rate_hz", value, .. } if value == 0.0), "{e:?}");
    assert_eq!(e.to_string(), "invalid server configuration: sample_rate_hz must be positive, is 0");
    let e = RtdeServer::bind_with("127.0.0.1:0", ServerConfig { queue_capacity: 0, ..ServerConfig::default() })
        .unwrap_err();
    assert!(matches!(e, ServerError::Config { field: "queue_capacity", .. }), "{e:?}");
    // A bind failure keeps the OS error.
    let taken = server();
    let e = RtdeServer::bind(taken.local_addr()).unwrap_err();
    assert!(matches!(e, ServerError::Bind { .. }), "{e:?}");
    assert!(std::error::Error::source(&e).is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()));
}

#[test]
fn handshake_negotiates_v2_and_reports_the_controller_version() {
    let server = server();
    let mut c = connect(&server);
    assert_eq!(c.protocol_version(), ProtocolVersion::V2);
    assert_eq!(
        c.controller_version().expect("version"),
        ControllerVersion { major: 5, minor: 12, bugfix: 2, build: 0 }
    );

    let custom = ControllerVersion { major: 5, minor: 21, bugfix: 0, build: 7 };
    let server2 = server_with(ServerConfig { controller_version: custom, ..ServerConfig::default() });
    let mut c2 = connect(&server2);
    assert_eq!(c2.controller_version().expect("version"), custom);
}

#[test]
fn outputs_at_500_and_125_hz_get_every_and_every_fourth_sample() {
    let server = server();
    let mut fast = connect(&server);
    let mut slow = connect(&server);
    let r_fast = fast.setup_outputs(500.0, &OUTPUTS).expect("setup 500");
    let r_slow = slow.setup_outputs(125.0, &OUTPUTS).expect("setup 125");
    assert_eq!(r_fast.recipe().id(), Some(1));
    assert_eq!(r_fast.recipe().package_len(), 168);
    fast.start().expect("start");
    slow.start().expect("start");
    for i in 0..100 {
        server.publish(&sample(i));
    }
    for i in 0..100u64 {
        let r = fast.recv(T).expect("500 Hz data");
        let Received::Data(d) = &r else { panic!("{r:?}") };
        let s = sample(i);
        assert_eq!(r_fast.value(d, "timestamp"), Some(&Value::Double(s.timestamp)));
        assert_eq!(r_fast.value(d, "actual_q"), Some(&Value::Vector6d(s.actual_q)));
        assert_eq!(r_fast.value(d, "actual_qd"), Some(&Value::Vector6d(s.actual_qd)));
        assert_eq!(r_fast.value(d, "actual_TCP_pose"), Some(&Value::Vector6d(s.actual_tcp_pose)));
        assert_eq!(r_fast.value(d, "robot_mode"), Some(&Value::Int32(7)));
        assert_eq!(r_fast.value(d, "safety_mode"), Some(&Value::Int32(1)));
        assert_eq!(r_fast.value(d, "runtime_state"), Some(&Value::Uint32(2)));
    }
    for k in 0..25u64 {
        let t = timestamp_of(slow.recv(T).expect("125 Hz data"));
        assert_eq!(t, sample(4 * k).timestamp);
    }
    assert!(matches!(slow.recv(Duration::from_millis(50)), Err(ClientError::Timeout { .. })));
    assert_eq!(r_slow.frequency(), 125.0);
    let infos = server.connections();
    let mut divisors: Vec<_> = infos.iter().filter_map(|i| i.output_divisor).collect();
    divisors.sort();
    assert_eq!(divisors, [1, 4]);
    assert_eq!(fast.decode_errors().total() + slow.decode_errors().total(), 0);
}

#[test]
fn v1_client_is_served_at_125_hz_without_recipe_ids() {
    let server = server_with(ServerConfig {
        max_protocol_version: ProtocolVersion::V1,
        queue_capacity: 4096,
        ..ServerConfig::default()
    });
    let mut c = connect(&server);
    assert_eq!(c.protocol_version(), ProtocolVersion::V1, "falls back to v1");
    let r = c.setup_outputs(500.0, &["timestamp", "actual_q"]).expect("setup");
    assert_eq!(r.recipe().id(), None);
    let inputs = c.setup_inputs(&["speed_slider_fraction"]).expect("inputs");
    c.start().expect("start");
    for i in 0..8 {
        server.publish(&sample(i));
    }
    let Received::Data(d) = c.recv(T).expect("data") else { panic!("text") };
    assert_eq!(d.recipe_id, None);
    assert_eq!(d.values[0], Value::Double(0.0));
    assert_eq!(timestamp_of(c.recv(T).expect("data")), sample(4).timestamp);
    c.send(&inputs, &[Value::Double(0.25)]).expect("send");
    wait_until("v1 input applied", || server.inputs().speed_slider_fraction == 0.25);
}

#[test]
fn inputs_written_by_a_client_appear_in_the_table_with_stamps() {
    let server = server();
    let mut c = connect(&server);
    let bridge = c.setup_inputs(&script::INPUT_RECIPE).expect("bridge recipe");
    let slider = c
        .setup_inputs(&["speed_slider_mask", "speed_slider_fraction", "input_bit_registers0_to_31"])
        .expect("slider recipe");
    let bit = c.setup_inputs(&["input_bit_register_64", "external_force_torque"]).expect("bit recipe");
    assert_eq!(bridge.recipe().id(), Some(1), "input recipes are numbered 1, 2, 3");
    assert_eq!(slider.recipe().id(), Some(2));
    assert_eq!(bit.recipe().id(), Some(3));
    assert_eq!(bridge.recipe().package_len(), 64);

    // Before S, input packages are ignored.
    c.send(&slider, &[Value::Uint32(1), Value::Double(0.5), Value::Uint32(5)]).expect("send");
    c.start().expect("start with inputs only");
    wait_until("ignored counted", || server.connections()[0].inputs_ignored == 1);
    assert_eq!(server.input_sequence(), 0);

    let qd = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6];
    let mut values = vec![Value::Int32(script::command::SPEEDJ)];
    values.extend(qd.iter().map(|v| Value::Double(*v)));
    values.push(Value::Double(1.5));
    c.send(&bridge, &values).expect("send bridge");
    c.send(&slider, &[Value::Uint32(1), Value::Double(0.75), Value::Uint32(0x8000_0001)]).expect("send slider");
    c.send(&bit, &[Value::Bool(true), Value::Vector6d([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])]).expect("send bit");
    wait_until("three inputs applied", || server.input_sequence() == 3);

    let inputs = server.inputs();
    assert_eq!(inputs.int_registers[24], script::command::SPEEDJ);
    assert_eq!(&inputs.double_registers[24..30], &qd);
    assert_eq!(inputs.double_registers[30], 1.5);
    assert_eq!(inputs.speed_slider_mask, 1);
    assert_eq!(inputs.speed_slider_fraction, 0.75);
    assert!(inputs.bit(0) && inputs.bit(31) && !inputs.bit(1));
    assert!(inputs.bit(64));
    assert_eq!(inputs.external_force_torque, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);

    let me = server.connections()[0].id;
    let stamp = inputs.last_write(InputVariable::IntRegister(24)).expect("stamped");
    assert_eq!(stamp.connection, me);
    assert_eq!(stamp.sequence, 1);
    assert_eq!(inputs.last_write(InputVariable::SpeedSliderFraction).map(|s| s.sequence), Some(2));
    assert_eq!(inputs.last_write(InputVariable::BitRegister(64)).map(|s| s.sequence), Some(3));
    assert_eq!(inputs.last_write(InputVariable::IntRegister(0)), None);
    assert!(stamp.at <= Instant::now());

    // Inputs can be read back as outputs.
    let mut reader = connect(&server);
    let r = reader.setup_outputs(500.0, &["input_int_register_24", "input_double_register_30"]).expect("setup");
    reader.start().expect("start");
    server.publish(&sample(0));
    let Received::Data(d) = reader.recv(T).expect("data") else { panic!("text") };
    assert_eq!(r.value(&d, "input_int_register_24"), Some(&Value::Int32(1)));
    assert_eq!(r.value(&d, "input_double_register_30"), Some(&Value::Double(1.5)));
}

#[test]
fn not_found_and_in_use_are_typed_errors_naming_the_field() {
    let server = server_with(ServerConfig {
        reserved_inputs: vec!["input_int_register_0".to_owned()],
        ..ServerConfig::default()
    });
    let mut a = connect(&server);
    match a.setup_outputs(500.0, &["timestamp", "actual_Q"]) {
        Err(ClientError::NotFound(name)) => assert_eq!(name, "actual_Q"),
        other => panic!("{other:?}"),
    }
    match a.setup_inputs(&["input_int_register_24", "input_int_register_48"]) {
        Err(ClientError::NotFound(name)) => assert_eq!(name, "input_int_register_48"),
        other => panic!("{other:?}"),
    }
    match a.setup_inputs(&["input_int_register_24", "input_int_register_0"]) {
        Err(ClientError::InUse(name)) => assert_eq!(name, "input_int_register_0"),
        other => panic!("{other:?}"),
    }
    // Refusals take no number: the first accepted recipe is 1.
    let held = a.setup_inputs(&["input_int_register_24"]).expect("free register");
    assert_eq!(held.recipe().id(), Some(1));

    // Another connection cannot take a register held by `a`, until `a` is gone.
    let mut b = connect(&server);
    match b.setup_inputs(&["input_double_register_25", "input_int_register_24"]) {
        Err(ClientError::InUse(name)) => assert_eq!(name, "input_int_register_24"),
        other => panic!("{other:?}"),
    }
    let log = server.setup_log();
    let last = log.last().expect("logged");
    assert_eq!(last.kind, SetupKind::Inputs);
    assert_eq!(last.recipe_id, 0);
    assert_eq!(last.slots[1], SetupSlot::InUse);
    a.close();
    wait_until("a's claims released", || server.stats().open == 1);
    assert_eq!(b.setup_inputs(&["input_int_register_24"]).expect("released").recipe().id(), Some(1));
}

#[test]
fn out_of_range_frequencies_are_refused_by_server_and_client() {
    let server = server();
    let mut c = connect(&server);
    for f in [0.0, -1.0, 500.5, f64::NAN] {
        assert!(matches!(c.setup_outputs(f, &["timestamp"]), Err(ClientError::InvalidFrequency(_))), "{f}");
    }
    // The server checks too: a raw v2 client asks for 600 Hz and 0 Hz.
    let mut raw = TcpStream::connect(server.local_addr()).expect("connect");
    raw.set_read_timeout(Some(T)).expect("timeout");
    let mut out = Vec::new();
    let v2 = ProtocolVersion::V2;
    ClientMessage::RequestProtocolVersion(2).encode(v2, &mut out).expect("enc");
    for f in [600.0, 0.0] {
        ClientMessage::SetupOutputs { frequency: Some(f), names: vec!["timestamp".to_owned()] }
            .encode(v2, &mut out)
            .expect("enc");
    }
    ClientMessage::SetupOutputs { frequency: Some(500.0), names: vec!["timestamp".to_owned()] }
        .encode(v2, &mut out)
        .expect("enc");
    raw.write_all(&out).expect("write");
    let replies = read_controller_messages(&mut raw, 6);
    assert_eq!(replies[0], ControllerMessage::ProtocolVersionReply { accepted: true });
    let timestamp = vec![SetupSlot::Type(hrc_rtde::DataType::Double)];
    for i in [1, 3] {
        assert_eq!(replies[i], ControllerMessage::SetupOutputsReply { recipe_id: Some(0), slots: timestamp.clone() });
        let ControllerMessage::Text(t) = &replies[i + 1] else { panic!("{:?}", replies[i + 1]) };
        assert_eq!(t.level, MessageLevel::Error);
        assert!(t.message.contains("frequency"), "{t:?}");
    }
    assert_eq!(replies[5], ControllerMessage::SetupOutputsReply { recipe_id: Some(1), slots: timestamp });
}

/// Reads `n` controller messages (v2) from a raw socket.
fn read_controller_messages(raw: &mut TcpStream, n: usize) -> Vec<ControllerMessage> {
    let mut f = Framer::new(Sender::Controller);
    f.set_protocol_version(ProtocolVersion::V2);
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while got.len() < n {
        let k = raw.read(&mut buf).expect("read");
        assert!(k > 0, "closed after {got:?}");
        f.push(&buf[..k]);
        while let Some(frame) = f.next_frame().expect("frame") {
            got.push(
                ControllerMessage::decode(frame.package_type, frame.payload, ProtocolVersion::V2).expect("decode"),
            );
        }
    }
    got
}

#[test]
fn text_messages_interleave_with_data_both_ways() {
    let server = server();
    let mut c = connect(&server);
    c.setup_outputs(500.0, &["timestamp"]).expect("setup");
    c.start().expect("start");
    server.publish(&sample(0));
    server.publish(&sample(1));
    let msg =
        TextMessage { message: "protective stop".to_owned(), source: "sim".to_owned(), level: MessageLevel::Warning };
    assert_eq!(server.send_text(&msg), 1);
    server.publish(&sample(2));
    assert_eq!(timestamp_of(c.recv(T).expect("0")), 0.0);
    assert_eq!(timestamp_of(c.recv(T).expect("1")), 0.002);
    assert_eq!(c.recv(T).expect("text"), Received::Text(msg));
    assert_eq!(timestamp_of(c.recv(T).expect("2")), 0.004);

    let hello = TextMessage { message: "bridge up".to_owned(), source: "hrc".to_owned(), level: MessageLevel::Info };
    c.send_text(&hello).expect("send text");
    let mut got = Vec::new();
    wait_until("text arrives", || {
        got.extend(server.take_text_messages());
        !got.is_empty()
    });
    assert_eq!(got[0].message, hello);
    assert_eq!(got[0].connection, server.connections()[0].id);
}

#[test]
fn pause_stops_the_stream_and_a_new_recipe_takes_the_next_id() {
    let server = server();
    let mut c = connect(&server);
    let r1 = c.setup_outputs(500.0, &["timestamp"]).expect("setup");
    c.start().expect("start");
    server.publish(&sample(0));
    assert_eq!(timestamp_of(c.recv(T).expect("data")), 0.0);
    // While started the recipe cannot change; an error text message explains.
    assert!(matches!(c.setup_outputs(500.0, &["actual_q"]), Err(ClientError::Rejected { .. })));
    c.pause().expect("pause");
    let Received::Text(t) = c.recv(T).expect("explanation") else { panic!("data") };
    assert!(t.message.contains("pause first"), "{t:?}");
    server.publish(&sample(1));
    assert!(matches!(c.recv(Duration::from_millis(50)), Err(ClientError::Timeout { .. })));
    let r2 = c.setup_outputs(250.0, &["timestamp", "actual_q"]).expect("setup again");
    assert_eq!((r1.recipe().id(), r2.recipe().id()), (Some(1), Some(2)));
    c.start().expect("restart");
    for i in 2..6 {
        server.publish(&sample(i));
    }
    let Received::Data(d) = c.recv(T).expect("data") else { panic!("text") };
    assert_eq!(d.recipe_id, Some(2));
    assert_eq!(d.values[0], Value::Double(sample(2).timestamp));
    assert_eq!(timestamp_of(c.recv(T).expect("every 2nd")), sample(4).timestamp);
}

#[test]
fn a_client_dropped_mid_stream_disturbs_neither_server_nor_others_and_reconnect_works() {
    let server = server();
    let mut a = connect(&server);
    let mut b = connect(&server);
    for c in [&mut a, &mut b] {
        c.setup_outputs(500.0, &OUTPUTS).expect("setup");
        c.start().expect("start");
    }
    for i in 0..50 {
        server.publish(&sample(i));
    }
    assert_eq!(timestamp_of(a.recv(T).expect("a")), 0.0);
    drop(a); // mid-stream, 49 packages unread
    for i in 50..200 {
        server.publish(&sample(i));
        thread::sleep(Duration::from_micros(200));
    }
    for i in 0..200 {
        assert_eq!(timestamp_of(b.recv(T).expect("b")), sample(i).timestamp);
    }
    wait_until("a's connection closed", || server.stats().open == 1);

    let mut c = connect(&server);
    c.setup_outputs(125.0, &OUTPUTS).expect("setup after drop");
    c.start().expect("start after drop");
    for i in 200..208 {
        server.publish(&sample(i));
    }
    assert_eq!(timestamp_of(c.recv(T).expect("c")), sample(200).timestamp);
    assert_eq!(timestamp_of(c.recv(T).expect("c")), sample(204).timestamp);
    let stats = server.stats();
    assert_eq!((stats.accepted, stats.closed, stats.open), (3, 1, 2));
}

#[test]
fn a_client_that_stops_reading_never_blocks_publish() {
    let server = server_with(ServerConfig {
        queue_capacity: 16,
        write_timeout: Duration::from_millis(300),
        ..ServerConfig::default()
    });
    let mut stalled = connect(&server);
    // 7.7 kB packages: 16 000 of them overflow even a 32 MB autotuned receive buffer.
    let names = ["actual_q"; 160];
    let r = stalled.setup_outputs(500.0, &names).expect("setup");
    assert_eq!(r.recipe().package_len(), 7684);
    stalled.start().expect("start");
    let mut healthy = connect(&server);
    healthy.setup_outputs(125.0, &["timestamp"]).expect("setup");
    healthy.start().expect("start");

    let mut worst = Duration::ZERO;
    let n = 16_000u64;
    // The healthy client reads until it has every 4th sample, or the publisher is done
    // and nothing more comes.
    let published = Arc::new(AtomicBool::new(false));
    let done = published.clone();
    let reader = thread::spawn(move || {
        let (mut got, mut waited) = (0, Duration::ZERO);
        let wait = Duration::from_millis(200);
        while got < n / 4 {
            match healthy.recv(wait) {
                Ok(Received::Data(_)) => (got, waited) = (got + 1, Duration::ZERO),
                Ok(Received::Text(_)) => {}
                Err(ClientError::Timeout { .. }) if waited < T => {
                    waited += wait;
                    // Nothing for a second after the last publish: the queue is drained.
                    if done.load(Ordering::Acquire) && waited >= Duration::from_secs(1) {
                        break;
                    }
                }
                Err(e) => panic!("healthy client: {e}"),
            }
        }
        (got, healthy)
    });
    for i in 0..n {
        let t0 = Instant::now();
        server.publish(&sample(i));
        worst = worst.max(t0.elapsed());
        // Bursts of 16 samples: 4 packages for the healthy 125 Hz client (its queue holds
        // 16), 16 for the stalled one, whose socket soon fills.
        if i % 16 == 15 {
            thread::sleep(Duration::from_millis(1));
        }
    }
    published.store(true, Ordering::Release);
    let (got, _healthy) = reader.join().expect("reader");
    let stats = server.stats();
    assert!(stats.data_dropped > 0, "{stats:?}");
    assert!(worst < Duration::from_millis(100), "publish took {worst:?}");
    wait_until("the stalled client is disconnected", || server.stats().open == 1);
    let healthy = &server.connections()[0];
    assert_eq!(healthy.output_names, ["timestamp"], "the healthy one stays");
    // Every 4th sample reached the healthy client or was counted as dropped for it: its
    // writer can be late when this machine's two cores are busy, and its queue holds 16,
    // but the stalled client never costs it more than a tenth.
    assert_eq!(got + healthy.data_dropped, n / 4, "every 4th sample, delivered or counted ({got} delivered)");
    assert!(got * 10 >= n / 4 * 9, "the healthy client got {got} of {}", n / 4);
    drop(stalled);
}

#[test]
fn malformed_bytes_are_counted_or_close_only_that_connection() {
    let server = server();
    let mut good = connect(&server);
    good.setup_outputs(500.0, &["timestamp"]).expect("setup");
    good.start().expect("start");

    let mut raw = TcpStream::connect(server.local_addr()).expect("connect");
    // An unknown package type, then a wrong-sized start request: counted, connection lives.
    raw.write_all(&[0, 5, b'x', 0, 0, 0, 4, b'S', 0]).expect("write");
    let mut out = Vec::new();
    ClientMessage::GetUrControlVersion.encode(ProtocolVersion::V1, &mut out).expect("enc");
    raw.write_all(&out).expect("write");
    raw.set_read_timeout(Some(T)).expect("timeout");
    let replies = read_controller_messages(&mut raw, 1);
    assert!(matches!(replies[0], ControllerMessage::UrControlVersion(_)));
    let info = server.connections().into_iter().find(|c| c.output_names.is_empty()).expect("raw conn");
    assert_eq!(info.decode_errors.get(CodecErrorKind::UnknownType), 1);
    assert_eq!(info.decode_errors.get(CodecErrorKind::SizeMismatch), 1);

    // A size field below 3 loses the stream: only that connection closes.
    raw.write_all(&[0, 1, 0xff]).expect("write");
    let mut buf = [0u8; 16];
    assert_eq!(raw.read(&mut buf).unwrap_or(0), 0, "server closed the connection");
    wait_until("raw connection closed", || server.stats().open == 1);
    server.publish(&sample(0));
    assert_eq!(timestamp_of(good.recv(T).expect("good")), 0.0);
}

#[test]
fn shutdown_closes_clients_promptly() {
    let server = server();
    let mut c = connect(&server);
    c.setup_outputs(500.0, &["timestamp"]).expect("setup");
    c.start().expect("start");
    let t0 = Instant::now();
    server.shutdown();
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    match c.recv(T) {
        Err(ClientError::Closed | ClientError::Io(_)) => {}
        other => panic!("{other:?}"),
    }
    assert!(RtdeClient::connect(c.peer_addr().expect("addr"), Duration::from_millis(300)).is_err());
}

#[test]
fn try_recv_catches_up_with_a_backlog_without_waiting() {
    let server = server();
    let mut client = connect(&server);
    client.setup_outputs(500.0, &OUTPUTS).expect("setup");
    client.start().expect("start");
    // Nothing has arrived yet: no wait, no package.
    let t0 = Instant::now();
    assert!(client.try_recv().expect("try").is_none());
    assert!(t0.elapsed() < T, "try_recv returned without waiting for data");
    for i in 0..50 {
        server.publish(&sample(i));
    }
    // The first package, then everything already there, the newest last.
    let mut stamps = vec![timestamp_of(client.recv(T).expect("first"))];
    wait_until("the backlog arrived", || {
        while let Some(r) = client.try_recv().expect("try") {
            stamps.push(timestamp_of(r));
        }
        stamps.len() == 50
    });
    assert_eq!(stamps.first(), Some(&0.0));
    assert_eq!(stamps.last(), Some(&(49.0 * 0.002)));
    assert!(client.try_recv().expect("try").is_none(), "nothing left");
    drop(server);
    // A closed connection is an error, not "nothing yet".
    wait_until("the close is seen", || matches!(client.try_recv(), Err(ClientError::Closed)));
}
