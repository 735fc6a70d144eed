//! Voice endpoint latency on loopback under load, measured by wrk (an independent load
//! generator from the Debian archive) against the whole cell in this process: plant
//! and controller at 500 Hz, twin, decision node, endpoint with request verification on
//! (requests signed by a local signer the endpoint trusts, timestamps fresh per run).
//!
//! Two intents: StatusIntent (answered by the decision layer, no prediction) and
//! ContinueIntent on a scene where the next step is blocked beyond any relaxation, so
//! every request runs a full prediction in the twin (nominal and relaxed rollouts and
//! candidates) and the robot stays idle for the next one.
//!
//! `cargo bench -p hrc-benchmarks --bench endpoint` (needs `wrk`); prints one line per
//! run: connections, achieved rate, median and p99 latency.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_cell::cell::{CellOptions, start_cell};
use hrc_cell::job::JobScenario;
use hrc_cell::operator::Voice;
use hrc_comms::signer::LocalSigner;
use hrc_comms::{EndpointConfig, alexa};
use hrc_decision::Mode;
use hrc_node::Shutdown;

/// The TurtleBot stands on the place location: no clearance the operator may agree to
/// makes it reachable.
const BLOCKED: &str = r#"
name = "blocked beyond relaxation"
mode = "bidirectional"
[prediction]
horizon_s = 5.0
max_alternatives = 4
[[tasks]]
name = "part 1"
pick_m = [-0.55, 0.22, 0.10]
place_site = "place_1"
[[bodies]]
name = "turtlebot"
position_m = [-0.55, 0.22, 0.096]
[[bodies]]
name = "operator_hand"
position_m = [-1.35, 0.9, 0.30]
"#;

fn lua(dir: &Path, name: &str, intent: &str, signer: &LocalSigner) -> PathBuf {
    let now = hrc_bus::now_utime() / 1_000_000;
    let body =
        alexa::request_envelope(signer.skill_id(), "s", "r", &alexa::iso8601(now), Some((intent, &[]))).to_string();
    let headers = signer.headers(body.as_bytes()).expect("sign");
    std::fs::write(dir.join(format!("{name}.json")), &body).expect("body");
    let script = format!(
        "wrk.method = \"POST\"\nlocal f = io.open(\"{}\")\nwrk.body = f:read(\"*a\")\nf:close()\n\
         wrk.headers[\"Content-Type\"] = \"application/json\"\n\
         wrk.headers[\"{}\"] = \"{}\"\nwrk.headers[\"{}\"] = \"{}\"\n",
        dir.join(format!("{name}.json")).display(),
        headers[0].0,
        headers[0].1,
        headers[1].0,
        headers[1].1
    );
    let path = dir.join(format!("{name}.lua"));
    std::fs::write(&path, script).expect("script");
    path
}

/// Runs wrk and returns (requests/s, median ms, p99 ms, non-2xx).
fn wrk(addr: std::net::SocketAddr, script: &Path, connections: u32, seconds: u32) -> (f64, f64, f64, u64) {
    let out = Command::new("wrk")
        .args(["-t", &connections.min(2).to_string(), "-c", &connections.to_string(), "-d", &format!("{seconds}s")])
        .args(["--latency", "-s"])
        .arg(script)
        .arg(format!("http://{addr}/"))
        .output()
        .expect("wrk runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let ms = |label: &str| -> f64 {
        let line = text.lines().find(|l| l.trim_start().starts_with(label)).unwrap_or_default();
        let v = line.split_whitespace().nth(1).unwrap_or("nan");
        let (num, unit) = v.split_at(v.find(|c: char| c.is_alphabetic()).unwrap_or(v.len()));
        let x: f64 = num.parse().unwrap_or(f64::NAN);
        match unit {
            "us" => x / 1e3,
            "ms" => x,
            "s" => x * 1e3,
            _ => f64::NAN,
        }
    };
    let rate = text
        .lines()
        .find(|l| l.starts_with("Requests/sec:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    let non2xx = text
        .lines()
        .find(|l| l.trim_start().starts_with("Non-2xx"))
        .and_then(|l| l.split(':').nth(1))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0);
    (rate, ms("50%"), ms("99%"), non2xx)
}

fn main() {
    if Command::new("wrk").arg("--version").output().is_err() {
        eprintln!("endpoint bench: wrk is not installed (Debian: apt-get install wrk); skipped");
        return;
    }
    let dir = std::env::temp_dir().join(format!("hrc-endpoint-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let signer = Arc::new(LocalSigner::generate(&dir.join("pki"), "amzn1.ask.skill.bench").expect("signer"));
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let shutdown = Shutdown::new();
    let endpoint = EndpointConfig::new(Some(Arc::new(signer.verifier().expect("verifier"))));
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("address");
    let scenario = JobScenario::from_toml(BLOCKED, "bench").expect("scenario");
    let opts = CellOptions::new(scenario, Mode::Bidirectional, endpoint, listener).expect("options");
    // Returns once every node announced that it runs.
    let cell = start_cell(opts, &lcm, &shutdown).expect("cell up");
    // Start the job so that "continue" asks the twin.
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("rt");
    let mut voice = Voice::new(addr, Some(signer.clone()));
    let (_, started, _) = rt.block_on(voice.say(Some(("StartJobIntent", &[])))).expect("start");
    std::thread::sleep(Duration::from_millis(500));
    let (_, first, _) = rt.block_on(voice.say(Some(("ContinueIntent", &[])))).expect("continue");
    println!("endpoint: {started} / first check: {first}");
    println!("intent            connections  requests/s   median ms   p99 ms   non-2xx");
    for (name, intent, runs) in [
        ("status", "StatusIntent", &[(1u32, 10u32), (4, 10), (16, 10)][..]),
        ("continue", "ContinueIntent", &[(1, 15), (4, 15)][..]),
    ] {
        for &(c, secs) in runs {
            let script = lua(&dir, name, intent, &signer);
            let (rate, p50, p99, bad) = wrk(addr, &script, c, secs);
            println!("{intent:<17} {c:>11}  {rate:>10.1}  {p50:>10.2}  {p99:>7.2}   {bad}");
        }
    }
    shutdown.set();
    let report = cell.join().expect("cell ran");
    println!(
        "checks in the twin: {}, endpoint: {} answered, {} refused, {} reply timeouts",
        report.decision.map_or(0, |d| d.stats.checks),
        report.endpoint.answered.load(Ordering::Relaxed),
        report.endpoint.refused.load(Ordering::Relaxed),
        report.endpoint.reply_timeouts.load(Ordering::Relaxed)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
