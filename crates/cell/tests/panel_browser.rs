//! The operator panel in a real browser: Debian's headless Chromium, driven over the
//! DevTools protocol by `tests/python/cdp_driver.py` (PyPI websocket-client), on the
//! whole cell of `hrc up` with no voice operator, on a private memq bus the test watches.
//!
//! One run of the paper's job, clicked through the page: start, continue, Stop during the
//! first motion (zero velocity within two control periods, as the voice stop), continue,
//! then the proposal at the blocked place — shown in the page with its path drawn in the
//! live view, screenshotted — and Yes, after which the job ends 3 of 3.
//!
//! The cell, Chromium and the live view share the machine's cores, so nothing here waits
//! a fixed time for the cell: Stop is clicked once the arm is commanded to move, and a
//! step the twin could not check because its state was late is asked for again (see
//! `continue_to_execute`). What the robot said and every check's outcome are printed,
//! so a failed run shows why.
//!
//! Without Chromium the test says so and passes; `.ci/run` installs it and sets
//! `HRC_BROWSER_REQUIRED`, under which a missing browser fails the test.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use hrc_bus::{AnyOnChannel, Lcm, Subscription};
use hrc_cell::cell::{CellOptions, start_cell};
use hrc_cell::job::JobScenario;
use hrc_decision::Mode;
use hrc_msgs::{AnyMessage, channels, hrc};
use hrc_node::Shutdown;
use serde_json::{Value, json};

mod common;
use common::{continue_to_execute, wait_phase};

const TOKEN: &str = "panel-test-token-0123456789";

/// The headless browser behind the driver script.
struct Browser {
    child: Child,
    input: ChildStdin,
    output: BufReader<ChildStdout>,
}

impl Browser {
    fn start(chromium: &Path) -> Browser {
        let python = std::env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".into());
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/cdp_driver.py");
        let mut child = Command::new(python)
            .arg(script)
            .arg(chromium)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("the DevTools driver starts (python3 with websocket-client)");
        let input = child.stdin.take().expect("stdin");
        let output = BufReader::new(child.stdout.take().expect("stdout"));
        let mut b = Browser { child, input, output };
        let ready = b.reply();
        assert_eq!(ready["value"], "ready", "{ready}");
        b
    }

    fn reply(&mut self) -> Value {
        let mut line = String::new();
        self.output.read_line(&mut line).expect("the driver answers");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("driver reply {line:?}: {e}"))
    }

    fn send(&mut self, cmd: Value) -> Value {
        writeln!(self.input, "{cmd}").expect("to the driver");
        let r = self.reply();
        assert_eq!(r["ok"], true, "{cmd}: {r}");
        r["value"].clone()
    }

    fn wait(&mut self, js: &str, timeout_s: f64) -> Value {
        self.send(json!({ "op": "wait", "js": js, "timeout_s": timeout_s }))
    }

    fn eval(&mut self, js: &str) -> Value {
        self.send(json!({ "op": "eval", "js": js }))
    }

    fn click(&mut self, selector: &str) {
        self.send(json!({ "op": "click", "selector": selector }));
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = writeln!(self.input, "{}", json!({ "op": "quit" }));
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
    }
}

fn chromium() -> Option<PathBuf> {
    let candidates = [std::env::var("HRC_CHROMIUM").ok(), Some("/usr/bin/chromium".into())];
    candidates.into_iter().flatten().map(PathBuf::from).find(|p| p.exists())
}

/// An RGB(A) PNG's pixels, row by row, and its width.
fn pixels(png_bytes: &[u8]) -> (Vec<[u8; 3]>, usize) {
    let decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("a frame");
    let step = info.color_type.samples();
    let px = buf[..info.buffer_size()].chunks(step).map(|p| [p[0], p[1], p[2]]).collect();
    (px, info.width as usize)
}

/// Whether a pixel has the live view's path colour (the first alternative's blue, lit
/// and shaded).
fn is_path(p: &[u8; 3]) -> bool {
    let (r, g, b) = (i32::from(p[0]), i32::from(p[1]), i32::from(p[2]));
    b > 120 && b > r + 90 && b > g + 40
}

/// Path pixels, and distinct colours (a blank picture has one or two), within the
/// rectangle `[x, y, w, h]` of a PNG (the whole picture when `None`).
fn look(png_bytes: &[u8], rect: Option<[usize; 4]>) -> (usize, usize) {
    let (px, width) = pixels(png_bytes);
    let height = px.len() / width.max(1);
    let [x0, y0, w, h] = rect.unwrap_or([0, 0, width, height]);
    let mut colours = std::collections::HashSet::new();
    let mut path = 0;
    for y in y0..(y0 + h).min(height) {
        for p in &px[y * width + x0.min(width)..y * width + (x0 + w).min(width)] {
            colours.insert((p[0] >> 2, p[1] >> 2, p[2] >> 2));
            path += usize::from(is_path(p));
        }
    }
    (path, colours.len())
}

/// The live frame the panel serves now, with its token.
fn frame(addr: std::net::SocketAddr) -> Vec<u8> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    let headers = [("Authorization", format!("Bearer {TOKEN}")), ("Host", addr.to_string())];
    let (status, body) = rt
        .block_on(hrc_comms::client::get(addr, "/api/frame", &headers, Duration::from_secs(5)))
        .expect("the panel answers");
    assert_eq!(status, 200, "a frame is served");
    body
}

#[test]
fn the_paper_job_clicked_through_the_panel_stop_then_yes_ends_3_of_3() {
    let python = std::env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".into());
    let driver = Command::new(&python).args(["-c", "import websocket"]).status().is_ok_and(|s| s.success());
    let why = match chromium() {
        None => Some("no chromium (apt install chromium, or set HRC_CHROMIUM)"),
        Some(_) if !driver => Some("no PyPI websocket-client for the DevTools driver (pip install websocket-client)"),
        Some(_) => None,
    };
    if let Some(why) = why {
        assert!(std::env::var_os("HRC_BROWSER_REQUIRED").is_none(), "HRC_BROWSER_REQUIRED is set: {why}");
        eprintln!("skipped: {why}");
        return;
    }
    let chromium = chromium().expect("found above");
    let scenario =
        JobScenario::from_toml(include_str!("../../../scenarios/paper_job.toml"), "paper_job").expect("scenario");
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let stop = Shutdown::new();
    let endpoint = hrc_comms::EndpointConfig::new(None);
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let mut opts = CellOptions::new(scenario, Mode::Bidirectional, endpoint, listener).expect("options");
    opts.twin_threads = 1;
    let panel_listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let panel = panel_listener.local_addr().expect("addr");
    let live = hrc_panel::LiveSetup { period: Duration::from_millis(300), ..Default::default() };
    opts.panel = Some(hrc_panel::PanelOptions {
        listener: panel_listener,
        token: hrc_panel::Token::new(TOKEN.into()).expect("token"),
        live: Some(live),
    });
    let states = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 1 << 14).expect("sub");
    let requests = lcm.subscribe::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 256).expect("sub");
    let running = start_cell(opts, &lcm, &stop).expect("the cell comes up");
    let t0 = Instant::now();
    // What the robot said, and why a check or a motion failed: in the output of a failed run.
    let said = lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 256).expect("sub");
    let results = lcm.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 256).expect("sub");
    let checks = lcm.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 256).expect("sub");
    let tracing = stop.clone();
    let trace = std::thread::spawn(move || {
        while !tracing.is_set() {
            let at = || t0.elapsed().as_secs_f64();
            if let Ok(Some(Ok(u))) = said.recv_timeout(Duration::from_millis(20)) {
                eprintln!("robot,        {:5.1} s: {:?}", at(), u.msg.text);
            }
            while let Some(Ok(r)) = results.try_recv() {
                let r = r.msg;
                eprintln!(
                    "twin,         {:5.1} s: feasible {} {:?}, {:.0} ms",
                    at(),
                    r.feasible,
                    r.reason,
                    r.wall_time_ms
                );
            }
        }
    });
    let mut b = Browser::start(&chromium);
    let step = |what: &str| eprintln!("panel test, {:5.1} s: {what}", t0.elapsed().as_secs_f64());

    b.send(json!({ "op": "goto", "url": format!("http://{panel}/#token={TOKEN}") }));
    b.wait("document.getElementById('phase').textContent === 'start'", 20.0);
    // The token left the address bar; Stop is enabled while nothing is proposed.
    assert_eq!(b.eval("location.hash"), "");
    assert_eq!(b.eval("document.getElementById('stop').disabled"), false);
    assert_eq!(b.eval("document.getElementById('yes').disabled"), true);
    step("the page shows the cell at its start");
    // The live view renders at idle priority: on a busy machine its first frame can take
    // seconds, and the frame compared with the proposal's must be one from before it.
    b.wait("/frame \\d+/.test(document.getElementById('view-caption').textContent)", 60.0);
    step("the live view has its first frame");

    b.click("button[data-say='start the job']");
    wait_phase(&states, hrc::DecisionState::STATE_IDLE, 30.0);
    // Tasks and commands in one queue, in bus order, from before the motion starts.
    let bus: Subscription<AnyOnChannel> =
        lcm.subscribe_as("HRC_ACTIVE_TASK|HRC_JOINT_VELOCITY_COMMAND", 1 << 16).expect("sub");
    continue_to_execute(&states, &checks, || b.click("button[data-say='continue']"));
    // Stop during the motion: once the arm is commanded to move. The simulated cell
    // shares two cores with the browser, and the controller holds zero while the robot's
    // state is late, so a fixed wait does not tell that the arm moves.
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut moving_commands = 0;
    while moving_commands < 10 {
        assert!(
            Instant::now() < deadline,
            "the arm was commanded to move within 20 s of the motion ({moving_commands})"
        );
        if let Ok(Some(m)) = bus.recv_timeout(Duration::from_millis(50))
            && let AnyMessage::JointVelocityCommand(cmd) = m.expect("decodable").msg.0
        {
            moving_commands += usize::from(cmd.qd_radps.iter().any(|v| *v != 0.0));
        }
    }
    step("part 1 under way; Stop");
    b.click("#stop");
    wait_phase(&states, hrc::DecisionState::STATE_STOPPED, 5.0);
    std::thread::sleep(Duration::from_millis(300));
    let (mut stop_id, mut nonzero_after, mut zero_after) = (None, 0, 0);
    while let Some(m) = bus.try_recv() {
        match m.expect("decodable").msg.0 {
            AnyMessage::ActiveTask(t) if t.kind == hrc::ActiveTask::KIND_NONE => stop_id = Some(t.task_id),
            AnyMessage::JointVelocityCommand(cmd) => {
                let moving = cmd.qd_radps.iter().any(|v| *v != 0.0);
                match stop_id {
                    None => {}
                    Some(_) if moving => nonzero_after += 1,
                    Some(_) => zero_after += 1,
                }
            }
            _ => {}
        }
    }
    drop(bus);
    step(&format!("Stop: {nonzero_after} moving command(s) after the stop task, then {zero_after} zero"));
    assert!(stop_id.is_some(), "the stop task was published");
    assert!(nonzero_after <= 2, "{nonzero_after} moving commands after the stop");
    assert!(zero_after > 50, "zero from then on ({zero_after})");

    continue_to_execute(&states, &checks, || b.click("button[data-say='continue']"));
    let before = frame(panel);
    b.wait("!document.getElementById('proposal').hidden && !document.getElementById('yes').disabled", 120.0);
    let proposed = wait_phase(&states, hrc::DecisionState::STATE_PROPOSE, 5.0);
    step("the proposal is in the page");
    // The live view draws the proposal's path: wait for two frames after the proposal.
    let seq = |b: &mut Browser| {
        b.eval("Number((document.getElementById('view-caption').textContent.match(/frame (\\d+)/) || [0, 0])[1])")
            .as_u64()
            .unwrap_or(0)
    };
    let at = seq(&mut b);
    b.wait(&format!("/frame (\\d+)/.test(document.getElementById('view-caption').textContent) && Number(document.getElementById('view-caption').textContent.match(/frame (\\d+)/)[1]) >= {}", at + 2), 60.0);
    let with_path = frame(panel);
    let (path_before, path_now) = (look(&before, None).0, look(&with_path, None).0);
    step(&format!("path pixels in the live view: {path_before} before the proposal, {path_now} at it"));
    assert!(path_now > path_before + 200, "the proposal's path is drawn ({path_before} → {path_now})");
    let shot = std::env::temp_dir().join(format!("hrc-panel-{}.png", std::process::id()));
    b.send(json!({ "op": "screenshot", "path": shot.to_str().expect("utf-8") }));
    let png_bytes = std::fs::read(&shot).expect("the screenshot");
    // The live view's place in the page, in screenshot pixels (device scale 1).
    let rect = b.eval(
        "(() => { const r = document.getElementById('view').getBoundingClientRect(); \
         return [r.left, r.top, r.width, r.height].map(Math.round); })()",
    );
    let rect: Vec<usize> =
        rect.as_array().expect("a rectangle").iter().filter_map(Value::as_u64).map(|v| v as usize).collect();
    let (shot_path, colours) = look(&png_bytes, Some([rect[0], rect[1], rect[2], rect[3]]));
    step(&format!("screenshot {}: the live view has {colours} colours, {shot_path} path pixels", shot.display()));
    assert!(colours > 300, "a rendered cell in the page, not a blank view ({colours} colours)");
    assert!(shot_path > 200, "the path shows in the page's view ({shot_path} pixels)");
    assert_eq!(b.eval("document.getElementById('token-form').hidden"), true, "the token was taken");
    if let Some(keep) = std::env::var_os("HRC_PANEL_SCREENSHOT") {
        std::fs::copy(&shot, keep).expect("kept");
    }
    let _ = std::fs::remove_file(&shot);

    b.click("#yes");
    b.wait("document.getElementById('phase').textContent === 'job end'", 120.0);
    b.wait("document.getElementById('job-count').textContent.startsWith('3 of 3 done')", 5.0);
    step("job end, 3 of 3");
    drop(b);
    stop.set();
    trace.join().expect("the trace ends");
    let report = running.join().expect("the cell ran");
    let d = report.decision.expect("the decision layer ran here");
    assert_eq!(d.done, vec![true, true, true]);
    assert_eq!(d.stats.relaxations_accepted, 1);
    // Every click went through the text channel's path, named as the panel's.
    let mut heard = Vec::new();
    while let Some(Ok(r)) = requests.try_recv() {
        heard.push((r.msg.channel.clone(), r.msg.intent.clone(), r.msg.slots.clone()));
    }
    assert!(heard.iter().all(|(ch, _, _)| ch == "panel"), "{heard:?}");
    let yes = heard.iter().find(|(_, i, _)| i == hrc_comms::intents::names::YES).expect("a yes");
    let named = yes.2.iter().find(|s| s.name == hrc_comms::intents::names::SLOT_PROPOSAL).expect("the proposal");
    assert_eq!(named.value, proposed.pending_proposal_id.to_string());
}
