//! `hrc up`, `hrc voice` and `hrc operator` refuse what they cannot use, before anything
//! starts, naming the flag or the cell file's field.

use std::process::Command;

fn hrc(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["--lcm-url", "memq://"])
        .args(args)
        .env_remove("HRC_KEY_FILE")
        .output()
        .expect("hrc runs");
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

const GOOD: &str = "nodes = [\"bridge-ur\", \"bridge-natnet\", \"controller\", \"twin\", \"voice\"]\n\
[robot]\nhost = \"127.0.0.1\"\n\
[mocap]\nserver = \"127.0.0.1\"\nlocal = \"127.0.0.1\"\n\
[voice]\nlisten = \"127.0.0.1:0\"\nspeech = \"none\"\n";

#[test]
fn a_cell_file_with_an_unknown_node_a_missing_address_or_a_bad_value_stops_start_up_with_the_field() {
    let dir = std::env::temp_dir().join(format!("hrc-up-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    for (name, text, field) in [
        (
            "unknown-node",
            GOOD.replace("\"voice\"]", "\"voice\", \"bridge-kuka\"]"),
            "nodes[5]: unknown node \"bridge-kuka\"",
        ),
        ("no-robot", GOOD.replace("[robot]\nhost = \"127.0.0.1\"\n", ""), "robot: missing"),
        ("empty-host", GOOD.replace("host = \"127.0.0.1\"", "host = \"\""), "robot.host"),
        ("bad-port", GOOD.replace("host = \"127.0.0.1\"", "host = \"127.0.0.1\"\nrtde_port = 0"), "robot.rtde_port"),
        (
            "bad-transport",
            GOOD.replace("local = \"127.0.0.1\"", "local = \"127.0.0.1\"\ntransport = \"tcp\""),
            "mocap.transport",
        ),
        ("no-voice", GOOD.replace("[voice]\nlisten = \"127.0.0.1:0\"\nspeech = \"none\"\n", ""), "voice: missing"),
        ("typo", GOOD.replace("[robot]", "[robot]\nhots = \"x\""), "hots"),
        // The cell file's scene is the one the twin loads.
        ("scene", format!("{GOOD}[cell]\nscene = \"no-such-scene.xml\"\n"), "no-such-scene.xml"),
    ] {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).expect("write");
        let (ok, err) = hrc(&["up", "--cell", path.to_str().expect("utf-8"), "--scripted"]);
        assert!(!ok, "{name}: started");
        assert!(err.contains(field), "{name}: {err}");
    }
    let (ok, err) = hrc(&["up", "--cell", "/nonexistent/cell.toml"]);
    assert!(!ok && err.contains("/nonexistent/cell.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn robot_and_mocap_flags_are_checked() {
    let (ok, err) = hrc(&["up", "--robot", "kuka"]);
    assert!(!ok && err.contains("expected sim or ur:HOST[:PORT]"), "{err}");
    let (ok, err) = hrc(&["up", "--robot", "ur:10.0.0.2:port"]);
    assert!(!ok && err.contains("bad port"), "{err}");
    let (ok, err) = hrc(&["up", "--robot", "ur:10.0.0.2"]);
    assert!(!ok && err.contains("needs a real capture system"), "{err}");
    let (ok, err) = hrc(&["up", "--mocap", "natnet:motive.local"]);
    assert!(!ok && err.contains("is not an IPv4 address"), "{err}");
    let (ok, err) =
        hrc(&["up", "--robot", "ur:10.0.0.2", "--mocap", "natnet:10.0.0.3", "--rtde-listen", "127.0.0.1:0"]);
    assert!(!ok && err.contains("--rtde-listen"), "{err}");
    // The twin's calibration is checked before anything starts, the bad field named.
    let bad = std::env::temp_dir().join(format!("hrc-up-twin-{}.toml", std::process::id()));
    std::fs::write(&bad, "[calibration]\nlatency_s = 0.01\nmass_scale = 20.0\n").expect("write");
    let (ok, err) = hrc(&["up", "--scripted", "--twin-calibration", &bad.display().to_string()]);
    assert!(!ok && err.contains("calibration.mass_scale: must be in (0.25, 4]"), "{err}");
    let _ = std::fs::remove_file(bad);
}

#[test]
fn voice_and_operator_refuse_what_they_cannot_use() {
    let (ok, err) = hrc(&["voice", "--voice-listen", "127.0.0.1:0"]);
    assert!(!ok && err.contains("--skill-id"), "{err}");
    let (ok, err) = hrc(&["voice", "--voice-listen", "127.0.0.1:0", "--local-signer", "/nonexistent/signer"]);
    assert!(!ok && err.contains("--local-signer /nonexistent/signer"), "{err}");
    let (ok, err) = hrc(&["operator", "--endpoint", "https://127.0.0.1:8443/"]);
    assert!(!ok && err.contains("plain HTTP"), "{err}");
    let (ok, err) = hrc(&["operator", "--endpoint", "127.0.0.1:8080", "--signer", "/nonexistent/signer"]);
    assert!(!ok && err.contains("--signer /nonexistent/signer"), "{err}");
    let (ok, err) = hrc(&["operator", "--endpoint", "127.0.0.1:8080", "--timeout", "0"]);
    assert!(!ok && err.contains("--timeout"), "{err}");
}

#[test]
fn a_bus_that_leaves_the_host_needs_the_cell_key() {
    let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["--lcm-url", "udpm://239.255.76.67:17740?ttl=1", "twin"])
        .env_remove("HRC_KEY_FILE")
        .output()
        .expect("hrc runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("ttl=1") && err.contains("--key"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["--key", "/nonexistent/cell.key", "twin"])
        .output()
        .expect("hrc runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("/nonexistent/cell.key"), "{err}");
}

#[test]
fn a_file_given_to_the_wrong_command_is_named_for_what_it_is() {
    let root = env!("CARGO_MANIFEST_DIR");
    let file = |f: &str| format!("{root}/{f}");
    let job = file("scenarios/paper_job.toml");
    let prediction = file("scenarios/paper_turtlebot_blocks_place.toml");
    let cell_file = file("config/cell-ur10e.toml");
    let config = file("config/cell.toml");
    for (args, what) in [
        (vec!["predict", "--scenario", &job], "this is a job scenario (for --scenario of hrc up"),
        (
            vec!["up", "--scenario", &prediction, "--scripted"],
            "this is a prediction scenario (for hrc predict --scenario)",
        ),
        (vec!["experiment", "--scenario", &prediction], "this is a prediction scenario"),
        (vec!["up", "--config", &cell_file, "--scripted"], "this is a cell file (for hrc up --cell)"),
        (vec!["up", "--cell", &config], "this is a cell configuration (for --config of hrc up"),
        (vec!["predict", "--scenario", &config], "this is a cell configuration"),
    ] {
        let (ok, err) = hrc(&args);
        assert!(!ok, "{args:?} ran");
        assert!(err.contains(what), "{args:?}: {err}");
        assert!(!err.contains("unknown field"), "{args:?}: {err}");
    }
}

#[test]
fn the_version_names_the_native_libraries_it_runs_on() {
    let out = Command::new(env!("CARGO_BIN_EXE_hrc")).arg("--version").output().expect("hrc runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.starts_with(&format!("hrc {}", env!("CARGO_PKG_VERSION"))), "{text}");
    assert!(text.contains("MuJoCo 3.17.0") && text.contains("LCM 1.5.3"), "{text}");
}

#[test]
fn completions_and_man_pages_come_from_the_command_line_definition() {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_hrc")).args(args).output().expect("hrc runs");
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).expect("utf-8")
    };
    let bash = run(&["completions", "bash"]);
    assert!(bash.contains("_hrc()") && bash.contains("experiment") && bash.contains("--lcm-url"), "{bash}");
    // bash itself reads the script (syntax only).
    let dir = std::env::temp_dir().join(format!("hrc-shellinfo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let script = dir.join("hrc.bash");
    std::fs::write(&script, &bash).expect("write");
    let checked = Command::new("bash").arg("-n").arg(&script).output().expect("bash runs");
    assert!(checked.status.success(), "{}", String::from_utf8_lossy(&checked.stderr));
    assert!(run(&["completions", "zsh"]).starts_with("#compdef hrc"));
    assert!(run(&["completions", "fish"]).contains("complete -c hrc"));
    let (ok, err) = hrc(&["completions", "tcsh"]);
    assert!(!ok && err.contains("possible values"), "{err}");

    let page = run(&["man"]);
    assert!(page.contains(".TH hrc 1") && page.contains("hrc\\-up(1)"), "{page}");
    let pages = dir.join("man1");
    run(&["man", "--out", pages.to_str().expect("utf-8")]);
    for name in ["hrc.1", "hrc-up.1", "hrc-bridge-ur.1", "hrc-log-dump.1"] {
        let text = std::fs::read_to_string(pages.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(text.contains(".TH"), "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_panel_on_a_public_address_without_a_token_or_with_a_bad_one_does_not_start() {
    for cmd in ["up", "voice"] {
        let (ok, err) =
            hrc(&[cmd, "--insecure-skip-verification", "--voice-listen", "127.0.0.1:0", "--panel-listen", "0.0.0.0:0"]);
        assert!(!ok, "{cmd}: started");
        assert!(err.contains("not a loopback address") && err.contains("--panel-token"), "{cmd}: {err}");
        let (ok, err) = hrc(&[
            cmd,
            "--insecure-skip-verification",
            "--voice-listen",
            "127.0.0.1:0",
            "--panel-listen",
            "127.0.0.1:0",
            "--panel-token",
            "short",
        ]);
        assert!(!ok && err.contains("--panel-token") && err.contains("at least 16"), "{cmd}: {err}");
        let (ok, err) = hrc(&[
            cmd,
            "--insecure-skip-verification",
            "--voice-listen",
            "127.0.0.1:0",
            "--panel",
            "--panel-fps",
            "50",
        ]);
        assert!(!ok && err.contains("--panel-fps"), "{cmd}: {err}");
    }
}
