//! `NatNetClient` ↔ `TestServer` on 127.0.0.1 with ephemeral ports.

use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hrc_natnet::client::{ClientConfig, ClientError, NatNetClient, Transport};
use hrc_natnet::server::{ServerConfig, ServerTransport, TestServer};
use hrc_natnet::*;

use crate::common::{sample_frame, sample_models};

const LOCALHOST: Ipv4Addr = Ipv4Addr::LOCALHOST;

enum Command {
    Frame(Box<FrameOfData>),
    Raw(Vec<u8>),
    SetModels(ModelDefinitions),
    Stop,
}

/// A server thread that answers requests and sends what the test tells it to.
struct ServerThread {
    addr: SocketAddr,
    commands: mpsc::Sender<Command>,
    handle: JoinHandle<TestServer>,
}

impl ServerThread {
    fn start(config: ServerConfig) -> ServerThread {
        let mut server = TestServer::bind(config).expect("bind the test server");
        let addr = server.command_addr().expect("server address");
        let (commands, rx) = mpsc::channel();
        let handle = std::thread::spawn(move || {
            loop {
                while let Ok(cmd) = rx.try_recv() {
                    match cmd {
                        Command::Frame(f) => {
                            server.send_frame(&f).expect("send a frame");
                        }
                        Command::Raw(bytes) => {
                            server.send_raw(&bytes).expect("send raw bytes");
                        }
                        Command::SetModels(m) => server.set_models(m),
                        Command::Stop => return server,
                    }
                }
                server.poll(Duration::from_millis(2)).expect("serve");
            }
        });
        ServerThread { addr, commands, handle }
    }

    fn send(&self, cmd: Command) {
        self.commands.send(cmd).expect("server thread alive");
    }

    fn stop(self) -> TestServer {
        self.send(Command::Stop);
        self.handle.join().expect("server thread")
    }
}

fn client_config(server: SocketAddr) -> ClientConfig {
    let mut c = ClientConfig::new(LOCALHOST, LOCALHOST);
    c.command_port = server.port();
    c.connect_timeout = Duration::from_secs(5);
    c.keepalive_interval = Duration::from_millis(100);
    c.model_request_interval = Duration::from_millis(50);
    c
}

fn recv(client: &mut NatNetClient) -> FrameOfData {
    client.recv_frame(Duration::from_secs(5)).expect("receive").expect("a frame within 5 s")
}

fn unicast_session(version: Version) {
    let mut config = ServerConfig::new(SocketAddrV4::new(LOCALHOST, 0), version);
    config.models = sample_models(version, 3);
    let server = ServerThread::start(config);

    let mut client = NatNetClient::connect(client_config(server.addr)).expect("connect");
    assert_eq!(client.version(), version);
    assert!(!client.is_multicast());
    assert_eq!(client.server_info().app_name, "hrc-natnet test server");
    assert_eq!(client.models(), &sample_models(version, 3));
    assert_eq!(client.rigid_body_name(1), Some("body-1"));
    assert_eq!(client.rigid_body_name(3), Some("body-3"));
    assert_eq!(client.rigid_body_name(4), None);

    for n in 1..=5 {
        let sent = sample_frame(version, n, 3);
        server.send(Command::Frame(Box::new(sent.clone())));
        assert_eq!(recv(&mut client), sent);
    }

    // Bad packets in the stream are counted by kind and not delivered.
    let good = encode_frame(&sample_frame(version, 6, 3), version).expect("encode");
    server.send(Command::Raw(good[..good.len() - 3].to_vec())); // datagram short of nDataBytes
    let mut cut = good[..6].to_vec();
    cut[2..4].copy_from_slice(&2u16.to_le_bytes()); // consistent header, frame number cut short
    server.send(Command::Raw(cut));
    server.send(Command::Raw(vec![0x63, 0, 0, 0])); // unknown message id 99
    server.send(Command::Raw(good.clone()));
    assert_eq!(recv(&mut client).frame_number, 6);
    let stats = client.stats().clone();
    assert_eq!(stats.decode_errors(ErrorKind::Truncated), 2, "{stats:?}");
    assert_eq!(stats.decode_errors(ErrorKind::UnknownMessage), 1, "{stats:?}");
    assert_eq!(stats.total_decode_errors(), 3);
    assert_eq!(stats.frames, 6);
    assert_eq!(stats.last_frame_number, Some(6));
    assert!(stats.last_frame_at.is_some());

    // "Models changed": the client asks for MODELDEF again and picks up the new names.
    let mut renamed = sample_models(version, 3);
    for d in &mut renamed.descriptions {
        if let DataDescription::RigidBody(rb) = d {
            rb.name = format!("renamed-{}", rb.id);
        }
    }
    server.send(Command::SetModels(renamed.clone()));
    let mut changed = sample_frame(version, 7, 3);
    changed.params = FrameParams(FrameParams::MODELS_CHANGED);
    server.send(Command::Frame(Box::new(changed)));
    assert!(recv(&mut client).params.models_changed());
    let deadline = Instant::now() + Duration::from_secs(5);
    while client.rigid_body_name(2) != Some("renamed-2") && Instant::now() < deadline {
        let _ = client.recv_frame(Duration::from_millis(20)).expect("receive");
    }
    assert_eq!(client.rigid_body_name(2), Some("renamed-2"), "{:?}", client.stats());
    assert!(client.stats().model_updates >= 2);
    assert_eq!(client.models(), &renamed);

    // Keep-alives flow while the stream is idle.
    let before = client.stats().keepalives_sent;
    let deadline = Instant::now() + Duration::from_secs(10);
    while client.stats().keepalives_sent < before + 2 && Instant::now() < deadline {
        assert_eq!(client.recv_frame(Duration::from_millis(100)).expect("idle"), None);
    }
    assert!(client.stats().keepalives_sent >= before + 2, "{:?}", client.stats());

    let local = client.local_command_addr().expect("local address");
    drop(client); // sends DISCONNECT
    std::thread::sleep(Duration::from_millis(50));
    let server = server.stop();
    assert!(!server.clients().contains(&local), "DISCONNECT removed the client");
    assert_eq!(server.stats().connects, 1);
    assert!(server.stats().keepalives >= 2);
    assert!(server.stats().model_requests >= 2);
}

#[test]
fn unicast_session_natnet_3_0() {
    unicast_session(Version::V3_0);
}

#[test]
fn unicast_session_natnet_4_1() {
    unicast_session(Version::V4_1);
}

#[test]
fn forced_unicast_with_a_4x_connect() {
    let version = Version::new(4, 2);
    let mut config = ServerConfig::new(SocketAddrV4::new(LOCALHOST, 0), version);
    config.models = sample_models(version, 1);
    let server = ServerThread::start(config);
    let mut cc = client_config(server.addr);
    cc.transport = Transport::Unicast;
    cc.bitstream_version = Some(Version::default());
    let mut client = NatNetClient::connect(cc).expect("connect");
    assert_eq!(client.rigid_body_name(1), Some("body-1"));
    let sent = sample_frame(version, 1, 1);
    server.send(Command::Frame(Box::new(sent.clone())));
    assert_eq!(recv(&mut client), sent);
    drop(client);
    server.stop();
}

fn free_udp_port() -> u16 {
    UdpSocket::bind((LOCALHOST, 0)).and_then(|s| s.local_addr()).expect("ephemeral port").port()
}

/// Multicast on the loopback interface; two clients share the data port (`SO_REUSEADDR`).
#[test]
fn multicast_session_two_clients_share_the_data_port() {
    let version = Version::V4_1;
    let group = Ipv4Addr::new(239, 255, 42, 99);
    let data_port = free_udp_port();
    let mut config = ServerConfig::new(SocketAddrV4::new(LOCALHOST, 0), version);
    config.transport = ServerTransport::Multicast { group, data_port };
    config.models = sample_models(version, 2);
    let server = ServerThread::start(config);

    let mut first = NatNetClient::connect(client_config(server.addr)).expect("connect the first client");
    let mut second = NatNetClient::connect(client_config(server.addr)).expect("connect the second client");
    for c in [&first, &second] {
        assert!(c.is_multicast());
        assert_eq!(c.server_info().data_port, data_port);
        assert_eq!(c.rigid_body_name(2), Some("body-2"));
    }
    for n in 1..=3 {
        let sent = sample_frame(version, n, 2);
        server.send(Command::Frame(Box::new(sent.clone())));
        assert_eq!(recv(&mut first), sent);
        assert_eq!(recv(&mut second), sent);
    }
    // A bad multicast datagram is counted, not delivered.
    server.send(Command::Raw(vec![7, 0, 4, 0, 1, 2, 3, 4]));
    let sent = sample_frame(version, 4, 2);
    server.send(Command::Frame(Box::new(sent.clone())));
    assert_eq!(recv(&mut first), sent);
    assert_eq!(first.stats().decode_errors(ErrorKind::Truncated), 1);
    assert_eq!(first.stats().keepalives_sent, 0, "no keep-alives in multicast mode");
    drop((first, second));
    server.stop();
}

#[test]
fn connect_times_out_without_a_server() {
    let silent = UdpSocket::bind((LOCALHOST, 0)).expect("bind");
    let mut cc = client_config(silent.local_addr().expect("address"));
    cc.connect_timeout = Duration::from_millis(300);
    cc.retry_interval = Duration::from_millis(100);
    let start = Instant::now();
    let e = NatNetClient::connect(cc).expect_err("no server");
    assert!(matches!(e, ClientError::Timeout { waiting_for: "SERVERINFO", .. }), "{e}");
    // The timeout bounds the wait (generously: a loaded machine may be slow).
    assert!(start.elapsed() < Duration::from_secs(20));
    // CONNECT was sent (and re-sent).
    silent.set_read_timeout(Some(Duration::from_millis(100))).expect("timeout");
    let mut buf = [0u8; 512];
    let (len, _) = silent.recv_from(&mut buf).expect("a CONNECT");
    assert!(matches!(decode(&buf[..len], Version::V3_0), Ok(Message::Connect(_))));
}

#[test]
fn the_server_answers_requests_and_echoes() {
    let server = TestServer::bind(ServerConfig::new(SocketAddrV4::new(LOCALHOST, 0), Version::V3_0)).expect("bind");
    let addr = server.command_addr().expect("address");
    let handle = std::thread::spawn(move || {
        let mut server = server;
        for _ in 0..3 {
            while server.poll(Duration::from_secs(5)).expect("poll").is_none() {}
        }
    });
    let socket = UdpSocket::bind((LOCALHOST, 0)).expect("bind");
    socket.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
    let mut buf = [0u8; 1024];
    let mut ask = |packet: &[u8]| {
        socket.send_to(packet, addr).expect("send");
        let (len, _) = socket.recv_from(&mut buf).expect("reply");
        decode(&buf[..len], Version::V3_0).expect("decode the reply")
    };
    let Message::Response(rate) = ask(&encode_request("FrameRate").expect("encode")) else { panic!("no RESPONSE") };
    assert_eq!(response_value(&rate).map(|v| v.1), Some(120.0));
    assert_eq!(ask(&encode_request("TimelinePlay").expect("encode")), Message::UnrecognizedRequest(vec![]));
    let echo = encode(&Message::EchoRequest { client_timestamp: 42 }, Version::V3_0).expect("encode");
    assert!(matches!(ask(&echo), Message::EchoResponse { client_timestamp: 42, .. }));
    handle.join().expect("server thread");
}
