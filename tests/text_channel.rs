//! The text channel against a running cell, as separate processes over udpm: `hrc up`
//! (verification on, waiting for an operator), `hrc say` and `hrc shell` with its input
//! piped, then Ctrl-C (SIGINT) ends `hrc up` with its job summary.

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const URL: &str = "udpm://239.255.76.67:17691?ttl=0";

fn hrc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hrc"));
    c.arg("--lcm-url").arg(URL);
    c
}

fn say(words: &str) -> (i32, String) {
    let out = hrc().arg("say").arg("--timeout").arg("3").arg(words).output().expect("hrc say runs");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned())
}

struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn say_and_shell_talk_to_a_running_cell() {
    let up = hrc()
        .args(["up", "--voice-listen", "127.0.0.1:0", "--speech", "none", "--skill-id", "amzn1.ask.skill.text-test"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("hrc up starts");
    let mut up = KillOnDrop(up);
    // Up when it answers.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut first = (3, String::new());
    while Instant::now() < deadline {
        first = say("what are you doing");
        if first.0 == 0 {
            break;
        }
    }
    assert_eq!(first, (0, "robot: The job has not started yet. Say: start the job.\n".to_owned()));
    assert_eq!(say("start the job").1, "robot: Starting the paper job: 3 tasks. First I go home.\n");
    assert_eq!(say("yes").1, "robot: I have not asked you anything, so there is nothing to agree to.\n");
    assert!(say("paint it blue").1.starts_with("robot: I did not understand \"paint it blue\""));

    let mut shell = hrc()
        .args(["shell", "--history", "none", "--timeout", "3"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("hrc shell starts");
    shell.stdin.take().expect("stdin").write_all(b"continue\nslower\nwhy\nstop\nexit\n").expect("typed");
    let out = shell.wait_with_output().expect("shell ends");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout} {}", String::from_utf8_lossy(&out.stderr));
    let replies: Vec<&str> = stdout.lines().filter(|l| l.starts_with("robot:")).collect();
    assert_eq!(replies.len(), 4, "{stdout}");
    assert_eq!(replies[0], "robot: OK, I will pick part 1.");
    assert_eq!(replies[1], "robot: Speed 80 percent.");
    assert_eq!(replies[3], "robot: Stopped.");

    // Ctrl-C: a graceful end with the job summary.
    let pid = up.0.id().to_string();
    let killed = Command::new("kill").args(["-INT", &pid]).status().expect("kill");
    assert!(killed.success());
    let start = Instant::now();
    loop {
        if let Some(status) = up.0.try_wait().expect("wait") {
            assert!(status.success(), "hrc up ended with {status}");
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "hrc up did not end after SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut summary = String::new();
    std::io::Read::read_to_string(up.0.stdout.as_mut().expect("stdout"), &mut summary).expect("read");
    assert!(summary.contains("job summary") && summary.contains("tasks done        0 of 3 (0 skipped)"), "{summary}");
}
