//! Interop with an independent client: PyPI `natnet` (TimSchneider42/python-natnet-client),
//! driven by tests/py/natnet_interop.py, receives frames from `TestServer` (unicast, non-default
//! command port) and prints what it decoded as JSON.
//!
//! `natnet` 0.3.0 reads 4.1 byte counts and assets but not the 4.1 precision timestamps (so its
//! suffix params are misread on 4.1); everything before the suffix, and the timestamp, is compared.

use std::net::{Ipv4Addr, SocketAddrV4};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hrc_natnet::server::{ServerConfig, TestServer};
use hrc_natnet::*;

use crate::common::{JsonExt, sample_frame, sample_models};
use serde_json::Value as Json;

/// The PyPI package and version the interop test was written against.
const PIP_PACKAGE: &str = "natnet==0.3.0";
const FRAMES: usize = 5;
const RIGID_BODIES: usize = 3;

fn python() -> String {
    std::env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".to_owned())
}

fn assert_f32(json: &Json, expected: f32, what: &str) {
    assert_eq!(json.f64(), f64::from(expected), "{what}");
}

fn assert_vec(json: &Json, expected: &[f32], what: &str) {
    let values = json.array();
    assert_eq!(values.len(), expected.len(), "{what}");
    for (v, e) in values.iter().zip(expected) {
        assert_f32(v, *e, what);
    }
}

fn assert_rigid_body(json: &Json, rb: &RigidBody, what: &str) {
    // PyPI natnet reads the id as uint32.
    assert_eq!(json["id"].i64(), i64::from(rb.id as u32), "{what} id");
    assert_vec(&json["pos"], &rb.position, what);
    assert_vec(&json["rot"], &rb.orientation, what);
    assert_f32(&json["error"], rb.mean_error, what);
    assert_eq!(json["valid"].bool(), rb.tracking_valid(), "{what} valid");
}

fn run_against_python(version: Version) {
    let mut config = ServerConfig::new(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0), version);
    config.models = sample_models(version, RIGID_BODIES);
    let mut server = TestServer::bind(config).expect("bind the test server");
    let port = server.command_addr().expect("address").port();
    assert_ne!(port, DEFAULT_COMMAND_PORT);

    let stop = Arc::new(AtomicBool::new(false));
    let stop_server = Arc::clone(&stop);
    let serving = std::thread::spawn(move || {
        server
            .serve(Duration::from_millis(10), &stop_server, |i| {
                (i < 200).then(|| sample_frame(version, 1000 + i as i32, RIGID_BODIES))
            })
            .expect("serve");
        server
    });

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/natnet_interop.py");
    let output = Command::new(python())
        .args([script, "--command-port", &port.to_string(), "--frames", &FRAMES.to_string(), "--timeout", "10"])
        .output()
        .unwrap_or_else(|e| panic!("run {} (set HRC_PYTHON): {e}", python()));
    stop.store(true, Ordering::Relaxed);
    let server = serving.join().expect("server thread");

    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if output.status.code() == Some(3) {
        panic!("the Python package `natnet` is not importable: run `pip install {PIP_PACKAGE}` ({stderr})");
    }
    assert!(output.status.success(), "interop script failed ({}):\n{stdout}\n{stderr}", output.status);
    let line = stdout.lines().find_map(|l| l.strip_prefix("RESULT ")).expect("a RESULT line");
    let result = serde_json::from_str::<Json>(line).expect("JSON from the script");

    assert_eq!(result["natnet_package_version"].str(), &PIP_PACKAGE["natnet==".len()..]);
    let info = &result["server"];
    assert_eq!(info["app_name"].str(), "hrc-natnet test server");
    let v: Vec<i64> = info["natnet_version"].array().iter().map(JsonExt::i64).collect();
    assert_eq!(v, [i64::from(version.major), i64::from(version.minor), 0, 0]);

    // Model definitions.
    let models = &result["models"];
    let rbs = models["rigid_bodies"].array();
    assert_eq!(rbs.len(), RIGID_BODIES);
    for (json, expected) in rbs.iter().zip(sample_models(version, RIGID_BODIES).rigid_bodies()) {
        assert_eq!(json["name"].str(), expected.name);
        assert_eq!(json["id"].i64(), i64::from(expected.id));
        assert_eq!(json["parent_id"].i64(), i64::from(expected.parent_id as u32));
        let names: Vec<Option<String>> = json["marker_names"]
            .array()
            .iter()
            .map(|n| if *n == Json::Null { None } else { Some(n.str().to_owned()) })
            .collect();
        let expected_names: Vec<Option<String>> = expected.markers.iter().map(|m| m.name.clone()).collect();
        assert_eq!(names, expected_names);
    }
    assert_eq!(models["marker_sets"].array()[0]["name"].str(), "tool");

    // Frames: each must be the frame the server sent under that number.
    let frames = result["frames"].array();
    assert_eq!(frames.len(), FRAMES);
    for json in frames {
        let n = json["frame_number"].i64();
        assert!((1000..1200).contains(&n), "frame number {n}");
        let sent = sample_frame(version, n as i32, RIGID_BODIES);
        let what = format!("NatNet {version} frame {n}");
        let rbs = json["rigid_bodies"].array();
        assert_eq!(rbs.len(), sent.rigid_bodies.len(), "{what}");
        for (j, rb) in rbs.iter().zip(&sent.rigid_bodies) {
            assert_rigid_body(j, rb, &what);
        }
        assert!(rbs.iter().any(|j| !j["valid"].bool()), "{what}: the untracked body is seen as untracked");
        let skeletons = json["skeletons"].array();
        assert_eq!(skeletons.len(), sent.skeletons.len());
        assert_eq!(skeletons[0]["id"].i64(), i64::from(sent.skeletons[0].id));
        assert_rigid_body(&skeletons[0]["bones"].array()[0], &sent.skeletons[0].bones[0], &what);
        let assets: Vec<i64> = json["assets"].array().iter().map(|a| a["id"].i64()).collect();
        let sent_assets: Vec<i64> = sent.assets.iter().map(|a| i64::from(a.id)).collect();
        assert_eq!(assets, sent_assets, "{what} assets");
        let markers = json["labeled_markers"].array();
        assert_eq!(markers.len(), sent.labeled_markers.len(), "{what}");
        for (j, m) in markers.iter().zip(&sent.labeled_markers) {
            assert_eq!(j["id"].i64(), i64::from(m.id as u32), "{what}");
            assert_vec(&j["pos"], &m.position, &what);
            assert_f32(&j["size"], m.size, &what);
            assert_eq!(j["params"].i64(), i64::from(m.params), "{what}");
            assert_f32(&j["residual"], m.residual, &what);
        }
        assert_eq!(json["timestamp"].f64(), sent.timestamp, "{what} timestamp");
        assert_eq!(json["timecode"].i64(), i64::from(sent.timecode), "{what} timecode");
    }
    assert!(server.stats().keepalives > 0, "the Python client sent keep-alives");
    assert!(server.stats().model_requests >= 1);
}

#[test]
fn pypi_natnet_client_receives_natnet_3_0_frames() {
    run_against_python(Version::V3_0);
}

#[test]
fn pypi_natnet_client_receives_natnet_4_1_frames() {
    run_against_python(Version::V4_1);
}
