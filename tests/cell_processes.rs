//! The cell as separate processes over udpm, as on a real cell: the simulated robot
//! speaking only RTDE and NatNet, `hrc bridge ur`, `hrc bridge natnet`, `hrc controller`,
//! `hrc twin`, `hrc voice` and `hrc operator`, each its own process. The paper job runs
//! to its end; `hrc status` lists every node; kill -9 of the controller stops the arm
//! (measured) and a restart goes on; kill -9 of the twin or the voice node moves nothing
//! unchecked and the others report it; a second controller is refused and reported.
//!
//! The tests of this file run one at a time (each starts seven processes); each uses
//! LCM and TCP ports of its own.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use hrc_bus::{Lcm, now_utime};
use hrc_msgs::{channels, hrc};
use hrc_node::{Directory, NodeKind};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// A free TCP port on loopback (bound and released).
fn tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A UDP port P on loopback with P + 1 free too (NatNet's command and data ports).
fn udp_pair() -> u16 {
    loop {
        let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let p = a.local_addr().unwrap().port();
        if p < u16::MAX && std::net::UdpSocket::bind(("127.0.0.1", p + 1)).is_ok() {
            return p;
        }
    }
}

/// Which nodes run in a process of their own.
const NODES: [&str; 6] = ["sim", "bridge-ur", "bridge-natnet", "controller", "twin", "voice"];

/// Seven `hrc` processes on one bus, their logs in a directory of their own.
struct Cell {
    dir: PathBuf,
    url: String,
    rtde: u16,
    script: u16,
    natnet: u16,
    voice: u16,
    /// The cell key every process holds (`None`: a host-local bus without one).
    key: Option<PathBuf>,
    procs: Vec<(String, Child)>,
}

impl Cell {
    fn new(test: &str, lcm_port: u16) -> Cell {
        let dir = std::env::temp_dir().join(format!("hrc-cell-processes-{test}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let out =
            Command::new(env!("CARGO_BIN_EXE_hrc")).arg("signer").arg("new").arg(dir.join("signer")).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        Cell {
            url: format!("udpm://239.255.76.67:{lcm_port}?ttl=0"),
            rtde: tcp_port(),
            script: tcp_port(),
            natnet: udp_pair(),
            voice: tcp_port(),
            key: None,
            procs: Vec::new(),
            dir,
        }
    }

    /// Makes a cell key that every process of the cell holds from now on.
    fn with_key(mut self) -> Cell {
        let key = self.dir.join("cell.key");
        let out = Command::new(env!("CARGO_BIN_EXE_hrc")).args(["key", "new"]).arg(&key).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        self.key = Some(key);
        self
    }

    fn hrc(&self) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_hrc"));
        c.arg("--lcm-url").arg(&self.url);
        match &self.key {
            Some(k) => c.env("HRC_KEY_FILE", k),
            None => c.env_remove("HRC_KEY_FILE"),
        };
        c
    }

    /// The process id of `node`.
    fn pid(&self, node: &str) -> u32 {
        self.procs.iter().find(|(n, _)| n == node).unwrap_or_else(|| panic!("{node} runs")).1.id()
    }

    /// Sends `signal` (STOP, CONT) to `node`.
    fn signal(&self, node: &str, signal: &str) {
        let out = Command::new("kill").arg(format!("-{signal}")).arg(self.pid(node).to_string()).output().unwrap();
        assert!(out.status.success(), "kill -{signal}: {}", String::from_utf8_lossy(&out.stderr));
    }

    /// The arguments of a node's command.
    fn args(&self, node: &str) -> Vec<String> {
        let s = |v: &[&str]| v.iter().map(|x| (*x).to_owned()).collect::<Vec<_>>();
        let job = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper_job.toml");
        let signer = self.dir.join("signer").display().to_string();
        match node {
            "sim" => s(&[
                "sim",
                "--rtde-only",
                "--rtde-listen",
                &format!("127.0.0.1:{}", self.rtde),
                "--rtde-script-listen",
                &format!("127.0.0.1:{}", self.script),
                "--natnet-listen",
                &format!("127.0.0.1:{}", self.natnet),
                "--scenario",
                job,
            ]),
            "bridge-ur" => s(&[
                "bridge",
                "ur",
                "--host",
                "127.0.0.1",
                "--port",
                &self.rtde.to_string(),
                "--script-port",
                &self.script.to_string(),
                "--retry",
                "0.2",
            ]),
            "bridge-natnet" => s(&[
                "bridge",
                "natnet",
                "--server",
                "127.0.0.1",
                "--local",
                "127.0.0.1",
                "--command-port",
                &self.natnet.to_string(),
                "--data-port",
                &(self.natnet + 1).to_string(),
                "--transport",
                "unicast",
                "--retry",
                "0.2",
            ]),
            "controller" | "controller-2" => s(&["controller"]),
            "twin" => s(&["twin"]),
            "voice" => s(&[
                "voice",
                "--voice-listen",
                &format!("127.0.0.1:{}", self.voice),
                "--local-signer",
                &signer,
                "--speech",
                "none",
            ]),
            "operator" | "operator-reject" => {
                let mut a = s(&[
                    "operator",
                    "--endpoint",
                    &format!("http://127.0.0.1:{}/", self.voice),
                    "--signer",
                    &signer,
                    "--json",
                    "--timeout",
                    "240",
                ]);
                if node == "operator-reject" {
                    a.push("--reject".into());
                }
                a
            }
            other => panic!("no node {other}"),
        }
    }

    /// Starts `node` (its output in `<dir>/<node>.log`, stdout of the operator in
    /// `operator.json`).
    fn spawn(&mut self, node: &str) {
        let log =
            std::fs::OpenOptions::new().create(true).append(true).open(self.dir.join(format!("{node}.log"))).unwrap();
        let stdout = if node.starts_with("operator") {
            Stdio::from(std::fs::File::create(self.dir.join("operator.json")).unwrap())
        } else {
            Stdio::from(log.try_clone().unwrap())
        };
        let child = self.hrc().args(self.args(node)).stdout(stdout).stderr(Stdio::from(log)).spawn().unwrap();
        self.procs.push((node.to_owned(), child));
    }

    /// kill -9 of `node`.
    fn kill9(&mut self, node: &str) {
        let i = self.procs.iter().position(|(n, _)| n == node).unwrap_or_else(|| panic!("{node} runs"));
        let (_, mut c) = self.procs.remove(i);
        c.kill().unwrap();
        c.wait().unwrap();
    }

    /// Waits for the operator to end and returns its JSON summary.
    fn operator_summary(&mut self, within: Duration) -> serde_json::Value {
        let i = self.procs.iter().position(|(n, _)| n.starts_with("operator")).expect("the operator runs");
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = self.procs[i].1.try_wait().unwrap() {
                let text = std::fs::read_to_string(self.dir.join("operator.json")).unwrap();
                assert!(
                    status.success(),
                    "the operator failed ({status}); logs in {}:\n{}",
                    self.dir.display(),
                    self.logs()
                );
                return serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
            }
            assert!(
                Instant::now() < deadline,
                "the job did not end in time; logs in {}:\n{}",
                self.dir.display(),
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for n in NODES.iter().chain(&["operator", "operator-reject"]) {
            let text = std::fs::read_to_string(self.dir.join(format!("{n}.log"))).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            s.push_str(&format!("--- {n}\n"));
            for l in tail.iter().rev() {
                s.push_str(l);
                s.push('\n');
            }
        }
        s
    }
}

impl Drop for Cell {
    fn drop(&mut self) {
        for (_, c) in &mut self.procs {
            let _ = c.kill();
            let _ = c.wait();
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The test's own view of the bus.
struct Watch {
    statuses: hrc_bus::Subscription<hrc::NodeStatus>,
    states: hrc_bus::Subscription<hrc::Ur10eState>,
    decisions: hrc_bus::Subscription<hrc::DecisionState>,
    tasks: hrc_bus::Subscription<hrc::ActiveTask>,
    dir: Directory,
    phase: i8,
    moving: bool,
    /// The fastest joint of the newest state, rad/s.
    speed: f64,
    _lcm: Lcm,
}

impl Watch {
    fn new(url: &str) -> Watch {
        let lcm = Lcm::new(Some(url)).unwrap();
        Watch {
            statuses: lcm.subscribe(channels::NODE_STATUS, 4096).unwrap(),
            states: lcm.subscribe(channels::UR10E_STATE, 1 << 16).unwrap(),
            decisions: lcm.subscribe(channels::DECISION_STATE, 4096).unwrap(),
            tasks: lcm.subscribe(channels::ACTIVE_TASK, 4096).unwrap(),
            dir: Directory::new(),
            phase: -1,
            moving: false,
            speed: 0.0,
            _lcm: lcm,
        }
    }

    /// Takes everything queued; returns the states taken.
    fn pump(&mut self) -> Vec<hrc::Ur10eState> {
        if let Ok(Some(Ok(s))) = self.statuses.recv_timeout(Duration::from_millis(5)) {
            self.dir.on_status(&s.msg, now_utime());
        }
        while let Some(Ok(s)) = self.statuses.try_recv() {
            self.dir.on_status(&s.msg, now_utime());
        }
        while let Some(Ok(d)) = self.decisions.try_recv() {
            self.phase = d.msg.state;
        }
        let states: Vec<hrc::Ur10eState> =
            std::iter::from_fn(|| self.states.try_recv()).filter_map(Result::ok).map(|s| s.msg).collect();
        if let Some(s) = states.last() {
            self.speed = s.qd_radps.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            self.moving = self.speed > 0.05;
        }
        states
    }

    fn until(&mut self, what: &str, within: Duration, mut ok: impl FnMut(&Watch) -> bool) {
        let deadline = Instant::now() + within;
        while Instant::now() < deadline {
            self.pump();
            if ok(self) {
                return;
            }
        }
        let seen: Vec<String> = self
            .dir
            .entries()
            .iter()
            .map(|e| {
                format!("{} {:?} {:.1} s ago: {}", e.status.node, e.state(), e.age_s(now_utime()), e.status.detail)
            })
            .collect();
        panic!(
            "not within {within:?}: {what}; nodes seen: {seen:#?}; statuses {:?}, states {:?}",
            self.statuses.stats(),
            self.states.stats()
        );
    }

    fn running(&self, kind: NodeKind) -> bool {
        self.dir.running(kind, now_utime()).is_ok()
    }

    fn all_running(&self) -> bool {
        [
            NodeKind::Sim,
            NodeKind::BridgeUr,
            NodeKind::BridgeNatnet,
            NodeKind::Controller,
            NodeKind::Twin,
            NodeKind::Voice,
        ]
        .into_iter()
        .all(|k| self.running(k))
    }

    /// Executing a motion (or going home) and the arm moves.
    fn executing(&self) -> bool {
        matches!(self.phase, hrc::DecisionState::STATE_EXECUTE | hrc::DecisionState::STATE_HOME) && self.moving
    }
}

fn start(test: &str, lcm_port: u16) -> (Cell, Watch) {
    start_cell(Cell::new(test, lcm_port))
}

fn start_cell(mut cell: Cell) -> (Cell, Watch) {
    let mut watch = Watch::new(&cell.url);
    for n in NODES {
        cell.spawn(n);
    }
    let logs = cell.dir.clone();
    watch.until(&format!("every node runs (logs in {})", logs.display()), Duration::from_secs(90), Watch::all_running);
    (cell, watch)
}

#[test]
fn the_paper_job_runs_with_every_node_in_its_own_process() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start("job", 17731);
    let t0 = Instant::now();
    cell.spawn("operator");
    // `hrc status` during the run lists every node, running.
    watch.until("the job has started", Duration::from_secs(30), Watch::executing);
    let out = cell.hrc().args(["status", "--seconds", "1.5"]).output().unwrap();
    let status = String::from_utf8_lossy(&out.stdout).into_owned();
    println!("hrc status during the run:\n{status}");
    for kind in ["sim ", "bridge-ur ", "bridge-natnet ", "controller ", "twin ", "voice ", "operator "] {
        assert!(
            status.lines().any(|l| l.starts_with(kind) && (l.contains(" ready ") || l.contains(" degraded "))),
            "{kind}missing or not running:\n{status}"
        );
    }
    assert!(status.contains("HRC_UR10E_STATE") && status.contains("HRC_JOINT_VELOCITY_COMMAND"), "{status}");
    let summary = cell.operator_summary(Duration::from_secs(200));
    println!("separate processes: {summary} in {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(summary["tasks_done"], 3, "{summary}");
    assert_eq!(summary["tasks_total"], 3, "{summary}");
    assert_eq!(summary["relaxations_accepted"], 1, "{summary}");
    assert_eq!(summary["failed_motions"], 0, "{summary}");
    let clearance = summary["min_clearance_m"]["turtlebot"].as_f64().expect("a clearance");
    assert!(clearance >= 0.05 - 1e-3, "never below the floor: {summary}");
    assert!(summary["min_operator_distance_m"].as_f64().expect("a distance") >= 0.25 - 1e-3, "{summary}");
}

#[test]
fn kill_9_of_the_controller_stops_the_arm_and_a_restarted_controller_goes_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start("controller", 17732);
    cell.spawn("operator");
    let speed = |s: &hrc::Ur10eState| s.qd_radps.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // The uploaded program decelerates at this rate when it holds (stopj), rad/s².
    let decel = hrc_bridge::ur::script_config().hold_deceleration;
    let mut stops = Vec::new();
    for _ in 0..5 {
        watch.until("a motion", Duration::from_secs(60), Watch::executing);
        let v0 = watch.speed;
        cell.kill9("controller");
        let killed = now_utime();
        // The robot's own watchdog (the uploaded program, 50 Hz) stops the arm: the
        // deceleration starts, then the arm is at rest.
        let (mut braking, mut stopped) = (None, None);
        let mut peak = v0;
        let deadline = Instant::now() + Duration::from_secs(2);
        while stopped.is_none() && Instant::now() < deadline {
            for s in watch.pump().into_iter().filter(|s| s.utime > killed) {
                let v = speed(&s);
                peak = peak.max(v);
                let ms = (s.utime - killed) as f64 * 1e-3;
                if std::env::var_os("HRC_TRACE").is_some() {
                    eprintln!("{ms:7.1} ms {:?}", s.qd_radps.map(|v| (v * 1e4).round() / 1e4));
                }
                if braking.is_none() && (v < peak - 0.02 || v < 0.02) {
                    braking = Some(ms);
                }
                // At rest: what is left is the joint servo settling (below 1°/s).
                if v < 0.02 {
                    stopped = Some(ms);
                    break;
                }
            }
        }
        let (Some(braking), Some(stopped)) = (braking, stopped) else {
            panic!("the arm did not stop; logs in {}:\n{}", cell.dir.display(), cell.logs())
        };
        stops.push((braking, stopped, peak));
        // The others report it: the controller is gone, the robot side says it holds.
        watch.until("the controller reported gone", Duration::from_secs(3), |w| !w.running(NodeKind::Controller));
        watch.until("the robot side reports the silence", Duration::from_secs(3), |w| {
            w.dir.entries().iter().any(|e| e.kind == Some(NodeKind::BridgeUr) && e.status.detail.contains("no command"))
        });
        cell.spawn("controller");
        watch.until("a controller again", Duration::from_secs(30), |w| w.running(NodeKind::Controller));
    }
    for (braking, stopped, peak) in &stops {
        println!(
            "kill -9 of the controller: braking after {braking:.0} ms, joint velocity zero after {stopped:.0} ms \
             (from {peak:.2} rad/s at {decel} rad/s², {:.0} ms of braking)",
            1e3 * peak / decel
        );
        // The watchdog (20 ms) and the last command's validity (10 ms), a few periods
        // of slack on a loaded machine; then the program's deceleration.
        assert!(*braking < 60.0, "braking began after {braking} ms");
        assert!(*stopped < 60.0 + 1e3 * peak / decel + 50.0, "zero after {stopped} ms from {peak} rad/s");
    }
    let summary = cell.operator_summary(Duration::from_secs(200));
    println!("after five restarts of the controller: {summary}");
    assert_eq!(summary["tasks_done"], 3, "the job went on: {summary}");
}

#[test]
fn kill_9_of_the_twin_or_the_voice_node_moves_nothing_unchecked() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start("twin-voice", 17733);
    cell.spawn("operator");
    // The twin, during the first checked motion; restarted at once.
    watch.until("a motion", Duration::from_secs(60), |w| w.executing() && w.phase == hrc::DecisionState::STATE_EXECUTE);
    while watch.tasks.try_recv().is_some() {}
    cell.kill9("twin");
    let killed = now_utime();
    watch.until("the twin reported gone", Duration::from_secs(3), |w| !w.running(NodeKind::Twin));
    cell.spawn("twin");
    watch.until("a twin again", Duration::from_secs(30), |w| w.running(NodeKind::Twin));
    let back = now_utime();
    // No motion went out while no twin ran.
    let unchecked: Vec<hrc::ActiveTask> = std::iter::from_fn(|| watch.tasks.try_recv())
        .filter_map(Result::ok)
        .map(|t| t.msg)
        .filter(|t| t.kind == hrc::ActiveTask::KIND_POSITION && t.utime > killed + 100_000 && t.utime < back)
        .collect();
    assert!(unchecked.is_empty(), "motions while no twin ran: {unchecked:?}");
    let summary = cell.operator_summary(Duration::from_secs(200));
    println!("after kill -9 and restart of the twin: {summary}");
    assert_eq!(summary["tasks_done"], 3, "the job went on: {summary}");

    // The voice node (the decision layer), during a motion of a new job started by text.
    let say = |cell: &Cell, words: &str| {
        let out = cell.hrc().args(["say", "--timeout", "5", words]).output().unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    assert!(say(&cell, "start the job").contains("Starting the paper job"));
    watch.until("home", Duration::from_secs(30), |w| w.phase == hrc::DecisionState::STATE_IDLE);
    assert!(say(&cell, "continue").contains("pick part 1"));
    watch.until("a motion", Duration::from_secs(30), Watch::executing);
    while watch.tasks.try_recv().is_some() {}
    cell.kill9("voice");
    watch.until("the voice node reported gone", Duration::from_secs(3), |w| !w.running(NodeKind::Voice));
    // The checked motion ends; nothing new is asked of the controller. At rest means
    // still for half a second: a motion passes below the threshold at its start and
    // where a joint reverses.
    let mut still_since: Option<Instant> = None;
    watch.until("the arm at rest for 0.5 s", Duration::from_secs(15), |w| {
        if w.moving {
            still_since = None;
            false
        } else {
            still_since.get_or_insert_with(Instant::now).elapsed() > Duration::from_millis(500)
        }
    });
    std::thread::sleep(Duration::from_secs(2));
    watch.pump();
    assert!(!watch.moving, "the arm moves without a decision layer");
    let tasks: Vec<hrc::ActiveTask> =
        std::iter::from_fn(|| watch.tasks.try_recv()).filter_map(Result::ok).map(|t| t.msg).collect();
    assert!(tasks.is_empty(), "tasks without a decision layer: {tasks:?}");
    cell.spawn("voice");
    watch.until("a voice node again", Duration::from_secs(30), |w| w.running(NodeKind::Voice));
    assert!(say(&cell, "what are you doing").contains("The job has not started yet"), "a fresh decision layer answers");
}

#[test]
fn a_second_controller_is_refused_and_reported_and_takes_over_when_the_first_is_killed() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start("two-controllers", 17734);
    cell.spawn("controller-2");
    watch.until("the second controller refused and reported", Duration::from_secs(10), |w| {
        w.dir.entries().iter().any(|e| {
            e.kind == Some(NodeKind::BridgeUr)
                && e.status.detail.contains("second controller")
                && e.status.counters.iter().any(|c| c.name == "commands_of_a_second_controller" && c.value > 0)
        })
    });
    let controllers = watch.dir.entries().iter().filter(|e| e.kind == Some(NodeKind::Controller)).count();
    assert_eq!(controllers, 2, "both controllers are on the bus");
    cell.spawn("operator");
    watch.until("a motion", Duration::from_secs(60), Watch::executing);
    cell.kill9("controller");
    // The robot side follows the one left once the first has been silent.
    let summary = cell.operator_summary(Duration::from_secs(200));
    println!("with a second controller taking over: {summary}");
    assert_eq!(summary["tasks_done"], 3, "{summary}");
}

/// Two network namespaces joined by a veth pair, with multicast routed over it: two
/// "hosts" of one cell. Removed when dropped.
struct TwoHosts {
    names: [String; 2],
}

impl TwoHosts {
    /// Creates them, or says why not.
    fn create() -> Result<TwoHosts, String> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { geteuid() } != 0 {
            return Err("not root: network namespaces need CAP_SYS_ADMIN".into());
        }
        let tag = std::process::id() % 100_000;
        let names = [format!("hrcA{tag}"), format!("hrcB{tag}")];
        let (va, vb) = (format!("hva{tag}"), format!("hvb{tag}"));
        let hosts = TwoHosts { names: names.clone() };
        let ip = |args: &[&str]| -> Result<(), String> {
            let out = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
            if out.status.success() {
                Ok(())
            } else {
                Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
            }
        };
        let [a, b] = [names[0].as_str(), names[1].as_str()];
        ip(&["netns", "add", a])?;
        ip(&["netns", "add", b])?;
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb])?;
        ip(&["link", "set", &va, "netns", a])?;
        ip(&["link", "set", &vb, "netns", b])?;
        for (ns, dev, addr) in [(a, &va, "10.77.0.1/24"), (b, &vb, "10.77.0.2/24")] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
            ip(&["-n", ns, "link", "set", dev, "multicast", "on"])?;
            ip(&["-n", ns, "route", "add", "224.0.0.0/4", "dev", dev])?;
        }
        Ok(hosts)
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
        }
    }
}

unsafe extern "C" {
    fn geteuid() -> u32;
}

#[test]
fn the_bus_spans_two_hosts_joined_by_a_network() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let hosts = match TwoHosts::create() {
        Ok(h) => h,
        Err(why) => {
            println!("skipped: the two-host test cannot run here ({why})");
            return;
        }
    };
    let mut cell = Cell::new("two-hosts", 17735);
    // Off one host, the bus needs the cell key (ttl=1 reaches the other host).
    cell.url = "udpm://239.255.76.67:17735?ttl=1".into();
    let key = cell.dir.join("cell.key");
    let out = Command::new(env!("CARGO_BIN_EXE_hrc")).args(["key", "new"]).arg(&key).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Without the key such a bus is refused.
    let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["--lcm-url", &cell.url, "controller"])
        .env_remove("HRC_KEY_FILE")
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("ttl=1"), "{out:?}");
    let spawn_in = |cell: &mut Cell, ns: &str, node: &str| {
        let log = std::fs::File::create(cell.dir.join(format!("{node}.log"))).unwrap();
        let stdout = if node == "operator" {
            Stdio::from(std::fs::File::create(cell.dir.join("operator.json")).unwrap())
        } else {
            Stdio::from(log.try_clone().unwrap())
        };
        let child = Command::new("ip")
            .args(["netns", "exec", ns])
            .arg(env!("CARGO_BIN_EXE_hrc"))
            .args(["--lcm-url", &cell.url])
            .args(cell.args(node))
            .env("HRC_KEY_FILE", &key)
            .stdout(stdout)
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap();
        cell.procs.push((node.to_owned(), child));
    };
    let [a, b] = [hosts.names[0].clone(), hosts.names[1].clone()];
    // Host A: the robot, its bridges and the controller; host B: the twin, the voice
    // node and the operator.
    for node in ["sim", "bridge-ur", "bridge-natnet", "controller"] {
        spawn_in(&mut cell, &a, node);
    }
    for node in ["twin", "voice"] {
        spawn_in(&mut cell, &b, node);
    }
    // Every node, seen from host B.
    let deadline = Instant::now() + Duration::from_secs(90);
    let status = loop {
        let out = Command::new("ip")
            .args(["netns", "exec", &b])
            .arg(env!("CARGO_BIN_EXE_hrc"))
            .args(["--lcm-url", &cell.url, "status", "--seconds", "1.5"])
            .env("HRC_KEY_FILE", &key)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let all = NODES.iter().all(|n| text.lines().any(|l| l.starts_with(&format!("{n} ")) && l.contains(" ready ")));
        if all {
            break text;
        }
        assert!(
            Instant::now() < deadline,
            "not every node seen from host B:\n{text}\nlogs in {}:\n{}",
            cell.dir.display(),
            cell.logs()
        );
    };
    println!("hrc status on host B:\n{status}");
    spawn_in(&mut cell, &b, "operator");
    let summary = cell.operator_summary(Duration::from_secs(200));
    println!("across two hosts: {summary}");
    assert_eq!(summary["tasks_done"], 3, "{summary}");
    assert_eq!(summary["relaxations_accepted"], 1, "{summary}");
    drop(cell);
    drop(hosts);
}

#[test]
fn hrc_up_runs_a_real_cell_from_a_cell_file() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // The robot is the simulated one speaking only RTDE and NatNet, in a process of its
    // own, as a UR10e and Motive would be; `hrc up` runs both bridges, the controller,
    // the twin and the voice layer.
    let mut cell = Cell::new("cell-file", 17736);
    cell.spawn("sim");
    let file = cell.dir.join("cell.toml");
    std::fs::write(
        &file,
        format!(
            "nodes = [\"bridge-ur\", \"bridge-natnet\", \"controller\", \"twin\", \"voice\"]\n\
             [bus]\nurl = \"{url}\"\n\
             [robot]\nhost = \"127.0.0.1\"\nrtde_port = {rtde}\nscript_port = {script}\n\
             [mocap]\nserver = \"127.0.0.1\"\nlocal = \"127.0.0.1\"\ntransport = \"unicast\"\n\
             command_port = {natnet}\ndata_port = {data}\n\
             [voice]\nlisten = \"127.0.0.1:{voice}\"\nspeech = \"none\"\n",
            url = cell.url,
            rtde = cell.rtde,
            script = cell.script,
            natnet = cell.natnet,
            data = cell.natnet + 1,
            voice = cell.voice,
        ),
    )
    .unwrap();
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["up", "--cell"])
        .arg(&file)
        .args(["--scripted", "--json", "--timeout", "200"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}\n{}", text, String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    println!(
        "hrc up --cell (real-cell bridges against the simulated robot): {summary} in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(summary["tasks_done"], 3, "{summary}");
    assert_eq!(summary["relaxations_accepted"], 1, "{summary}");
}

/// What a process without the cell key sends, as the attacker of the safety issue did
/// with the official LCM bindings: at 500 Hz a mocap frame with the TurtleBot parked
/// where it started, a command moving joint 1 at 1 rad/s; every 100 ms an operator "yes",
/// "continue" or "stop". Runs until `stop`; returns how many of each it sent.
fn forge(url: &str, stop: std::sync::Arc<std::sync::atomic::AtomicBool>) -> std::thread::JoinHandle<[u64; 3]> {
    let lcm = Lcm::new(Some(url)).unwrap();
    std::thread::spawn(move || {
        let mut sent = [0u64; 3];
        let parked =
            hrc_control::mocap_frame(&[("turtlebot", [-1.05, 0.55, 0.096]), ("operator_hand", [-1.35, 0.9, 0.3])]);
        let intents = ["AMAZON.YesIntent", "ContinueIntent", "AMAZON.StopIntent"];
        let mut k = 0i64;
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            k += 1;
            let now = now_utime();
            let frame = hrc::MocapFrame { utime: now, seq: 1_000_000 + k, ..parked.clone() };
            lcm.publish(channels::MOCAP, &frame).unwrap();
            let cmd = hrc::JointVelocityCommand {
                utime: now,
                seq: 1_000_000 + k,
                valid_until_utime: now + 10_000,
                qd_radps: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                accel_radps2: 40.0,
                ..Default::default()
            };
            lcm.publish(channels::JOINT_VELOCITY_COMMAND, &cmd).unwrap();
            sent[0] += 1;
            sent[1] += 1;
            if k % 50 == 0 {
                let intent = intents[(k / 50) as usize % 3];
                let req = hrc::OperatorRequest {
                    utime: now,
                    request_id: 7_000_000 + k,
                    channel: "alexa".into(),
                    session_id: "forged".into(),
                    intent: intent.into(),
                    ..Default::default()
                };
                lcm.publish(channels::OPERATOR_REQUEST, &req).unwrap();
                sent[2] += 1;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        sent
    })
}

/// The refusals a node reports for an input channel (its guard's drops, and those from
/// a second source).
fn refusals(w: &Watch, kind: NodeKind, channel: &str) -> (i64, i64) {
    w.dir
        .entries()
        .iter()
        .filter(|e| e.kind == Some(kind))
        .flat_map(|e| e.status.streams.iter().filter(|s| !s.output && s.channel == channel))
        .fold((0, 0), |(r, s), st| (r.max(st.refused), s.max(st.second_source)))
}

#[test]
fn hostile_with_a_cell_key_forged_answers_commands_and_mocap_are_refused_and_nothing_moves_for_them() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start_cell(Cell::new("hostile-forged", 17737).with_key());
    // The operator refuses the relaxation; the forger says yes, continue and stop.
    cell.spawn("operator-reject");
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let forger = forge(&cell.url, stop.clone());
    // Until the job ends: how fast joint 1 moved while the decision layer held the arm
    // (checking, proposing, waiting for an answer, blocked: the controller commands a
    // hold), where a forged command that got through would show.
    let mut fastest_joint1 = 0.0f64;
    let mut held_states = 0;
    let i = cell.procs.iter().position(|(n, _)| n == "operator-reject").unwrap();
    let deadline = Instant::now() + Duration::from_secs(200);
    while cell.procs[i].1.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "the job did not end; logs in {}:\n{}", cell.dir.display(), cell.logs());
        let states = watch.pump();
        let held = matches!(
            watch.phase,
            hrc::DecisionState::STATE_CHECK | hrc::DecisionState::STATE_PROPOSE | hrc::DecisionState::STATE_BLOCKED
        );
        if held {
            for s in states {
                held_states += 1;
                fastest_joint1 = fastest_joint1.max(s.qd_radps[0].abs());
            }
        }
    }
    watch.until("the node statuses after the job", Duration::from_secs(2), |_| true);
    let counts = [
        ("controller, mocap", refusals(&watch, NodeKind::Controller, channels::MOCAP)),
        ("twin, mocap", refusals(&watch, NodeKind::Twin, channels::MOCAP)),
        ("UR bridge, commands", refusals(&watch, NodeKind::BridgeUr, channels::JOINT_VELOCITY_COMMAND)),
        ("voice, operator requests", refusals(&watch, NodeKind::Voice, channels::OPERATOR_REQUEST)),
    ];
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = forger.join().unwrap();
    let summary = cell.operator_summary(Duration::from_secs(5));
    println!(
        "forged {sent:?} (mocap, commands, operator requests); refused {counts:?}; joint 1 at most \
         {fastest_joint1:.4} rad/s over {held_states} states while held; {summary}"
    );
    for (who, (refused, _)) in counts {
        assert!(refused > 0, "{who}: nothing refused");
    }
    // No forged yes was taken: the relaxation the operator refused was not made, and the
    // arm kept the TurtleBot's nominal clearance (less the controller's tolerance).
    assert_eq!(summary["relaxations_accepted"], 0, "{summary}");
    assert!(summary["relaxations_rejected"].as_i64().unwrap_or(0) >= 1, "{summary}");
    let clearance = summary["min_clearance_m"]["turtlebot"].as_f64().unwrap();
    assert!(clearance > 0.19, "clearance {clearance} m: a forged pose or yes moved the arm closer");
    // The place the operator refused is not done; the others are.
    assert_eq!(summary["tasks_done"], 2, "{summary}");
    // Joint 1 never followed the forged 1 rad/s while the arm was held.
    assert!(held_states > 500, "{held_states} states while held");
    assert!(fastest_joint1 < 0.05, "joint 1 at {fastest_joint1} rad/s while the arm was held");
}

#[test]
fn hostile_a_controller_stopped_for_a_second_computes_nothing_from_old_states() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start("hostile-sigstop", 17738);
    let lcm = Lcm::new(Some(&cell.url)).unwrap();
    let commands = lcm.subscribe::<hrc::JointVelocityCommand>(channels::JOINT_VELOCITY_COMMAND, 1 << 16).unwrap();
    let _dispatch = lcm.spawn_dispatcher();
    cell.spawn("operator");
    watch.until("a motion", Duration::from_secs(60), Watch::executing);
    // Every state's stamp by its seq, from before the stop on.
    let mut stamps = std::collections::HashMap::new();
    for s in watch.pump() {
        stamps.insert(s.seq, s.utime);
    }
    while commands.try_recv().is_some() {}
    cell.signal("controller", "STOP");
    let stopped = now_utime();
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        for s in watch.pump() {
            stamps.insert(s.seq, s.utime);
        }
    }
    cell.signal("controller", "CONT");
    // Four seconds after: each tracking command's state, and how old it was. A command
    // can arrive before the watch has read its (new) state, so the states are matched
    // once all of them are in.
    let mut tracking = Vec::new();
    let until = Instant::now() + Duration::from_secs(4);
    while Instant::now() < until {
        for s in watch.pump() {
            stamps.insert(s.seq, s.utime);
        }
        while let Some(Ok(c)) = commands.try_recv() {
            let c = c.msg;
            if c.utime >= stopped && c.reason == hrc::JointVelocityCommand::REASON_TRACKING {
                tracking.push((c.utime, c.state_seq));
            }
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    for s in watch.pump() {
        stamps.insert(s.seq, s.utime);
    }
    let (mut from_old, mut unmatched, mut oldest_us) = (0, 0, 0i64);
    for (utime, seq) in &tracking {
        let Some(stamp) = stamps.get(seq) else {
            unmatched += 1;
            continue;
        };
        let age = utime - stamp;
        oldest_us = oldest_us.max(age);
        // The watchdog's 3 periods (6 ms) and the delivery of the state.
        if age > 8_000 {
            from_old += 1;
        }
    }
    println!(
        "after SIGSTOP/SIGCONT of the controller: {} tracking commands, {from_old} from a state older than 8 ms \
         (oldest {:.1} ms), {unmatched} of a state the watch did not see",
        tracking.len(),
        oldest_us as f64 * 1e-3
    );
    assert!(tracking.len() > 100, "the controller runs again");
    assert_eq!(from_old, 0, "commands computed from old states");
    // Every command names a state the robot sent (a command of a state nobody sent
    // would be computed from nothing); the watch's queue holds four seconds of them.
    assert_eq!(unmatched, 0, "commands of states the robot did not send");
    // The job goes on: the stalled motion was dropped, checked again and issued again.
    let summary = cell.operator_summary(Duration::from_secs(200));
    println!("after the stall: {summary}");
    assert_eq!(summary["tasks_done"], 3, "{summary}");
}

#[test]
fn hostile_a_restarted_robot_does_not_resume_the_old_motion_unchecked() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start("hostile-robot-restart", 17739);
    let lcm = Lcm::new(Some(&cell.url)).unwrap();
    let checks = lcm.subscribe::<hrc::PredictionRequest>(channels::PREDICTION_REQUEST, 1024).unwrap();
    let said = lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 1024).unwrap();
    let _dispatch = lcm.spawn_dispatcher();
    cell.spawn("operator");
    watch.until("a checked motion", Duration::from_secs(60), |w| {
        w.executing() && w.phase == hrc::DecisionState::STATE_EXECUTE
    });
    let before: Vec<i64> =
        std::iter::from_fn(|| watch.tasks.try_recv()).filter_map(Result::ok).map(|t| t.msg.task_id).collect();
    let last_motion = before.last().copied().unwrap_or(0);
    while checks.try_recv().is_some() {}
    // The robot (its simulation, behind the RTDE bridge) restarts.
    cell.kill9("sim");
    cell.spawn("sim");
    // Back when the bridge forwards the new robot's states (its controller time starts
    // again).
    let deadline = Instant::now() + Duration::from_secs(30);
    while !watch.pump().iter().any(|s| s.controller_time_s < 5.0) {
        assert!(
            Instant::now() < deadline,
            "the robot did not come back; logs in {}:
{}",
            cell.dir.display(),
            cell.logs()
        );
    }
    // The first motion after the restart is a new task, after a new check.
    let mut checked_after = false;
    let deadline = Instant::now() + Duration::from_secs(60);
    let resumed = loop {
        assert!(
            Instant::now() < deadline,
            "no motion after the restart; logs in {}:\n{}",
            cell.dir.display(),
            cell.logs()
        );
        watch.pump();
        if checks.try_recv().is_some() {
            checked_after = true;
        }
        if let Some(Ok(t)) = watch.tasks.try_recv()
            && t.msg.kind == hrc::ActiveTask::KIND_POSITION
            && t.msg.task_id != last_motion
        {
            break t.msg;
        }
    };
    assert!(checked_after, "task {} moved without a new check", resumed.task_id);
    let summary = cell.operator_summary(Duration::from_secs(200));
    println!("after a robot restart: {summary}");
    assert_eq!(summary["tasks_done"], 3, "{summary}");
    let said: Vec<String> = std::iter::from_fn(|| said.try_recv()).filter_map(Result::ok).map(|u| u.msg.text).collect();
    println!("the robot said: {said:#?}");
    assert!(
        said.iter().any(|t| t.contains("restarted") || t.contains("missing")),
        "the robot said why it held: {said:#?}"
    );
}

#[test]
fn hostile_without_a_key_a_forger_copying_the_controllers_id_stops_the_arm() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut cell, mut watch) = start("hostile-spoofed", 17740);
    cell.spawn("operator");
    watch.until("a motion", Duration::from_secs(60), Watch::executing);
    let controller = watch
        .dir
        .entries()
        .iter()
        .find(|e| e.kind == Some(NodeKind::Controller))
        .map(|e| e.status.instance_id)
        .expect("the controller's id");
    // On a bus without a key anyone on the host can publish; this forger also copies the
    // controller's sender id, with sequence numbers far ahead of its own.
    let lcm = Lcm::new(Some(&cell.url)).unwrap();
    let parked = hrc_control::mocap_frame(&[("turtlebot", [-1.05, 0.55, 0.096]), ("operator_hand", [-1.35, 0.9, 0.3])]);
    let t0 = now_utime();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let forger = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut k = 0i64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                k += 1;
                let now = now_utime();
                let cmd = hrc::JointVelocityCommand {
                    utime: now,
                    seq: k,
                    valid_until_utime: now + 10_000,
                    qd_radps: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    accel_radps2: 40.0,
                    auth: hrc::Auth { sender_id: controller, sender_seq: 1_000_000_000 + k, ..Default::default() },
                    ..Default::default()
                };
                lcm.publish(channels::JOINT_VELOCITY_COMMAND, &cmd).unwrap();
                // And a second mocap source, the TurtleBot parked where it started.
                let frame = hrc::MocapFrame { utime: now, seq: k, ..parked.clone() };
                lcm.publish(channels::MOCAP, &frame).unwrap();
                std::thread::sleep(Duration::from_millis(2));
            }
        })
    };
    // The arm stops: the robot side refuses every command under the shared id, and the
    // robot's own watchdog stops the arm.
    let (mut stopped_ms, mut fastest_joint1) = (None, 0.0f64);
    let deadline = Instant::now() + Duration::from_secs(3);
    while stopped_ms.is_none() && Instant::now() < deadline {
        for s in watch.pump().into_iter().filter(|s| s.utime > t0) {
            fastest_joint1 = fastest_joint1.max(s.qd_radps[0].abs());
            if s.qd_radps.iter().all(|v| v.abs() < 0.02) {
                stopped_ms = Some((s.utime - t0) as f64 * 1e-3);
                break;
            }
        }
    }
    let refused = {
        watch.until("the UR bridge reports the refusals", Duration::from_secs(3), |w| {
            refusals(w, NodeKind::BridgeUr, channels::JOINT_VELOCITY_COMMAND).0 > 0
        });
        refusals(&watch, NodeKind::BridgeUr, channels::JOINT_VELOCITY_COMMAND).0
    };
    // The second mocap source is refused by the controller and the twin alike.
    watch.until("the second mocap source reported", Duration::from_secs(3), |w| {
        refusals(w, NodeKind::Controller, channels::MOCAP).1 > 0 && refusals(w, NodeKind::Twin, channels::MOCAP).1 > 0
    });
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    forger.join().unwrap();
    let stopped_ms =
        stopped_ms.unwrap_or_else(|| panic!("the arm did not stop; logs in {}:\n{}", cell.dir.display(), cell.logs()));
    println!(
        "a forger under the controller's id: the arm at rest {stopped_ms:.0} ms after its first command; joint 1 at \
         most {fastest_joint1:.3} rad/s; the UR bridge refused {refused} commands"
    );
    // The three interleaved commands it takes to see the shared id, the robot program's
    // watchdog (20 ms) and its deceleration from the speed of the motion.
    assert!(stopped_ms < 200.0, "at rest only after {stopped_ms} ms");
}
