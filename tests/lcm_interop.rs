//! Interop with the official LCM 1.5.3 (from its PyPI wheel): fingerprints and bytes
//! against the Python code its lcm-gen generates, publish/subscribe both ways over
//! udpm on loopback, logs written by lcm-logger and replayed by lcm-logplayer, and
//! lcm-spy's type database.
//!
//! The Python peer runs with `HRC_PYTHON` (default `python3`, which must be CPython 3.11
//! for the wheel's compiled module).

mod util;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_msgs::codec::FillRng;
use hrc_msgs::{Message, ToJson, channels, conformance, hrc};
use util::{LcmPaths, python_peer};

/// A type's fingerprint, its random instance of a seed encoded, its re-encoding of
/// given bytes, and (for the JSON check) the JSON of those bytes and its JSON Schema.
type Codec = (u64, fn(u64) -> Vec<u8>, fn(&[u8]) -> Vec<u8>, fn(&[u8]) -> String, &'static str);

macro_rules! table {
    ($($path:path),* $(,)?) => {{
        let mut t: BTreeMap<&'static str, Codec> = BTreeMap::new();
        $(
            t.insert(<$path as Message>::TYPE_NAME, (
                <$path as Message>::FINGERPRINT,
                |seed| <$path>::fill_random(&mut FillRng::new(seed)).encode().expect("fill is consistent"),
                |bytes| <$path as Message>::decode(bytes)
                    .unwrap_or_else(|e| panic!("{} does not decode Python's bytes: {e}", <$path as Message>::TYPE_NAME))
                    .encode().expect("decoded values re-encode"),
                |bytes| <$path as Message>::decode(bytes).expect("our own bytes decode").to_json(),
                <$path as ToJson>::JSON_SCHEMA,
            ));
        )*
        t
    }};
}

fn all_types() -> BTreeMap<&'static str, Codec> {
    table!(
        hrc::Ur10eState,
        hrc::JointVelocityCommand,
        hrc::RigidBody,
        hrc::MocapFrame,
        hrc::LimitSetting,
        hrc::ActiveTask,
        hrc::ConstraintStatus,
        hrc::ControlStatus,
        hrc::PredictionRequest,
        hrc::Alternative,
        hrc::PredictionPhase,
        hrc::PredictionWork,
        hrc::PredictionResult,
        hrc::Slot,
        hrc::OperatorRequest,
        hrc::RobotUtterance,
        hrc::DecisionState,
        hrc::BridgeStatus,
        hrc::Auth,
        hrc::NodeStream,
        hrc::NodeCounter,
        hrc::NodeStatus,
        conformance::feas::Sample,
        conformance::feas::Inner,
        conformance::conf::Cell,
        conformance::conf::Shapes,
        conformance::conf::Tree,
    )
}

const PACKAGES: [&str; 3] = ["hrc", "feas", "conf"];

#[test]
fn every_fingerprint_equals_lcm_gen_python() {
    let paths = LcmPaths::get();
    let out = python_peer(paths, &["fingerprints", "hrc", "feas", "conf"], None);
    let types = all_types();
    let mut seen = 0;
    for line in out.lines() {
        let (name, fp) = line.split_once(' ').expect("name fingerprint");
        let fp = u64::from_str_radix(fp.trim_start_matches("0x"), 16).expect("hex");
        let (rust_fp, ..) = types.get(name).unwrap_or_else(|| panic!("Python has a type Rust lacks: {name}"));
        assert_eq!(*rust_fp, fp, "{name}: Rust {rust_fp:#018x}, lcm-gen {fp:#018x}");
        seen += 1;
    }
    assert_eq!(seen, types.len(), "every Rust type has a Python twin");
    // And the generated table the bus tools use agrees.
    for (name, fp) in hrc::ALL_TYPES {
        assert_eq!(types[name].0, *fp);
    }
}

#[test]
fn rust_encodings_equal_the_python_encoder_and_back() {
    let paths = LcmPaths::get();
    let types = all_types();
    // Rust -> Python: Python decodes Rust's bytes and re-encodes them with its encoder.
    let mut input = String::new();
    for (name, (_, fill, ..)) in &types {
        for seed in 0..25u64 {
            input.push_str(&format!("{name} {}\n", util::hex(&fill(seed * 7919 + name.len() as u64))));
        }
    }
    let out = python_peer(paths, &["reencode"], Some(&input));
    let mut n = 0;
    for (sent, back) in input.lines().zip(out.lines()) {
        assert_eq!(sent, back, "Python's encoder disagrees with Rust's bytes");
        n += 1;
    }
    assert_eq!(n, types.len() * 25);

    // Python -> Rust: instances built by Python's own generated classes.
    let generated = python_peer(paths, &["generate", "25", "20261214", "hrc", "feas", "conf"], None);
    let mut per_type = BTreeMap::new();
    for line in generated.lines() {
        let (name, h) = line.split_once(' ').expect("name hex");
        let bytes = util::unhex(h);
        let (_, _, reencode, ..) = types.get(name).unwrap_or_else(|| panic!("unknown type {name}"));
        assert_eq!(reencode(&bytes), bytes, "{name}: Rust re-encodes Python's bytes differently");
        *per_type.entry(name.to_owned()).or_insert(0) += 1;
    }
    assert_eq!(per_type.len(), types.len());
    assert!(per_type.values().all(|&c| c == 25));
}

/// Every type's JSON form (what `hrc log export` writes into MCAP) against the official
/// Python decoding of the same bytes, value for value, and valid under the type's JSON
/// Schema as PyPI jsonschema reads it (draft 2020-12); random instances, including
/// strings that need escaping and doubles from every exponent range.
#[test]
fn json_forms_equal_the_official_decoding_and_their_schemas() {
    let paths = LcmPaths::get();
    let types = all_types();
    let mut input = String::new();
    for (name, (_, _, _, _, schema)) in &types {
        input.push_str(&format!("schema {name} {schema}\n"));
    }
    let mut count = 0;
    for (name, (_, fill, _, json, _)) in &types {
        for seed in 0..20u64 {
            let bytes = fill(seed * 104_729 + name.len() as u64);
            input.push_str(&format!("{name} {} {}\n", util::hex(&bytes), json(&bytes)));
            count += 1;
        }
    }
    // Python's own random instances too: every float and double bit pattern class.
    let generated = python_peer(paths, &["generate", "10", "20261224", "hrc", "feas", "conf"], None);
    for line in generated.lines() {
        let (name, h) = line.split_once(' ').expect("name hex");
        let (_, _, _, json, _) = types.get(name).unwrap_or_else(|| panic!("unknown type {name}"));
        input.push_str(&format!("{name} {h} {}\n", json(&util::unhex(h))));
        count += 1;
    }
    let out = python_peer(paths, &["json"], Some(&input));
    assert_eq!(out.trim(), format!("ok {count}"), "the JSON forms disagree with the official decoding");
}

#[test]
fn rust_and_python_publish_to_each_other_over_udpm() {
    let paths = LcmPaths::get();
    let url = "udpm://239.255.76.67:17681?ttl=0";
    let lcm = Lcm::new(Some(url)).expect("udpm (multicast route?)");
    let pong_state = lcm.subscribe::<hrc::Ur10eState>("PONG_STATE", 1024).expect("subscribe");
    let pong_mocap = lcm.subscribe::<hrc::MocapFrame>("PONG_MOCAP", 1024).expect("subscribe");
    let mut child = util::python_command(paths)
        .args(["echo", url, "200", "20"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the Python peer");
    let mut lines = BufReader::new(child.stdout.take().expect("piped")).lines();
    assert_eq!(lines.next().expect("a line").expect("utf-8"), "ready");
    let mut rng = FillRng::new(5);
    let mut sent_states = Vec::new();
    let mut sent_frames = Vec::new();
    for i in 0..100 {
        let mut s = hrc::Ur10eState::fill_random(&mut rng);
        s.seq = i;
        lcm.publish("PING_STATE", &s).expect("publish");
        sent_states.push(s);
        let mut f = hrc::MocapFrame::fill_random(&mut rng);
        f.seq = i;
        lcm.publish("PING_MOCAP", &f).expect("publish");
        sent_frames.push(f);
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut got_states = Vec::new();
    let mut got_frames = Vec::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(15);
    while (got_states.len() < 100 || got_frames.len() < 100) && std::time::Instant::now() < deadline {
        lcm.handle_timeout(Duration::from_millis(100)).expect("handle");
        got_states.extend(std::iter::from_fn(|| pong_state.try_recv()).map(|r| r.expect("decodes").msg));
        got_frames.extend(std::iter::from_fn(|| pong_mocap.try_recv()).map(|r| r.expect("decodes").msg));
    }
    let status = child.wait().expect("peer ends");
    assert!(status.success());
    assert_eq!(lines.next().expect("a line").expect("utf-8"), "echoed 200");
    assert_eq!(got_states.len(), 100, "all echoed states arrive on loopback");
    assert_eq!(got_frames.len(), 100);
    for (mut sent, got) in sent_states.into_iter().zip(got_states) {
        sent.seq += 1_000_000;
        assert_eq!(got, sent);
    }
    for (mut sent, got) in sent_frames.into_iter().zip(got_frames) {
        sent.seq += 1_000_000;
        assert_eq!(got, sent);
    }
}

#[test]
fn lcm_logger_log_reads_back_through_the_rust_bus_and_replays() {
    let dir = util::tempdir("logger");
    let log = dir.join("run.lcmlog");
    let url = "udpm://239.255.76.67:17682?ttl=0";
    let mut logger = util::start_logger(url, &log);
    let lcm = Lcm::new(Some(url)).expect("udpm");
    let mut rng = FillRng::new(11);
    let mut states = Vec::new();
    for i in 0..200 {
        let mut s = hrc::Ur10eState::fill_random(&mut rng);
        s.seq = i;
        lcm.publish(channels::UR10E_STATE, &s).expect("publish");
        states.push(s);
        if i % 4 == 0 {
            lcm.publish(channels::PREDICTION_RESULT, &hrc::PredictionResult::fill_random(&mut rng)).expect("publish");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    lcm.publish_raw(channels::UR10E_STATE, b"garbage that must be counted, not crash the reader").expect("publish");
    std::thread::sleep(Duration::from_millis(500));
    util::interrupt(&mut logger);

    // Read the log with liblcm's file provider through hrc-bus.
    let file_url = format!("file://{}?mode=r&speed=0", log.display());
    let reader = Lcm::new(Some(&file_url)).expect("file provider");
    let sub = reader.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 10_000).expect("subscribe");
    let results = reader.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 10_000).expect("subscribe");
    while let Ok(true) = reader.handle_timeout(Duration::from_millis(300)) {}
    let mut got = Vec::new();
    let mut bad = 0;
    while let Some(r) = sub.try_recv() {
        match r {
            Ok(m) => got.push(m.msg),
            Err(_) => bad += 1,
        }
    }
    assert_eq!(got, states, "every state, in order, decoded from lcm-logger's file");
    assert_eq!(bad, 1);
    assert_eq!(sub.stats().undecodable, 1);
    assert_eq!(std::iter::from_fn(|| results.try_recv()).filter(|r| r.is_ok()).count(), 50);

    // The project's own reader reads lcm-logger's file the same.
    let events: Vec<hrc_bus::log::LogEvent> =
        hrc_bus::log::LogReader::open(&log).expect("open").map(|e| e.expect("a well-formed event")).collect();
    let own: Vec<hrc::Ur10eState> = events
        .iter()
        .filter(|e| e.channel == channels::UR10E_STATE)
        .filter_map(|e| hrc::Ur10eState::decode(&e.data).ok())
        .collect();
    assert_eq!(own, states, "every state, in order, from the project's log reader");
    assert_eq!(hrc_bus::log::validate(&log).expect("valid"), events.len() as u64);
    assert!(events.windows(2).all(|w| w[1].event_number == w[0].event_number + 1 && w[1].utime >= w[0].utime));

    // `hrc log dump` agrees.
    let dump = Command::new(env!("CARGO_BIN_EXE_hrc")).args(["log", "dump"]).arg(&log).output().expect("hrc runs");
    assert!(dump.status.success(), "{}", String::from_utf8_lossy(&dump.stderr));
    let text = String::from_utf8_lossy(&dump.stdout);
    assert!(
        text.lines().any(|l| l.split_whitespace().collect::<Vec<_>>() == ["HRC_UR10E_STATE", "200", "1"]),
        "{text}"
    );
    assert!(
        text.lines().any(|l| l.split_whitespace().collect::<Vec<_>>() == ["HRC_PREDICTION_RESULT", "50", "0"]),
        "{text}"
    );

    // Replay with `hrc log play` (lcm-logplayer) onto another port and receive it.
    let play_url = "udpm://239.255.76.67:17683?ttl=0";
    let rx = Lcm::new(Some(play_url)).expect("udpm");
    let replayed = rx.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 10_000).expect("subscribe");
    let dispatcher = rx.spawn_dispatcher();
    let play = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["--lcm-url", play_url, "log", "play", "--speed", "4", "--channel", "HRC_UR10E_STATE"])
        .arg(&log)
        .output()
        .expect("hrc runs");
    assert!(play.status.success(), "{}", String::from_utf8_lossy(&play.stderr));
    std::thread::sleep(Duration::from_millis(300));
    dispatcher.stop();
    let replayed: Vec<_> = std::iter::from_fn(|| replayed.try_recv()).filter_map(Result::ok).map(|m| m.msg).collect();
    assert_eq!(replayed, states, "lcm-logplayer replays every state in order");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lcm_spy_finds_and_decodes_every_project_type() {
    let paths = LcmPaths::get();
    let dir = util::tempdir("spy");
    let jar = dir.join("hrc_types.jar");
    let out =
        Command::new(env!("CARGO_BIN_EXE_hrc")).args(["spy", "--build-only", "--jar"]).arg(&jar).output().expect("hrc");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(jar.is_file());

    let lcm_jar = paths.install.java_dir().join("lcm.jar");
    let classes = dir.join("classes");
    std::fs::create_dir_all(&classes).expect("dir");
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/java/SpyCheck.java");
    let javac =
        Command::new("javac").arg("-cp").arg(&lcm_jar).arg("-d").arg(&classes).arg(&src).output().expect("javac");
    assert!(javac.status.success(), "{}", String::from_utf8_lossy(&javac.stderr));

    let types = all_types();
    let mut args = Vec::new();
    let mut names = Vec::new();
    for (name, fp) in hrc::ALL_TYPES {
        let (_, fill, ..) = types[name];
        args.push(format!("{fp:016x}:{}", util::hex(&fill(3))));
        names.push(*name);
    }
    // The class path lcm-spy itself runs with, plus the checker.
    let mut cp = paths.install.spy_classpath();
    cp.extend([jar, classes]);
    let cp = std::env::join_paths(cp).expect("class path");
    let run = Command::new("java").arg("-cp").arg(cp).arg("SpyCheck").args(&args).output().expect("java");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let text = String::from_utf8_lossy(&run.stdout);
    // ClassDiscoverer reports classes it skips on stdout; keep only our verdicts.
    let lines: Vec<&str> =
        text.lines().filter(|l| ["OK ", "MISSING ", "UNDECODABLE "].iter().any(|p| l.starts_with(p))).collect();
    assert_eq!(lines.len(), names.len(), "{text}");
    for (line, name) in lines.iter().zip(names) {
        let short = name.rsplit('.').next().unwrap_or(name);
        assert_eq!(*line, format!("OK hrc.{short}"), "lcm-spy's decoder for {name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::io::stdout().flush();
}

#[test]
fn python_generated_for_every_package() {
    // The peer itself must see all three packages, or the other tests prove less.
    let paths = LcmPaths::get();
    for pkg in PACKAGES {
        assert!(paths.python_types.join(pkg).join("__init__.py").is_file(), "{pkg}");
    }
}
