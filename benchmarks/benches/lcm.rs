//! LCM encoding and decoding of the fast messages, and a publish → receive round trip
//! through liblcm's in-process provider (`memq`). Network latency on loopback is measured
//! by `hrc bus-check`, which needs two instances.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_bus::Lcm;
use hrc_msgs::{Message, channels, hrc};

fn codec(c: &mut Criterion) {
    let state = hrc::Ur10eState { seq: 1, q_rad: [0.1; 6], ..Default::default() };
    let status = hrc_benchmarks::control_status();
    let frame = hrc_benchmarks::mocap_frame();
    let mut buf = Vec::with_capacity(4096);

    let mut g = c.benchmark_group("encode_into");
    g.bench_function("ur10e_state", |b| b.iter(|| black_box(&state).encode_into(&mut buf)));
    g.bench_function("control_status_27_rows", |b| b.iter(|| black_box(&status).encode_into(&mut buf)));
    g.bench_function("mocap_frame_2_bodies", |b| b.iter(|| black_box(&frame).encode_into(&mut buf)));
    g.finish();

    let state_bytes = state.encode().expect("encodes");
    let status_bytes = status.encode().expect("encodes");
    let frame_bytes = frame.encode().expect("encodes");
    let mut g = c.benchmark_group("decode");
    g.bench_function("ur10e_state", |b| b.iter(|| hrc::Ur10eState::decode(black_box(&state_bytes))));
    g.bench_function("control_status_27_rows", |b| b.iter(|| hrc::ControlStatus::decode(black_box(&status_bytes))));
    g.bench_function("mocap_frame_2_bodies", |b| b.iter(|| hrc::MocapFrame::decode(black_box(&frame_bytes))));
    g.finish();
}

fn memq_roundtrip(c: &mut Criterion) {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let sub = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 16).expect("subscribe");
    let state = hrc::Ur10eState { seq: 1, ..Default::default() };
    c.bench_function("memq_publish_handle_decode_ur10e_state", |b| {
        b.iter(|| {
            lcm.publish(channels::UR10E_STATE, &state).expect("publish");
            lcm.handle_timeout(Duration::from_millis(10)).expect("handle");
            black_box(sub.try_recv())
        })
    });
}

criterion_group!(benches, codec, memq_roundtrip);
criterion_main!(benches);
