//! NatNet decoding: one recorded Motive 2.1 / NatNet 3.0 frame (shared/data/natnet-v3, or
//! `$HRC_NATNET_DATA`; skipped with a message if absent) and an encoded NatNet 4.1 frame with
//! 10 rigid bodies, 20 labeled markers and the 4.1 byte counts.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_natnet::{FrameOfData, FrameParams, LabeledMarker, PrecisionTimestamp, RigidBody, Version};

fn recorded_frame() -> Option<Vec<u8>> {
    let dir = std::env::var_os("HRC_NATNET_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/natnet-v3"));
    let path = dir.join("mocapframe_packet_v3.bin");
    match std::fs::read(&path) {
        Ok(bytes) => Some(bytes),
        Err(e) => {
            eprintln!("skipped natnet/decode_recorded_3_0: {} ({e}; set HRC_NATNET_DATA)", path.display());
            None
        }
    }
}

fn frame_4_1() -> FrameOfData {
    FrameOfData {
        frame_number: 1234,
        rigid_bodies: (0..10)
            .map(|i| RigidBody {
                id: i + 1,
                position: [0.1 * i as f32, 1.0, -0.5],
                orientation: [0.0, 0.0, 0.0, 1.0],
                mean_error: 0.0002,
                params: RigidBody::TRACKING_VALID,
            })
            .collect(),
        labeled_markers: (0..20)
            .map(|i| LabeledMarker {
                id: ((i / 4 + 1) << 16) | (i % 4),
                position: [0.1, 0.2, 0.3],
                size: 0.014,
                params: 0x0A,
                residual: 0.0001,
            })
            .collect(),
        timestamp: 12.5,
        precision_timestamp: Some(PrecisionTimestamp { seconds: 1_700_000_000, fraction: 42 }),
        params: FrameParams(0),
        ..FrameOfData::default()
    }
}

fn decode(c: &mut Criterion) {
    let mut g = c.benchmark_group("natnet");
    if let Some(bytes) = recorded_frame() {
        g.bench_function("decode_recorded_3_0", |b| {
            b.iter(|| hrc_natnet::decode_frame(black_box(&bytes), Version::V3_0))
        });
    }
    let bytes = hrc_natnet::encode_frame(&frame_4_1(), Version::V4_1).expect("encodes");
    g.bench_function("decode_4_1_10_rigid_bodies", |b| {
        b.iter(|| hrc_natnet::decode_frame(black_box(&bytes), Version::V4_1))
    });
    g.bench_function("encode_4_1_10_rigid_bodies", |b| {
        let frame = frame_4_1();
        b.iter(|| hrc_natnet::encode_frame(black_box(&frame), Version::V4_1))
    });
    g.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);
