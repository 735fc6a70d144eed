//! Pictures of the cell through MuJoCo's renderer, headless: what is drawn is in the
//! pixels, and a missing camera is named with the scene's own.

use hrc_config::HOME_Q_RAD;
use hrc_twin::Scene;
use hrc_twin::predictor::BodyState;
use hrc_twin::render::{CellRenderer, HEIGHT, Overlay, RenderError, Shell, WIDTH};

/// Pixels of `p` within `tol` of the colour `rgb`.
fn count(p: &hrc_twin::render::Picture, rgb: [u8; 3], tol: u8) -> usize {
    p.rgb.chunks_exact(3).filter(|c| (0..3).all(|i| c[i].abs_diff(rgb[i]) <= tol)).count()
}

fn renderer() -> CellRenderer {
    match CellRenderer::new(&Scene::Shipped, None) {
        Ok(r) => r,
        Err(e) => panic!("the shipped scene renders headless here (CI installs Mesa's EGL): {e}"),
    }
}

#[test]
fn a_picture_shows_the_cell_and_what_is_drawn_over_it() {
    let mut r = renderer();
    let bodies = [BodyState {
        name: "turtlebot".into(),
        position_m: [-0.6, -0.1, 0.096],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        velocity_mps: [0.0; 3],
    }];
    let plain = r.render(&HOME_Q_RAD, &bodies, &Overlay::default()).expect("render");
    assert_eq!((plain.width, plain.height, plain.rgb.len()), (WIDTH, HEIGHT, WIDTH * HEIGHT * 3));
    // Not blank: the table, the floor and the arm make many distinct colours.
    let mut colours: Vec<[u8; 3]> =
        plain.rgb.chunks_exact(3).map(|c| [c[0] & 0xf0, c[1] & 0xf0, c[2] & 0xf0]).collect();
    colours.sort_unstable();
    colours.dedup();
    assert!(colours.len() > 40, "{} colours", colours.len());
    // A path in pure red across the task area, and a marker in pure green.
    let path: Vec<[f64; 3]> =
        (0..=100).map(|k| [-0.3 - 0.006 * f64::from(k), -0.4 + 0.008 * f64::from(k), 0.15]).collect();
    let overlay = Overlay {
        paths: vec![(path, [1.0, 0.0, 0.0, 1.0])],
        markers: vec![([-0.9, 0.4, 0.15], [0.0, 1.0, 0.0, 1.0])],
        shells: Vec::new(),
    };
    let drawn = r.render(&HOME_Q_RAD, &bodies, &overlay).expect("render");
    let (red, green) = ([255, 0, 0], [0, 255, 0]);
    assert_eq!(count(&plain, red, 60), 0);
    assert!(count(&drawn, red, 90) > 500, "the path: {} red pixels", count(&drawn, red, 90));
    assert!(count(&drawn, green, 90) > 100, "the marker: {} green pixels", count(&drawn, green, 90));
    // The TurtleBot's clearance zone, translucent blue: the pixels around it change, and
    // the TurtleBot still shows through.
    let shell = Shell {
        shape: hrc_cbf::geometry::Shape::Sphere { center: [-0.6, -0.1, 0.096].into(), radius_m: 0.1 },
        clearance_m: 0.1,
        rgba: [0.1, 0.3, 1.0, 0.3],
    };
    let zoned = r.render(&HOME_Q_RAD, &bodies, &Overlay { shells: vec![shell], ..Overlay::default() }).expect("render");
    let changed = plain.rgb.chunks_exact(3).zip(zoned.rgb.chunks_exact(3)).filter(|(a, b)| a != b).count();
    assert!(changed > 2000, "{changed} pixels changed by the shell");
    let bluer = plain
        .rgb
        .chunks_exact(3)
        .zip(zoned.rgb.chunks_exact(3))
        .filter(|(a, b)| i16::from(b[2]) - i16::from(b[0]) > i16::from(a[2]) - i16::from(a[0]) + 20)
        .count();
    assert!(bluer * 2 > changed, "{bluer} of {changed} changed pixels are bluer");
    // The same state, the same picture.
    assert_eq!(r.render(&HOME_Q_RAD, &bodies, &Overlay::default()).expect("render"), plain);
}

#[test]
fn a_camera_the_scene_lacks_is_refused_with_the_names_it_has() {
    let e = CellRenderer::new(&Scene::Shipped, Some("ceiling")).expect_err("no such camera");
    assert!(matches!(e, RenderError::Camera { .. }), "{e}");
    let text = e.to_string();
    assert!(text.contains("\"ceiling\"") && text.contains("overview"), "{text}");
}

/// The pictures of the blocked place: one per rollout and the overview, each
/// alternative's path the one it verified, and a legend over the overview.
#[test]
fn a_prediction_is_pictured_start_nominal_each_alternative_and_an_overview() {
    use hrc_config::{CellConfig, SolverChoice, ur10e_model};
    use hrc_twin::predictor::Predictor;
    use hrc_twin::render::prediction_views;
    use hrc_twin::scenario::Scenario;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let name = "paper_turtlebot_blocks_place.toml";
    let text = std::fs::read_to_string(root.join("scenarios").join(name)).expect("scenario file");
    let sc = Scenario::from_toml(&text, name).expect("valid scenario");
    let mut cfg = CellConfig::default_cell().expect("valid");
    sc.apply_overrides(&mut cfg);
    let predictor = Predictor::new(&Scene::Shipped, cfg, ur10e_model().expect("urdf"), 2, SolverChoice::ActiveSet)
        .expect("predictor");
    let (snap, spec) = sc.to_request(&predictor, HOME_Q_RAD).expect("request");
    let p = predictor.predict(&snap, &spec).expect("predict");
    assert!(!p.feasible && p.alternatives.len() >= 2, "the blocked place has alternatives");
    for a in &p.alternatives {
        let traced = predictor.trace(&snap, &a.spec(&spec)).expect("trace");
        assert_eq!(traced.rollout.trajectory_hash, a.rollout.trajectory_hash, "the path drawn is the one verified");
    }
    let mut r = renderer();
    let views = prediction_views(&mut r, &predictor, &snap, &spec, &p).expect("views");
    let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
    let mut want = vec!["start".to_owned(), "nominal".to_owned()];
    want.extend((1..=p.alternatives.len()).map(|k| format!("alternative-{k}")));
    want.push("overview".into());
    assert_eq!(names, want);
    // The nominal path is drawn in red, the first alternative's in blue; the start has
    // neither. The overview has both, and its legend: a white box at the bottom left
    // with a swatch per path.
    let by = |n: &str| &views.iter().find(|v| v.name == n).expect("view").picture;
    let (red, blue) = ([230, 26, 13], [13, 89, 242]);
    assert_eq!(count(by("start"), red, 40), 0);
    assert!(count(by("nominal"), red, 60) > 200, "{}", count(by("nominal"), red, 60));
    assert!(count(by("alternative-1"), blue, 60) > 200, "{}", count(by("alternative-1"), blue, 60));
    let overview = by("overview");
    assert!(count(overview, red, 60) > 200 && count(overview, blue, 60) > 200);
    let legend_white = overview
        .rgb
        .chunks_exact(3)
        .enumerate()
        .filter(|(i, c)| i % WIDTH < 400 && i / WIDTH > HEIGHT - 150 && c.iter().all(|v| *v == 255))
        .count();
    assert!(legend_white > 20_000, "{legend_white} white legend pixels");

    // The animation follows the first option from the start to its end, a frame every
    // 0.2 s: its first frame is the start (without the zones' relaxation drawn
    // differently, the same arm), its last the option's end.
    let (frames, chosen) = hrc_twin::render::animation(&mut r, &predictor, &snap, &spec, &p).expect("animation");
    assert_eq!(chosen, "option 1");
    let a = &p.alternatives[0];
    let t_end = a.rollout.time_to_goal_s.expect("the option reaches the goal");
    let want = (t_end / hrc_twin::render::FRAME_S).floor() as usize + 1;
    assert!((want..=want + 1).contains(&frames.len()), "{} frames for {t_end} s", frames.len());
    assert!(frames.iter().all(|f| f.rgb.len() == WIDTH * HEIGHT * 3));
    assert_ne!(frames[0], frames[frames.len() - 1], "the arm moved");
    assert!(count(&frames[frames.len() - 1], blue, 60) > count(&frames[1], blue, 60), "the path grows");
}
