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
    let mocap = scenario::mocap();
    println!("controller tick over {} states, 20000 ticks each (µs)", states.len());
    println!("{:<12} {:>8} {:>8} {:>8} {:>8}", "solver", "median", "p90", "p99", "max");
    for (name, solver) in [("active-set", SolverChoice::ActiveSet), ("clarabel", SolverChoice::Clarabel)] {
        let mut node =
            ControllerNode::new(CellConfig::default_cell().expect("valid"), ur10e_model().expect("urdf"), solver)
                .expect("node");
        node.on_task(&scenario::task()).expect("valid task");
        let mut samples = Vec::with_capacity(20_000);
        let mut now = 0i64;
        for k in 0..21_000 {
            let s = &states[k % states.len()];
            now += 2000;
            let t = Instant::now();
            node.on_state(s, now);
            node.on_mocap(&mocap, now);
            let (cmd, _) = node.tick(now);
            std::hint::black_box(cmd.qd_radps[0]);
            if k >= 1000 {
                samples.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        samples.sort_by(f64::total_cmp);
        let p = |q: f64| samples[((samples.len() - 1) as f64 * q) as usize];
        println!("{name:<12} {:>8.2} {:>8.2} {:>8.2} {:>8.2}", p(0.5), p(0.9), p(0.99), samples[samples.len() - 1]);
    }
}
