//! What the libraries report reaches standard error through the binary's subscriber:
//! with time, level and source when stderr is not a terminal (as here), fewer lines with
//! `-q`, none of a level `RUST_LOG` turns off, and a bad `RUST_LOG` is an error.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::time::Duration;

/// Runs `hrc voice` without verification, sends it one request that is not JSON (the
/// endpoint warns that verification is off), stops it, and returns its standard error.
fn voice_stderr(extra: &[&str], rust_log: Option<&str>) -> String {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_hrc"));
    cmd.args(extra)
        .args(["--lcm-url", "memq://", "voice", "--voice-listen", "127.0.0.1:0", "--insecure-skip-verification"])
        .env_remove("HRC_KEY_FILE")
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if let Some(v) = rust_log {
        cmd.env("RUST_LOG", v);
    }
    let mut child = cmd.spawn().expect("hrc runs");
    let mut err = BufReader::new(child.stderr.take().expect("stderr"));
    let mut seen = String::new();
    let port = loop {
        let mut line = String::new();
        if err.read_line(&mut line).expect("read") == 0 {
            panic!("hrc voice ended before it listened: {seen}");
        }
        seen.push_str(&line);
        if let Some(rest) = line.split("endpoint http://127.0.0.1:").nth(1) {
            break rest.split('/').next().and_then(|p| p.parse::<u16>().ok()).expect("a port");
        }
    };
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    s.write_all(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\nConnection: close\r\n\r\nx").expect("send");
    s.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
    let mut reply = Vec::new();
    let _ = s.read_to_end(&mut reply);
    assert!(reply.starts_with(b"HTTP/1.1 400"), "{}", String::from_utf8_lossy(&reply));
    std::thread::sleep(Duration::from_millis(200));
    child.kill().expect("kill");
    child.wait().expect("wait");
    let mut rest = String::new();
    let _ = err.read_to_string(&mut rest);
    seen + &rest
}

#[test]
fn library_reports_carry_time_level_and_source_and_obey_quiet_and_rust_log() {
    let warning = "voice: request verification is off";
    let err = voice_stderr(&[], None);
    let line = err.lines().find(|l| l.contains(warning)).unwrap_or_else(|| panic!("no warning in:\n{err}"));
    // 2026-12-20T04:50:00.123456Z  WARN hrc_comms::endpoint: voice: …
    let stamp = line.split_whitespace().next().expect("a first word");
    assert!(stamp.len() >= 20 && stamp.ends_with('Z') && stamp.as_bytes()[10] == b'T', "no UTC time: {line}");
    assert!(line.contains(" WARN ") && line.contains("hrc_comms::endpoint:"), "{line}");
    // The binary's own lines are not log records.
    assert!(err.lines().any(|l| l.starts_with("voice: job ")), "{err}");

    let err = voice_stderr(&["-qq"], None);
    assert!(!err.contains(warning), "-qq shows only errors:\n{err}");
    assert!(err.lines().any(|l| l.starts_with("voice: job ")), "{err}");
    let err = voice_stderr(&[], Some("hrc_comms=off"));
    assert!(!err.contains(warning), "RUST_LOG=hrc_comms=off:\n{err}");
    let err = voice_stderr(&["-qq"], Some("hrc_comms=warn"));
    assert!(err.contains(warning), "RUST_LOG decides over -q:\n{err}");

    let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["--lcm-url", "memq://", "status", "--seconds", "0.1"])
        .env("RUST_LOG", "hrc_comms=[")
        .output()
        .expect("hrc runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("RUST_LOG=\"hrc_comms=[\" is not a log filter"), "{err}");
}
