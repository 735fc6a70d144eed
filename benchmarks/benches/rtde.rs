//! RTDE codec hot paths: decoding the project's 168-byte output data package
//! (`timestamp,actual_q,actual_qd,actual_TCP_pose,robot_mode,safety_mode,runtime_state`)
//! and encoding the 56-byte input package (`input_int_register_24`,
//! `input_double_register_24..29`), plus the bridge's 64-byte recipe (with the
//! acceleration register 30).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_rtde::{ControllerMessage, Framer, ProtocolVersion, Recipe, Sender, Value, script};

const OUTPUTS: [&str; 7] =
    ["timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "robot_mode", "safety_mode", "runtime_state"];

fn output_package(recipe: &Recipe) -> Vec<u8> {
    let values = [
        Value::Double(16854.192),
        Value::Vector6d([-1.6, -1.72, -2.2, -0.8, 1.59, -0.03]),
        Value::Vector6d([0.01, -0.02, 0.03, -0.04, 0.05, -0.06]),
        Value::Vector6d([0.45, -0.175, 0.6, 2.22, -2.22, 0.0]),
        Value::Int32(7),
        Value::Int32(1),
        Value::Uint32(2),
    ];
    let mut bytes = Vec::new();
    recipe.encode(&values, &mut bytes).expect("encodes");
    bytes
}

fn decode(c: &mut Criterion) {
    let recipe = Recipe::outputs(Some(1), &OUTPUTS).expect("recipe");
    let bytes = output_package(&recipe);
    assert_eq!(bytes.len(), 168);
    let mut values = Vec::with_capacity(recipe.len());
    let mut framer = Framer::new(Sender::Controller);
    framer.set_protocol_version(ProtocolVersion::V2);
    framer.set_data_len(Some(1), recipe.data_len());

    let mut g = c.benchmark_group("rtde_decode_168B_output");
    g.bench_function("recipe_decode_into", |b| {
        b.iter(|| {
            recipe.decode_into(black_box(&bytes[4..]), &mut values).expect("decodes");
            black_box(&values);
        })
    });
    g.bench_function("framer_and_decode_into", |b| {
        b.iter(|| {
            framer.push(black_box(&bytes));
            let frame = framer.next_frame().expect("frame").expect("complete");
            recipe.decode_into(&frame.payload[1..], &mut values).expect("decodes");
            black_box(&values);
        })
    });
    g.bench_function("framer_message_decode", |b| {
        b.iter(|| {
            framer.push(black_box(&bytes));
            let frame = framer.next_frame().expect("frame").expect("complete");
            let m = ControllerMessage::decode(frame.package_type, frame.payload, ProtocolVersion::V2).expect("message");
            let ControllerMessage::Data(raw) = m else { unreachable!("a data package") };
            black_box(recipe.decode(&raw.payload).expect("decodes"))
        })
    });
    g.finish();
}

fn encode(c: &mut Criterion) {
    let names56: Vec<String> = std::iter::once("input_int_register_24".to_owned())
        .chain((24..30).map(|i| format!("input_double_register_{i}")))
        .collect();
    let names56: Vec<&str> = names56.iter().map(String::as_str).collect();
    let recipe56 = Recipe::inputs(Some(2), &names56).expect("recipe");
    let mut values56 = vec![Value::Int32(1)];
    values56.extend([0.1, -0.2, 0.3, -0.4, 0.5, -0.6].map(Value::Double));
    let recipe64 = Recipe::inputs(Some(1), &script::INPUT_RECIPE).expect("recipe");
    let mut values64 = values56.clone();
    values64.push(Value::Double(1.5));
    let mut buf = Vec::with_capacity(128);

    let mut g = c.benchmark_group("rtde_encode_input");
    g.bench_function("56B_int24_double24_29", |b| {
        b.iter(|| {
            buf.clear();
            recipe56.encode(black_box(&values56), &mut buf).expect("encodes");
            black_box(&buf);
        })
    });
    g.bench_function("64B_bridge_recipe", |b| {
        b.iter(|| {
            buf.clear();
            recipe64.encode(black_box(&values64), &mut buf).expect("encodes");
            black_box(&buf);
        })
    });
    g.finish();
    buf.clear();
    recipe56.encode(&values56, &mut buf).expect("encodes");
    assert_eq!(buf.len(), 56);
}

criterion_group!(benches, decode, encode);
criterion_main!(benches);
