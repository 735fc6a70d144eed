//! Latency distribution of a whole controller tick (median and p99 over 20 000 ticks of
//! a real approach past the TurtleBot), both solvers side by side in one run. Criterion
//! reports central tendencies; the 500 Hz loop's budget is about the tail.
//!
//! Run: `cargo bench -p hrc-benchmarks --bench tick_latency`

use std::time::Instant;

use hrc_benchmarks::scenario;
use hrc_config::{CellConfig, SolverChoice, ur10e_model};
use hrc_control::ControllerNode;

fn main() {
    let states = scenario::states(5000);
    let frame = scenario::mocap();
    println!("controller tick over {} states, 20000 ticks each (µs)", states.len());
    println!("{:<12} {:>8} {:>8} {:>8} {:>8} {:>8}", "solver", "median", "p90", "p99", "max", "moving");
    for (name, solver) in [("active-set", SolverChoice::ActiveSet), ("clarabel", SolverChoice::Clarabel)] {
        let mut node =
            ControllerNode::new(CellConfig::default_cell().expect("valid"), ur10e_model().expect("urdf"), solver)
                .expect("node");
        node.on_task(&scenario::task()).expect("valid task");
        let mut samples = Vec::with_capacity(20_000);
        let (mut state, mut mocap) = (states[0].clone(), frame.clone());
        let mut now = 1_000_000i64;
        let mut moving = 0usize;
        for k in 0..21_000 {
            now += 2000;
            scenario::restamp(&mut state, &states[k % states.len()], k, now);
            scenario::restamp_mocap(&mut mocap, k, now);
            let t = Instant::now();
            node.on_state(&state, now);
            node.on_mocap(&mocap, now);
            let (cmd, _) = node.tick(now);
            let v = std::hint::black_box(cmd.qd_radps);
            if k >= 1000 {
                samples.push(t.elapsed().as_secs_f64() * 1e6);
                moving += usize::from(v.iter().any(|x| x.abs() > 1e-6));
            }
        }
        samples.sort_by(f64::total_cmp);
        let p = |q: f64| samples[((samples.len() - 1) as f64 * q) as usize];
        println!(
            "{name:<12} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>7.1}%",
            p(0.5),
            p(0.9),
            p(0.99),
            samples[samples.len() - 1],
            100.0 * moving as f64 / samples.len() as f64
        );
        // The ticks measured must be ones that solve the QP and move the arm, not the
        // stale-input path that commands zero without it.
        assert!(moving * 10 >= samples.len() * 9, "{name}: only {moving} of {} ticks commanded motion", samples.len());
    }
}
