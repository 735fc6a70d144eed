//! `hrc predict --render DIR`: the answer as text and the pictures as 1280×720 PNG files;
//! without an EGL driver the answer still prints and the missing driver is named; an
//! unknown camera is named with the scene's own.

use std::path::PathBuf;
use std::process::{Command, Output};

fn hrc(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hrc"));
    c.args(args).env_remove("HRC_KEY_FILE");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("hrc starts")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hrc-render-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Width and height from a PNG's signature and IHDR chunk.
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    let signature = b"\x89PNG\r\n\x1a\n";
    if bytes.len() < 24 || &bytes[..8] != signature || &bytes[12..16] != b"IHDR" {
        return None;
    }
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    Some((be(&bytes[16..20]), be(&bytes[20..24])))
}

#[test]
fn predict_renders_its_pictures_and_says_so() {
    let dir = tmp("blocked");
    let d = dir.to_str().expect("utf-8");
    let out =
        hrc(&["--lcm-url", "memq://", "predict", "--scenario", "paper_turtlebot_blocks_place", "--render", d], &[]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stderr}");
    assert!(stdout.contains("verdict    infeasible") && stdout.contains("option 1"), "{stdout}");
    let options = stdout.lines().filter(|l| l.starts_with("option ")).count();
    let said = format!("rendered   {} pictures and an animation of option 1 (", options + 3);
    assert!(stderr.contains(&said) && stderr.contains(&format!(" into {d} in ")), "{stderr}");
    let mut names = vec!["start".to_owned(), "nominal".to_owned(), "overview".to_owned()];
    names.extend((1..=options).map(|k| format!("alternative-{k}")));
    for n in names {
        let bytes = std::fs::read(dir.join(format!("{n}.png"))).unwrap_or_else(|e| panic!("{n}.png: {e}"));
        assert_eq!(png_size(&bytes), Some((1280, 720)), "{n}.png");
        // Compressed: a raw 1280×720 RGB picture is 2.7 MB.
        assert!(bytes.len() < 400_000, "{n}.png is {} bytes", bytes.len());
    }
    // The animation of the first option: an animated PNG (its acTL chunk before the
    // image data) with as many frames as it says, looping.
    let apng = std::fs::read(dir.join("animation.png")).expect("animation.png");
    assert_eq!(png_size(&apng), Some((1280, 720)));
    // Compressed too: raw, its frames would be 2.7 MB each.
    assert!(apng.len() < 4_000_000, "animation.png is {} bytes", apng.len());
    let at = apng.windows(4).position(|w| w == b"acTL").expect("an animation control chunk");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    let (frames, plays) = (be(&apng[at + 4..at + 8]), be(&apng[at + 8..at + 12]));
    assert!(stderr.contains(&format!("an animation of option 1 ({frames} frames)")), "{stderr}");
    assert!(frames >= 10 && plays == 0, "{frames} frames, {plays} plays");
    assert!(apng.windows(4).position(|w| w == b"IDAT").is_some_and(|i| i > at));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_egl_the_answer_still_prints_and_the_missing_driver_is_named() {
    let dir = tmp("no-egl");
    let d = dir.to_str().expect("utf-8");
    // glvnd finds no EGL vendor: no device, as on a machine without Mesa's EGL.
    let none = [("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent/egl-vendor.json")];
    let out = hrc(&["--lcm-url", "memq://", "predict", "--scenario", "free_path", "--render", d], &none);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stdout.contains("verdict    feasible"), "the prediction is printed: {stdout}");
    assert!(stderr.contains("no OpenGL context for headless rendering"), "{stderr}");
    assert!(stderr.contains("libegl-mesa0"), "{stderr}");
    assert!(!dir.exists(), "nothing is written");

    let out =
        hrc(&["--lcm-url", "memq://", "predict", "--scenario", "free_path", "--render", d, "--camera", "ceiling"], &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the scene has no camera named \"ceiling\" (it has: overview)"), "{stderr}");
}
