//! The control layer's hot path: forward kinematics with the TCP Jacobian and every
//! capsule, one CBF-QP solve with each solver, and a whole controller tick (kinematics,
//! rows, solve, status) with each solver, side by side in one run.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_benchmarks::scenario;
use hrc_cbf::{Relaxation, TaskSpec};
use hrc_config::{CellConfig, SolverChoice, cbf_controller, solver_for, ur10e_model};
use hrc_control::ControllerNode;
use hrc_kinematics::KinematicsData;
use nalgebra::Point3;

fn kinematics(c: &mut Criterion) {
    let model = ur10e_model().expect("urdf");
    let mut data = KinematicsData::new(&model);
    let traj = scenario::trajectory(1000);
    let mut i = 0;
    c.bench_function("fk_jacobian_capsules", |b| {
        b.iter(|| {
            i = (i + 1) % traj.len();
            model.forward(black_box(&traj[i]), &mut data);
            black_box(data.jac_tcp[0])
        })
    });
}

fn qp_solve(c: &mut Criterion) {
    let cfg = CellConfig::default_cell().expect("valid");
    let mut ctl = cbf_controller(&cfg, ur10e_model().expect("urdf")).expect("params");
    let obstacles = scenario::obstacles(&cfg);
    let task = TaskSpec { goal_world_m: Some(Point3::from(scenario::GOAL)), speed_scale: 1.0 };
    // QPs along the approach, assembled once.
    let qps: Vec<hrc_cbf::Qp> = scenario::trajectory(2000)
        .iter()
        .step_by(10)
        .map(|q| {
            ctl.assemble(q, &task, &obstacles, Relaxation::Off);
            ctl.qp().clone()
        })
        .collect();
    let mut x = vec![0.0; 32];
    let mut g = c.benchmark_group("qp_solve");
    let mut fast = solver_for(SolverChoice::ActiveSet, &ctl);
    let mut i = 0;
    g.bench_function("active_set", |b| {
        b.iter(|| {
            i = (i + 1) % qps.len();
            fast.solve(black_box(&qps[i]), &mut x)
        })
    });
    let mut reference = solver_for(SolverChoice::Clarabel, &ctl);
    g.bench_function("clarabel", |b| {
        b.iter(|| {
            i = (i + 1) % qps.len();
            reference.solve(black_box(&qps[i]), &mut x)
        })
    });
    g.finish();
}

fn controller_tick(c: &mut Criterion) {
    let states = scenario::states(2000);
    let mut g = c.benchmark_group("controller_tick");
    for (name, solver) in [("active_set", SolverChoice::ActiveSet), ("clarabel", SolverChoice::Clarabel)] {
        let mut node =
            ControllerNode::new(CellConfig::default_cell().expect("valid"), ur10e_model().expect("urdf"), solver)
                .expect("node");
        node.on_task(&scenario::task()).expect("valid task");
        let (mut state, mut mocap) = (states[0].clone(), scenario::mocap());
        let mut k = 0;
        let mut now = 1_000_000i64;
        g.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                now += 2000;
                scenario::restamp(&mut state, &states[k % states.len()], k, now);
                scenario::restamp_mocap(&mut mocap, k, now);
                node.on_state(&state, now);
                node.on_mocap(&mocap, now);
                black_box(node.tick(now).0.qd_radps[0])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, kinematics, qp_solve, controller_tick);
criterion_main!(benches);
