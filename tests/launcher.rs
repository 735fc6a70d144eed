//! The launcher `hrc`: without native libraries it says where it looked in a paragraph
//! (no loader error); `hrc setup --dir` installs the copies it carries; the engine then
//! runs on those copies from an empty directory, with the shipped scene, configuration
//! and scenarios. (`.ci/install-test` does the same on a `cargo install`ed binary with the
//! source tree out of reach.)

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hrc-launcher-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn hrc(cwd: &Path, native_dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(args)
        .current_dir(cwd)
        .env("HRC_NATIVE_DIR", native_dir)
        .env_remove("HRC_KEY_FILE")
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .expect("hrc starts")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn without_libraries_the_launcher_says_where_it_looked_and_what_to_run() {
    let empty = tmp("empty");
    let out = hrc(&empty, &empty.join("nothing-here"), &["up", "--scripted"]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.starts_with("error: hrc needs MuJoCo 3.17.0 (libmujoco.so.3.17.0) and LCM 1.5.3"), "{err}");
    assert!(err.contains(&format!("HRC_NATIVE_DIR: {} (no such directory)", empty.join("nothing-here").display())));
    assert!(err.contains("Run `hrc setup`"), "{err}");
    assert!(!err.contains("error while loading shared libraries"), "{err}");

    // A directory that is there but holds only part of an install is named with what lacks.
    std::fs::create_dir_all(empty.join("half/lib")).expect("dir");
    std::fs::write(empty.join("half/lib/libmujoco.so.3.17.0"), b"not a library").expect("file");
    let err = text(&hrc(&empty, &empty.join("half"), &["--version"]).stderr);
    assert!(err.contains("(no lib/liblcm.so.1.5.3)"), "{err}");
    let _ = std::fs::remove_dir_all(&empty);
}

#[test]
fn setup_installs_the_carried_libraries_and_the_engine_runs_on_them_from_anywhere() {
    let native = tmp("native");
    let cwd = tmp("cwd");
    let out = hrc(&cwd, &native, &["setup", "--dir", native.to_str().expect("utf-8")]);
    let said = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(said.starts_with(&format!("installed MuJoCo 3.17.0 and LCM 1.5.3 into {} (9 files", native.display())));
    assert!(said.contains("export HRC_NATIVE_DIR="), "{said}");
    for f in ["lib/libmujoco.so.3.17.0", "lib/liblcm.so.1.5.3", "lib/liblcm.so.1", "bin/lcm-gen", ".hrc-native"] {
        assert!(native.join(f).exists(), "{f}");
    }
    // The installed copies are the build's, byte for byte.
    let built = Path::new(hrc_native::MUJOCO_LIB_DIR).join("libmujoco.so.3.17.0");
    assert_eq!(std::fs::read(native.join("lib/libmujoco.so.3.17.0")).ok(), std::fs::read(built).ok());

    let out = hrc(&cwd, &native, &["--version"]);
    assert_eq!(text(&out.stdout).trim(), "hrc 0.1.0 (MuJoCo 3.17.0, LCM 1.5.3)", "{}", text(&out.stderr));

    // A shipped scenario by name, the shipped scene and configuration, in an empty directory.
    let out = hrc(&cwd, &native, &["--lcm-url", "memq://", "predict", "--scenario", "free_path", "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["feasible"], true, "{v}");
    // The phase breakdown: the nominal rollout's periods, two physics steps each.
    let periods = v["work"]["nominal"]["periods"].as_u64().expect("periods");
    assert!(periods > 100, "{v}");
    assert_eq!(v["work"]["verification"]["rollouts"], 0, "{v}");
    assert_eq!(v["work"]["nominal"]["physics_steps"].as_u64(), Some(2 * periods), "{v}");

    // The LCM tools come from the same directory: the engine saw HRC_NATIVE_DIR.
    let jar = cwd.join("types.jar");
    let out = hrc(&cwd, &native, &["spy", "--build-only", "--jar", jar.to_str().expect("utf-8")]);
    if Command::new("javac").arg("-version").output().is_ok() {
        assert!(out.status.success() && jar.is_file(), "{}", text(&out.stderr));
    }

    // A bad option of setup is a usage error.
    let out = hrc(&cwd, &native, &["setup", "--dri", "x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("unexpected argument '--dri'"));
    assert!(std::fs::read_dir(&cwd).expect("cwd").all(|e| e.is_ok_and(|e| e.file_name() == "types.jar")));
    let _ = std::fs::remove_dir_all(&native);
    let _ = std::fs::remove_dir_all(&cwd);
}
