//! Time per picture of MuJoCo's headless renderer at 1280×720 (EGL; Mesa's software
//! device where there is no GPU): the bare cell, the cell with a tool path and clearance
//! zones drawn, and the PNG encoding of one picture; then the operator panel's live
//! frame, 640×360 with a proposal's path and the zones, rendered and encoded. Median and
//! p90 over 30 pictures each, after 3 unmeasured.
//!
//! Run: `cargo bench -p hrc-benchmarks --bench render`

use std::time::Instant;

use hrc_config::HOME_Q_RAD;
use hrc_twin::Scene;
use hrc_twin::predictor::BodyState;
use hrc_twin::render::{CellRenderer, Overlay, Shell};

fn summary(mut ms: Vec<f64>) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    (ms[ms.len() / 2], ms[(ms.len() - 1) * 9 / 10])
}

fn main() {
    let mut r = match CellRenderer::new(&Scene::Shipped, None) {
        Ok(r) => r,
        Err(e) => {
            println!("render: skipped, {e}");
            return;
        }
    };
    let bodies = [BodyState {
        name: "turtlebot".into(),
        position_m: [-0.6, -0.1, 0.096],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        velocity_mps: [0.0; 3],
    }];
    let path: Vec<[f64; 3]> =
        (0..2000).map(|k| [-0.3 - 0.0003 * f64::from(k), -0.4 + 0.0004 * f64::from(k), 0.15]).collect();
    let drawn = Overlay {
        paths: vec![(path.clone(), [1.0, 0.0, 0.0, 1.0])],
        markers: vec![([-0.9, 0.4, 0.15], [0.0, 1.0, 0.0, 1.0])],
        shells: vec![Shell {
            shape: hrc_cbf::geometry::Shape::Sphere { center: [-0.6, -0.1, 0.096].into(), radius_m: 0.1 },
            clearance_m: 0.2,
            rgba: [0.2, 0.5, 1.0, 0.22],
        }],
    };
    let mut big = drawn.clone();
    big.shells.push(Shell {
        shape: hrc_cbf::geometry::Shape::Sphere { center: [-1.35, 0.9, 0.3].into(), radius_m: 0.06 },
        clearance_m: 0.5,
        rgba: [1.0, 0.3, 0.2, 0.22],
    });
    println!("headless render, 1280x720 (ms)");
    println!("{:<24} {:>8} {:>8}", "picture", "median", "p90");
    let mut last = None;
    for (name, overlay) in
        [("bare cell", Overlay::default()), ("path, marker, zone", drawn), ("and the operator's zone", big)]
    {
        let mut ms = Vec::with_capacity(30);
        for k in 0..33 {
            let t = Instant::now();
            let p = r.render(&HOME_Q_RAD, &bodies, &overlay).expect("render");
            if k >= 3 {
                ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            last = Some(p);
        }
        let (median, p90) = summary(ms);
        println!("{name:<24} {median:>8.1} {p90:>8.1}");
    }
    let p = last.expect("a picture");
    let mut ms = Vec::with_capacity(30);
    let mut bytes = 0;
    for _ in 0..30 {
        let t = Instant::now();
        bytes = hrc_plot_encode(&p).len();
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let (median, p90) = summary(ms);
    println!("{:<24} {median:>8.1} {p90:>8.1}   ({bytes} bytes)", "PNG encoding");
    drop(r);
    panel_frame(&bodies, &path);
}

/// The panel's live frame as `hrc_panel`'s live view makes it: [`hrc_twin::render::live`]
/// at 640×360 with a proposal's path, the goal and every zone, then the PNG.
fn panel_frame(bodies: &[BodyState], path: &[[f64; 3]]) {
    let mut small = match CellRenderer::with_size(&Scene::Shipped, None, 640, 360, hrc_twin::render::Finish::Draft) {
        Ok(r) => r,
        Err(e) => {
            println!("panel frame: skipped, {e}");
            return;
        }
    };
    let cfg = hrc_config::CellConfig::default_cell().expect("configuration");
    let mut all = bodies.to_vec();
    all.push(BodyState {
        name: "operator_hand".into(),
        position_m: [-1.35, 0.9, 0.3],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        velocity_mps: [0.0; 3],
    });
    let snap = hrc_twin::predictor::Snapshot { q_rad: HOME_Q_RAD, qd_radps: [0.0; 6], bodies: all };
    let shown = hrc_twin::render::LiveOverlay {
        goal_m: Some([-0.9, 0.4, 0.15]),
        clearance_m: cfg.obstacles.iter().map(|o| o.clearance_m).collect(),
        path: path.to_vec(),
    };
    let (mut render_ms, mut encode_ms) = (Vec::with_capacity(30), Vec::with_capacity(30));
    let mut bytes = 0;
    for k in 0..33 {
        let t = Instant::now();
        let p = hrc_twin::render::live(&mut small, &cfg, &snap, &shown).expect("render");
        let rendered = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        bytes = hrc_plot_encode(&p).len();
        if k >= 3 {
            render_ms.push(rendered);
            encode_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    println!("panel live frame, 640x360 (ms)");
    let (median, p90) = summary(render_ms);
    println!("{:<24} {median:>8.1} {p90:>8.1}", "render");
    let (median, p90) = summary(encode_ms);
    println!("{:<24} {median:>8.1} {p90:>8.1}   ({bytes} bytes)", "PNG encoding");
}

fn hrc_plot_encode(p: &hrc_twin::render::Picture) -> Vec<u8> {
    hrc_plot::encode_rgb(p.width as u32, p.height as u32, &p.rgb).expect("encode")
}
