//! The cost of authenticating what can move the arm (`hrc_bus::auth`): stamping a
//! message (sender, sequence, HMAC-SHA256 under the cell key) and checking one, per
//! message and for what the controller does in one 500 Hz tick (check one state, stamp
//! its command and its status). The encoded bytes are the ones the bus sends; nothing
//! is allocated per message (the MAC is computed on the stack, the encode buffer is
//! reused).

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_bus::auth::{CellKey, Guard, Signer};
use hrc_msgs::{Message, channels, hrc};

fn key() -> Arc<CellKey> {
    Arc::new(CellKey::from_bytes(&[7u8; 32]))
}

fn per_message(c: &mut Criterion) {
    let signer = Signer::new(42, Some(key()));
    let keyless = Signer::new(42, None);
    let cmd = hrc::JointVelocityCommand { seq: 1, qd_radps: [0.1; 6], ..Default::default() };
    let status = hrc_benchmarks::control_status();
    let mut cmd_bytes = cmd.encode().expect("encodes");
    let mut status_bytes = status.encode().expect("encodes");
    let mut g = c.benchmark_group("auth_stamp");
    g.bench_function("joint_velocity_command_keyless", |b| {
        b.iter(|| keyless.stamp(channels::JOINT_VELOCITY_COMMAND, black_box(&mut cmd_bytes)))
    });
    g.bench_function("joint_velocity_command_hmac", |b| {
        b.iter(|| signer.stamp(channels::JOINT_VELOCITY_COMMAND, black_box(&mut cmd_bytes)))
    });
    g.bench_function("control_status_27_rows_hmac", |b| {
        b.iter(|| signer.stamp(channels::CONTROL_STATUS, black_box(&mut status_bytes)))
    });
    g.finish();

    // A check needs a rising sequence: each iteration stamps the next one, so the
    // check alone is the difference to `auth_stamp`.
    let state = hrc::Ur10eState { seq: 1, q_rad: [0.1; 6], ..Default::default() };
    let mut state_bytes = state.encode().expect("encodes");
    let mut guard = Guard::new(Some(key())).one_source(300_000);
    let mut g = c.benchmark_group("auth_stamp_and_check");
    g.bench_function("ur10e_state_hmac", |b| {
        b.iter(|| {
            signer.stamp(channels::UR10E_STATE, &mut state_bytes);
            guard.check(channels::UR10E_STATE, black_box(&state_bytes), 0)
        })
    });
    let mut keyless_guard = Guard::new(None).one_source(300_000);
    g.bench_function("ur10e_state_keyless", |b| {
        b.iter(|| {
            keyless.stamp(channels::UR10E_STATE, &mut state_bytes);
            keyless_guard.check(channels::UR10E_STATE, black_box(&state_bytes), 0)
        })
    });
    g.finish();
    assert_eq!(guard.stats().bad_mac + guard.stats().replayed + guard.stats().unsigned, 0, "{:?}", guard.stats());
}

fn per_tick(c: &mut Criterion) {
    // The bridge stamps the state; the controller checks it and stamps its command and
    // its status (the mocap frames, 120 Hz, add a check every fourth tick).
    let bridge = Signer::new(1, Some(key()));
    let controller = Signer::new(2, Some(key()));
    let mut guard = Guard::new(Some(key())).one_source(300_000);
    let mut state = hrc::Ur10eState { seq: 1, q_rad: [0.1; 6], ..Default::default() }.encode().expect("e");
    let mut cmd = hrc::JointVelocityCommand { seq: 1, ..Default::default() }.encode().expect("e");
    let mut status = hrc_benchmarks::control_status().encode().expect("e");
    c.bench_function("auth_controller_tick_check_state_stamp_command_and_status", |b| {
        b.iter(|| {
            bridge.stamp(channels::UR10E_STATE, &mut state);
            let ok = guard.check(channels::UR10E_STATE, &state, 0).is_ok();
            controller.stamp(channels::JOINT_VELOCITY_COMMAND, &mut cmd);
            controller.stamp(channels::CONTROL_STATUS, &mut status);
            black_box(ok)
        })
    });
}

criterion_group!(benches, per_message, per_tick);
criterion_main!(benches);
