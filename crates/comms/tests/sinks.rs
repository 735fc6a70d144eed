//! Speech sinks against real peers: espeak-ng writing WAV files, and a local HTTP server
//! that implements Home Assistant's documented `POST /api/services/notify/<service>`.

use std::convert::Infallible;
use std::sync::{Arc, Mutex};

use hrc_comms::sinks::{EspeakSink, HomeAssistantSink, SpeechSink, is_robot_initiated};
use hrc_msgs::hrc;
use http_body_util::{BodyExt, Full};
use hyper::body::Bytes;
use hyper_util::rt::TokioIo;

fn utterance(id: i64, text: &str) -> hrc::RobotUtterance {
    hrc::RobotUtterance {
        utterance_id: id,
        kind: hrc::RobotUtterance::KIND_PROPOSAL,
        text: text.into(),
        expects_answer: true,
        proposal_id: 7,
        ..Default::default()
    }
}

#[test]
fn only_robot_initiated_speech_goes_to_the_sinks() {
    let mut u = utterance(1, "Shall I?");
    assert!(is_robot_initiated(&u));
    u.reply_to = 5;
    assert!(!is_robot_initiated(&u), "a reply is spoken by the channel that asked");
    u.reply_to = 0;
    u.kind = hrc::RobotUtterance::KIND_REPLY;
    assert!(!is_robot_initiated(&u));
}

#[test]
fn espeak_writes_one_wav_file_per_utterance() {
    let dir = std::env::temp_dir().join(format!("hrc-espeak-{}", std::process::id()));
    let mut sink = EspeakSink::new("espeak-ng".into(), Some(dir.clone()))
        .expect("espeak-ng is installed (the CI script installs it)");
    let text = "I can do it if I keep 8 centimetres from the turtlebot and move at 40 percent speed. Shall I?";
    sink.speak(&utterance(41, text)).expect("spoken");
    let wav = std::fs::read(dir.join("utterance-41.wav")).expect("the file");
    assert_eq!(&wav[0..4], b"RIFF");
    assert_eq!(&wav[8..12], b"WAVE");
    // 16-bit mono: the sentence takes seconds to say, so well over 1 s of samples.
    let rate = u32::from_le_bytes([wav[24], wav[25], wav[26], wav[27]]) as usize;
    assert!(rate >= 8000, "sample rate {rate}");
    assert!(wav.len() > 2 * rate, "{} bytes at {rate} Hz", wav.len());
    assert_eq!(sink.count(), 1);
    // Quotes and shell characters are text, not commands.
    sink.speak(&utterance(42, "\"; rm -rf / ; echo `x` $(y)")).expect("spoken literally");
    assert!(dir.join("utterance-42.wav").exists());
    let _ = std::fs::remove_dir_all(&dir);
    assert!(EspeakSink::new("/nonexistent/espeak-ng".into(), None).is_err());
}

type Seen = Arc<Mutex<Vec<(String, String, serde_json::Value)>>>;

/// The documented endpoint: bearer token required, JSON body, 200 with the changed
/// states (an empty list for notify).
async fn home_assistant(seen: Seen, token: &'static str) -> std::net::SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move {
        loop {
            let Ok((stream, _)) = listener.accept().await else { return };
            let seen = seen.clone();
            tokio::spawn(async move {
                let service = hyper::service::service_fn(move |req: hyper::Request<hyper::body::Incoming>| {
                    let seen = seen.clone();
                    async move {
                        let path = req.uri().path().to_owned();
                        let auth = req
                            .headers()
                            .get("authorization")
                            .and_then(|v| v.to_str().ok())
                            .unwrap_or_default()
                            .to_owned();
                        let body = req.into_body().collect().await.map(|b| b.to_bytes()).unwrap_or_default();
                        let (status, reply) = if auth != format!("Bearer {token}") {
                            (401, "401: Unauthorized".to_owned())
                        } else if !path.starts_with("/api/services/notify/") {
                            (404, "404: Not Found".to_owned())
                        } else {
                            match serde_json::from_slice::<serde_json::Value>(&body) {
                                Ok(v) => {
                                    seen.lock().expect("lock").push((path, auth, v));
                                    (200, "[]".to_owned())
                                }
                                Err(_) => (400, "400: Bad Request".to_owned()),
                            }
                        };
                        let mut r = hyper::Response::new(Full::new(Bytes::from(reply)));
                        *r.status_mut() = hyper::StatusCode::from_u16(status).expect("status");
                        Ok::<_, Infallible>(r)
                    }
                });
                let _ =
                    hyper::server::conn::http1::Builder::new().serve_connection(TokioIo::new(stream), service).await;
            });
        }
    });
    addr
}

#[test]
fn home_assistant_notify_is_called_as_documented() {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().expect("rt");
    let seen: Seen = Arc::default();
    let addr = rt.block_on(home_assistant(seen.clone(), "secret-token"));
    let url = format!("http://{addr}");
    let mut sink = HomeAssistantSink::with_token(
        &url,
        "alexa_media",
        vec!["media_player.echo_lab".into()],
        "announce",
        "secret-token".into(),
    )
    .expect("sink");
    sink.speak(&utterance(1, "I had to stop. Shall I keep 8 centimetres from the turtlebot?")).expect("200");
    let calls = seen.lock().expect("lock").clone();
    assert_eq!(calls.len(), 1);
    let (path, auth, body) = &calls[0];
    assert_eq!(path, "/api/services/notify/alexa_media");
    assert_eq!(auth, "Bearer secret-token");
    assert_eq!(body["message"], "I had to stop. Shall I keep 8 centimetres from the turtlebot?");
    assert_eq!(body["target"], serde_json::json!(["media_player.echo_lab"]));
    assert_eq!(body["data"]["type"], "announce");

    let mut wrong = HomeAssistantSink::with_token(&url, "alexa_media", vec![], "tts", "other".into()).expect("sink");
    let e = wrong.speak(&utterance(2, "hello")).expect_err("401");
    assert!(e.to_string().contains("401"), "{e}");
    assert!(matches!(&e, hrc_comms::sinks::SinkError::Status { status: 401, .. }), "{e:?}");
    assert!(HomeAssistantSink::with_token("https://ha:8123", "x", vec![], "tts", "t".into()).is_err());
    assert!(HomeAssistantSink::with_token(&url, "bad/service", vec![], "tts", "t".into()).is_err());
    drop(rt);
}

#[test]
fn a_sink_that_cannot_reach_its_peer_keeps_the_cause_as_its_source() {
    use hrc_comms::sinks::SinkError;
    use std::error::Error;
    // Home Assistant on a port nobody listens on: the client's error, and the OS error below it.
    // The port stays bound, not listening, for the whole test: a port freed at once can be taken
    // by another test's server before the sink connects (CI saw a reset instead of a refusal).
    let reserved = tokio::net::TcpSocket::new_v4().expect("socket");
    reserved.bind("127.0.0.1:0".parse().expect("addr")).expect("bind");
    let addr = reserved.local_addr().expect("addr");
    let mut sink = HomeAssistantSink::with_token(&format!("http://{addr}"), "alexa_media", vec![], "tts", "t".into())
        .expect("sink");
    let e = sink.speak(&utterance(3, "hello")).expect_err("refused");
    assert!(matches!(&e, SinkError::Http(_)), "{e:?}");
    let client = e.source().expect("the client's error is the source");
    let os = client.source().and_then(|os| os.downcast_ref::<std::io::Error>()).expect("the OS error below it");
    assert_eq!(os.kind(), std::io::ErrorKind::ConnectionRefused, "{client:?}");
    drop(reserved);
    // A WAV directory below a file.
    let file = std::env::temp_dir().join(format!("hrc-sink-file-{}", std::process::id()));
    std::fs::write(&file, b"").expect("file");
    match EspeakSink::new("espeak-ng".into(), Some(file.join("wav"))) {
        Err(e @ SinkError::WavDir { .. }) => assert!(e.source().is_some(), "{e:?}"),
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_file(&file);
    let e = HomeAssistantSink::with_token("https://ha:8123", "x", vec![], "tts", "t".into()).expect_err("https");
    assert!(matches!(&e, SinkError::NotHttp { url } if url == "https://ha:8123"), "{e:?}");
}
