//! An episode's figure (`hrc validate --out`): the predicted and the recorded distance to
//! the goal over time, and below it the clearance to the objects, one colour per source,
//! the prediction dashed; the task, the verdicts and the tool-path error in the title.

use hrc_plot::{AXIS_RGB, Figure, GRID_RGB, Rgb, tick_step};

use crate::validate::{Episode, Outcome};

/// Figure size, px.
pub const WIDTH: u32 = 960;
/// Figure size, px.
pub const HEIGHT: u32 = 680;
const LEFT: f64 = 90.0;
const RIGHT: f64 = 30.0;
const TOP: f64 = 110.0;
const GAP: f64 = 70.0;
const BOTTOM: f64 = 60.0;

/// The prediction's colour.
pub const PREDICTED_RGB: Rgb = [0x1f, 0x77, 0xb4];
/// The recording's colour.
pub const RECORDED_RGB: Rgb = [0xd6, 0x27, 0x28];

fn verdict(o: &Outcome) -> String {
    match o.time_to_goal_s {
        Some(t) if o.reached => format!("reached in {t:.2} s"),
        _ => format!("not reached, {:.0} mm short", o.final_error_m * 1e3),
    }
}

/// One panel: axes, grid, tick labels, and the two series.
#[allow(clippy::too_many_arguments)]
fn panel(
    f: &mut Figure,
    top: f64,
    height: f64,
    t_max: f64,
    label: &str,
    predicted: &[(f64, f64)],
    recorded: &[(f64, f64)],
) {
    let width = f64::from(WIDTH) - LEFT - RIGHT;
    let finite = predicted.iter().chain(recorded).map(|p| p.1).filter(|v| v.is_finite());
    let v_max = finite.fold(0.0f64, f64::max).max(1e-3) * 1.1;
    let y_step = tick_step(v_max);
    let v_max = (v_max / y_step).ceil() * y_step;
    let x = |t: f64| LEFT + width * (t / t_max).clamp(0.0, 1.0);
    let y = |v: f64| top + height * (1.0 - (v / v_max).clamp(0.0, 1.0));
    let mut v = 0.0;
    while v <= v_max + 1e-9 {
        f.rect(LEFT, y(v), width, 1.0, GRID_RGB);
        f.text(LEFT - 80.0, y(v) - 7.0, format!("{v:.3}"), AXIS_RGB);
        v += y_step;
    }
    let t_step = tick_step(t_max);
    let mut t = 0.0;
    while t <= t_max + 1e-9 {
        f.text(x(t) - 10.0, top + height + 8.0, format!("{t:.1}"), AXIS_RGB);
        t += t_step;
    }
    f.rect(LEFT - 1.0, top, 1.0, height, AXIS_RGB);
    f.rect(LEFT - 1.0, top + height, width + 1.0, 1.0, AXIS_RGB);
    f.text(LEFT, top - 22.0, label, AXIS_RGB);
    let path = |s: &[(f64, f64)]| s.iter().map(|(t, v)| (x(*t), y(*v))).collect::<Vec<_>>();
    f.line(path(recorded), RECORDED_RGB, 2.0, None);
    f.line(path(predicted), PREDICTED_RGB, 2.0, Some((8.0, 5.0)));
}

/// The figure of one episode over `[0, horizon_s]`.
pub fn episode_figure(e: &Episode, horizon_s: f64) -> Figure {
    let mut f = Figure::new(WIDTH, HEIGHT);
    let t_end = e
        .actual_path
        .last()
        .map(|p| p.t_s)
        .into_iter()
        .chain(e.predicted_path.last().map(|p| p.t_s))
        .fold(0.1f64, f64::max)
        .min(horizon_s);
    let predicted = match &e.predicted {
        Ok(p) => format!("predicted {}", verdict(p)),
        Err(why) => format!("not predicted: {why}"),
    };
    f.text(
        LEFT,
        10.0,
        format!("task {} {}: {predicted}, recorded {}", e.task_id, e.label, verdict(&e.actual)),
        AXIS_RGB,
    );
    let rms = e.tcp_rms_error_m.map_or_else(String::new, |r| format!("tool path rms {:.1} mm", r * 1e3));
    f.text(LEFT, 30.0, rms, AXIS_RGB);
    let legend_y = 54.0;
    f.rect(LEFT, legend_y + 6.0, 24.0, 3.0, RECORDED_RGB);
    f.text(LEFT + 32.0, legend_y, "recorded", RECORDED_RGB);
    f.line(vec![(LEFT + 150.0, legend_y + 7.0), (LEFT + 174.0, legend_y + 7.0)], PREDICTED_RGB, 2.0, Some((8.0, 5.0)));
    f.text(LEFT + 182.0, legend_y, "predicted", PREDICTED_RGB);
    let h = (f64::from(HEIGHT) - TOP - GAP - BOTTOM) / 2.0;
    let pred_goal: Vec<(f64, f64)> = e.predicted_path.iter().map(|p| (p.t_s, p.goal_error_m)).collect();
    let rec_goal: Vec<(f64, f64)> = e.actual_path.iter().map(|p| (p.t_s, p.goal_error_m)).collect();
    panel(&mut f, TOP, h, t_end, "distance to the goal (m)", &pred_goal, &rec_goal);
    let pred_clear: Vec<(f64, f64)> = e.predicted_path.iter().map(|p| (p.t_s, p.object_distance_m)).collect();
    let rec_clear: Vec<(f64, f64)> = e.actual_path.iter().map(|p| (p.t_s, p.object_distance_m)).collect();
    panel(&mut f, TOP + h + GAP, h, t_end, "clearance to the objects (m)", &pred_clear, &rec_clear);
    f.text(f64::from(WIDTH) / 2.0 - 60.0, f64::from(HEIGHT) - 24.0, "time (s)", AXIS_RGB);
    f
}
