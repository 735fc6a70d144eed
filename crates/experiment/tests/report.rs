//! The penalty, the per-run CSV, Table I from runs, and the chart files checked by an
//! independent reader (Python's zlib, binascii and xml.etree).

use hrc_experiment::chart::{BIDIRECTIONAL_RGB, Chart, HEIGHT, ONE_WAY_RGB, WIDTH};
use hrc_experiment::record::table_one;
use hrc_experiment::{Mode, RunRecord, apply_penalties, records_to_csv};

fn run(seed: u64, mode: Mode, measured: f64, times: &[Option<f64>]) -> RunRecord {
    RunRecord {
        seed,
        mode,
        measured_s: measured,
        tasks: times.len() as u32,
        tasks_completed: times.iter().filter(|t| t.is_some()).count() as u32,
        task_times_s: times.to_vec(),
        penalty_s: 0.0,
        relaxations_accepted: u32::from(mode == Mode::Bidirectional),
        min_clearance_m: 0.09,
        dialog_s: 4.5,
    }
}

#[test]
fn a_failed_task_is_charged_kappa_times_its_mean_time() {
    let mut runs = vec![
        run(1, Mode::OneWay, 80.0, &[Some(30.0), None, Some(28.0)]),
        run(2, Mode::Bidirectional, 95.0, &[Some(32.0), Some(40.0), Some(30.0)]),
        run(3, Mode::Bidirectional, 97.0, &[Some(31.0), Some(44.0), Some(29.0)]),
    ];
    let means = apply_penalties(&mut runs, 1.5).expect("valid");
    assert_eq!(means[1], Some(42.0));
    assert_eq!(runs[0].penalty_s, 1.5 * 42.0);
    assert_eq!(runs[0].job_time_s(), 80.0 + 63.0);
    assert_eq!(runs[1].penalty_s, 0.0);
    assert!(apply_penalties(&mut runs, -0.1).expect_err("κ < 0").to_string().contains("≥ 0"));
    let mut never = vec![run(1, Mode::OneWay, 80.0, &[Some(30.0), None])];
    assert!(
        apply_penalties(&mut never, 1.5)
            .expect_err("unknown t_m")
            .to_string()
            .contains("task 2 was completed by no run")
    );
}

#[test]
fn csv_and_table_one_from_runs() {
    let mut runs = Vec::new();
    for i in 0..4u64 {
        runs.push(run(i, Mode::OneWay, 110.0 + i as f64 * 3.0, &[Some(30.0)]));
        runs.push(run(i, Mode::Bidirectional, 95.0 + i as f64 * 5.0, &[Some(30.0)]));
    }
    let csv = records_to_csv(&runs);
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(
            "seed,mode,job_time_s,measured_s,penalty_s,tasks,tasks_completed,relaxations_accepted,min_clearance_m,dialog_s"
        )
    );
    assert_eq!(lines.next(), Some("0,one-way,110.000,110.000,0.000,1,1,0,0.0900,4.500"));
    assert_eq!(csv.lines().count(), 9);
    let t = table_one(&runs, 0.05).expect("valid");
    assert_eq!(t.groups[0].name, "one-way");
    assert_eq!((t.groups[0].count, t.groups[1].count), (4, 4));
    assert!((t.groups[0].average() - 114.5).abs() < 1e-12);
    assert!(table_one(&runs[..3], 0.05).expect_err("too few").to_string().contains("needs at least 2 per group"));
}

fn chart() -> Chart {
    Chart {
        title: "job time per participant".into(),
        one_way_s: vec![112.0, 118.0, 109.0, 121.0, 115.0],
        bidirectional_s: vec![90.0, 101.0, 88.0, 105.0, 95.0],
    }
}

#[test]
fn the_png_is_read_back_by_an_independent_decoder() {
    let c = chart();
    let png = c.png().expect("encodes");
    // Compressed: the raster is 1.5 MB of RGB, the flat chart a few kilobytes.
    println!("fig. 4 as PNG: {} bytes", png.len());
    assert!(png.len() < 64 * 1024, "{} bytes: the PNG is not compressed", png.len());
    let dir = std::env::temp_dir().join(format!("hrc-chart-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("chart.png");
    std::fs::write(&path, &png).expect("write");
    // Pixels to probe: the middle of the first bar of each mode, and each mean line.
    let bars = c.bars();
    let (red, blue) = (bars[0], bars[5]);
    let (m1, m2) = c.mean_lines_px();
    let probes = [
        ((red.x + red.w / 2.0) as usize, (red.y + red.h / 2.0) as usize),
        ((blue.x + blue.w / 2.0) as usize, (blue.y + blue.h / 2.0) as usize),
        (84, m1 as usize),
        (84, m2 as usize),
    ];
    let script = format!(
        r#"
import struct, zlib, binascii, sys
d = open(r"{}", "rb").read()
assert d[:8] == b"\x89PNG\r\n\x1a\n"
i, idat, w, h = 8, b"", 0, 0
while i < len(d):
    n, = struct.unpack(">I", d[i:i+4]); t = d[i+4:i+8]; body = d[i+8:i+8+n]
    crc, = struct.unpack(">I", d[i+8+n:i+12+n])
    assert binascii.crc32(t + body) & 0xffffffff == crc, t
    if t == b"IHDR": w, h, depth, ctype = struct.unpack(">IIBB", body[:10]); assert (depth, ctype) == (8, 2)
    if t == b"IDAT": idat += body
    i += 12 + n
raw = zlib.decompress(idat)
row = w * 3 + 1
assert len(raw) == row * h and all(raw[y * row] == 0 for y in range(h))
def px(x, y): o = y * row + 1 + x * 3; return raw[o:o+3].hex()
print(w, h, *[px(x, y) for x, y in {:?}])
"#,
        path.display(),
        probes
    );
    let out = std::process::Command::new("python3").arg("-c").arg(&script).output().expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fields: Vec<String> = String::from_utf8_lossy(&out.stdout).split_whitespace().map(str::to_owned).collect();
    let hex = |c: [u8; 3]| format!("{:02x}{:02x}{:02x}", c[0], c[1], c[2]);
    assert_eq!(fields[0], WIDTH.to_string());
    assert_eq!(fields[1], HEIGHT.to_string());
    assert_eq!(fields[2], hex(ONE_WAY_RGB), "the first one-way bar");
    assert_eq!(fields[3], hex(BIDIRECTIONAL_RGB), "the first bidirectional bar");
    assert_eq!(fields[4], hex(ONE_WAY_RGB), "the one-way mean line");
    assert_eq!(fields[5], hex(BIDIRECTIONAL_RGB), "the bidirectional mean line");
    assert!(m1 < m2, "the one-way mean is higher on the chart");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_svg_is_well_formed_with_one_bar_per_participant_and_mode() {
    let svg = chart().svg();
    let script = r##"
import sys, xml.etree.ElementTree as ET
root = ET.fromstring(sys.stdin.read())
ns = "{http://www.w3.org/2000/svg}"
fills = [r.get("fill") for r in root.iter(ns + "rect")]
dashed = [l.get("stroke") for l in root.iter(ns + "polyline") if l.get("stroke-dasharray")]
texts = [t.text for t in root.iter(ns + "text")]
print(fills.count("#d62728"), fills.count("#1f77b4"), len(dashed), "|".join(texts))
"##;
    let mut child = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3");
    std::io::Write::write_all(child.stdin.as_mut().expect("stdin"), svg.as_bytes()).expect("write");
    let out = child.wait_with_output().expect("done");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut it = text.split_whitespace();
    // 5 bars + 1 legend square per mode; two dashed mean lines.
    assert_eq!(it.next(), Some("6"));
    assert_eq!(it.next(), Some("6"));
    assert_eq!(it.next(), Some("2"));
    assert!(text.contains("one-way, mean 115.0") && text.contains("bidirectional, mean 95.8"), "{text}");
}
