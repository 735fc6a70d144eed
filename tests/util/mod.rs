//! Helpers shared by the integration tests.

#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

use hrc_native::LcmInstall;

/// The official LCM install and the Python types its lcm-gen made from our schemas.
pub struct LcmPaths {
    pub install: LcmInstall,
    pub python_types: PathBuf,
}

impl LcmPaths {
    pub fn get() -> &'static LcmPaths {
        static PATHS: OnceLock<LcmPaths> = OnceLock::new();
        PATHS.get_or_init(|| {
            let install = LcmInstall::locate().expect("LCM 1.5.3 provisioned by the build");
            let root = Path::new(env!("CARGO_MANIFEST_DIR"));
            let mut files: Vec<PathBuf> = Vec::new();
            for dir in [root.join("lcm-types"), root.join("lcm-types/conformance")] {
                for e in std::fs::read_dir(&dir).expect("lcm-types") {
                    let p = e.expect("entry").path();
                    if p.extension().is_some_and(|x| x == "lcm") {
                        files.push(p);
                    }
                }
            }
            let out = tempdir("pytypes");
            let status = Command::new(install.lcm_gen())
                .arg("--python")
                .arg("--ppath")
                .arg(&out)
                .args(&files)
                .status()
                .expect("run lcm-gen");
            assert!(status.success(), "lcm-gen --python failed");
            LcmPaths { install, python_types: out }
        })
    }
}

pub fn python() -> String {
    std::env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".into())
}

pub fn python_command(paths: &LcmPaths) -> Command {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/lcm_peer.py");
    let pythonpath = std::env::join_paths([paths.python_types.clone(), paths.install.python_path().to_path_buf()])
        .expect("PYTHONPATH");
    let mut c = Command::new(python());
    c.arg(script).env("PYTHONPATH", pythonpath).env("PYTHONIOENCODING", "utf-8");
    c
}

/// Runs the Python peer to completion and returns its standard output.
pub fn python_peer(paths: &LcmPaths, args: &[&str], stdin: Option<&str>) -> String {
    let mut child = python_command(paths)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the Python peer (HRC_PYTHON or python3)");
    let mut pipe = child.stdin.take().expect("piped");
    let input = stdin.unwrap_or("").to_owned();
    let writer = std::thread::spawn(move || {
        let _ = pipe.write_all(input.as_bytes());
    });
    let out = child.wait_with_output().expect("peer runs");
    let _ = writer.join();
    assert!(out.status.success(), "Python peer {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

pub fn tempdir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let p = std::env::temp_dir().join(format!("hrc-test-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&p).expect("temp dir");
    p
}

pub fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

pub fn unhex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex")).collect()
}

/// The official lcm-logger recording `url` (a `udpm://…?` URL) into `log`, flushing
/// every 10 ms, with a 4 MiB receive buffer (as far as the kernel's `rmem_max` allows,
/// which `.ci/run` raises) so that a burst of a lockstep run is not dropped; started and
/// given half a second to subscribe; stop it with [`interrupt`].
pub fn start_logger(url: &str, log: &Path) -> std::process::Child {
    let child = Command::new(LcmPaths::get().install.lcm_logger())
        .arg(format!("--lcm-url={url}&recv_buf_size=4194304"))
        .arg("--flush-interval=10")
        .arg("--force")
        .arg(log)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start lcm-logger");
    std::thread::sleep(std::time::Duration::from_millis(500));
    child
}

/// Sends SIGINT (as Ctrl-C would) and waits for the process.
pub fn interrupt(child: &mut std::process::Child) {
    let _ = Command::new("kill").arg("-INT").arg(child.id().to_string()).status();
    let _ = child.wait();
}
