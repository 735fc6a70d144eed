//! `hrc anova` as a user runs it: the paper's Table I from its summary values, and clear
//! errors for bad input.

use std::process::Command;

fn hrc(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hrc")).args(args).output().expect("hrc runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn prints_the_papers_table_one() {
    let (ok, out, err) =
        hrc(&["anova", "--group", "one-way,12,1379,34.629", "--group", "bidirectional,12,1149,257.841"]);
    assert!(ok, "{err}");
    let between = out.lines().find(|l| l.starts_with("Between Groups")).expect("row");
    let cols: Vec<&str> = between.split_whitespace().collect();
    assert_eq!(&cols[2..], ["2204.167", "1", "2204.167", "15.073", "0.00080", "4.30095"], "{out}");
    assert!(out.contains("differ significantly"));
    let (ok, json, _) = hrc(&["anova", "--json", "--group", "a,12,1379,34.629", "--group", "b,12,1149,257.841"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&json).expect("JSON");
    assert!((v["f"].as_f64().expect("f") - 15.073).abs() < 5e-4);
}

#[test]
fn bad_input_gets_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("hrc-anova-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let csv = dir.join("runs.csv");
    std::fs::write(&csv, "seed,mode\n1,one-way\n").expect("write");
    let (ok, _, err) =
        hrc(&["anova", csv.to_str().expect("path"), "--group-column", "mode", "--value-column", "job_time_s"]);
    assert!(!ok && err.contains("missing column(s) \"job_time_s\""), "{err}");
    let (ok, _, err) = hrc(&["anova", "--group", "a,12,100,2", "--group", "b,12,100,0"]);
    assert!(!ok && err.contains("\"b\" has zero variance"), "{err}");
    let (ok, _, err) = hrc(&["anova", "--group", "a,1,100,2", "--group", "b,12,100,1"]);
    assert!(!ok && err.contains("each group needs at least 2"), "{err}");
    let (ok, _, err) = hrc(&["anova"]);
    assert!(!ok && err.contains("give a CSV file"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
