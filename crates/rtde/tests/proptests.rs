//! Property tests: random bytes never panic the framer or decoders; encode → frame →
//! decode round-trips for every message and for random recipes; chunking is invisible.

use hrc_rtde::{
    ClientMessage, ControllerMessage, ControllerVersion, DataType, Framer, MessageLevel, PackageType, ProtocolVersion,
    Recipe, Sender, SetupSlot, TextMessage, Value, split_package,
};
use proptest::prelude::*;

fn version() -> impl Strategy<Value = ProtocolVersion> {
    prop_oneof![Just(ProtocolVersion::V1), Just(ProtocolVersion::V2)]
}

fn data_type() -> impl Strategy<Value = DataType> {
    proptest::sample::select(DataType::ALL.to_vec())
}

fn f64_any() -> impl Strategy<Value = f64> {
    any::<u64>().prop_map(f64::from_bits)
}

fn value_of(t: DataType) -> BoxedStrategy<Value> {
    match t {
        DataType::Bool => any::<bool>().prop_map(Value::Bool).boxed(),
        DataType::Uint8 => any::<u8>().prop_map(Value::Uint8).boxed(),
        DataType::Uint32 => any::<u32>().prop_map(Value::Uint32).boxed(),
        DataType::Uint64 => any::<u64>().prop_map(Value::Uint64).boxed(),
        DataType::Int32 => any::<i32>().prop_map(Value::Int32).boxed(),
        DataType::Double => f64_any().prop_map(Value::Double).boxed(),
        DataType::Vector3d => proptest::array::uniform3(f64_any()).prop_map(Value::Vector3d).boxed(),
        DataType::Vector6d => proptest::array::uniform6(f64_any()).prop_map(Value::Vector6d).boxed(),
        DataType::Vector6Int32 => proptest::array::uniform6(any::<i32>()).prop_map(Value::Vector6Int32).boxed(),
        DataType::Vector6Uint32 => proptest::array::uniform6(any::<u32>()).prop_map(Value::Vector6Uint32).boxed(),
    }
}

fn values() -> impl Strategy<Value = Vec<Value>> {
    proptest::collection::vec(data_type().prop_flat_map(value_of), 0..20)
}

fn name() -> impl Strategy<Value = String> {
    "[a-zA-Z_][a-zA-Z0-9_]{0,30}"
}

fn text() -> impl Strategy<Value = TextMessage> {
    ("\\PC{0,60}", "[a-z]{0,10}", any::<u8>()).prop_map(|(message, source, level)| TextMessage {
        message,
        source,
        level: MessageLevel::from_byte(level),
    })
}

fn slot() -> impl Strategy<Value = SetupSlot> {
    prop_oneof![data_type().prop_map(SetupSlot::Type), Just(SetupSlot::NotFound), Just(SetupSlot::InUse)]
}

fn client_message() -> impl Strategy<Value = ClientMessage> {
    prop_oneof![
        any::<u16>().prop_map(ClientMessage::RequestProtocolVersion),
        Just(ClientMessage::GetUrControlVersion),
        (proptest::option::of(f64_any()), proptest::collection::vec(name(), 0..10))
            .prop_map(|(frequency, names)| ClientMessage::SetupOutputs { frequency, names }),
        proptest::collection::vec(name(), 0..10).prop_map(|names| ClientMessage::SetupInputs { names }),
        Just(ClientMessage::Start),
        Just(ClientMessage::Pause),
        text().prop_map(ClientMessage::Text),
    ]
}

fn controller_message() -> impl Strategy<Value = ControllerMessage> {
    prop_oneof![
        any::<bool>().prop_map(|accepted| ControllerMessage::ProtocolVersionReply { accepted }),
        any::<[u32; 4]>().prop_map(|[major, minor, bugfix, build]| ControllerMessage::UrControlVersion(
            ControllerVersion { major, minor, bugfix, build }
        )),
        (proptest::option::of(any::<u8>()), proptest::collection::vec(slot(), 0..10))
            .prop_map(|(recipe_id, slots)| ControllerMessage::SetupOutputsReply { recipe_id, slots }),
        (any::<u8>(), proptest::collection::vec(slot(), 0..10))
            .prop_map(|(recipe_id, slots)| ControllerMessage::SetupInputsReply { recipe_id, slots }),
        any::<bool>().prop_map(|accepted| ControllerMessage::StartReply { accepted }),
        any::<bool>().prop_map(|accepted| ControllerMessage::PauseReply { accepted }),
        text().prop_map(ControllerMessage::Text),
    ]
}

/// Feeds `bytes` to a framer in `chunks`-sized pieces and decodes everything it yields.
fn drain_all(sender: Sender, v: ProtocolVersion, bytes: &[u8], chunk: usize) -> usize {
    let mut f = Framer::new(sender);
    f.set_protocol_version(v);
    f.set_data_len(Some(1), 16);
    f.set_data_len(Some(0), 0);
    f.set_data_len(None, 8);
    let mut frames = 0;
    for piece in bytes.chunks(chunk.max(1)) {
        f.push(piece);
        loop {
            match f.next_frame() {
                Ok(None) => break,
                Ok(Some(frame)) => {
                    frames += 1;
                    let _ = ClientMessage::decode(frame.package_type, frame.payload, v);
                    let _ = ControllerMessage::decode(frame.package_type, frame.payload, v);
                    let r = Recipe::outputs(Some(1), &["timestamp", "speed_scaling"]).expect("recipe");
                    let _ = r.decode(frame.payload);
                }
                Err(e) => {
                    let _ = e.to_string();
                    if e.is_fatal() {
                        assert_eq!(f.buffered(), 0);
                        break;
                    }
                }
            }
        }
    }
    frames
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600), chunk in 1usize..64, v in version()) {
        drain_all(Sender::Client, v, &bytes, chunk);
        drain_all(Sender::Controller, v, &bytes, chunk);
        let _ = split_package(&bytes);
        for t in [b'V', b'v', b'M', b'U', b'O', b'I', b'S', b'P'] {
            let pt = PackageType::from_byte(t).expect("type");
            let _ = ClientMessage::decode(pt, &bytes, v);
            let _ = ControllerMessage::decode(pt, &bytes, v);
        }
    }

    #[test]
    fn plausible_headers_never_panic(
        packages in proptest::collection::vec(
            (proptest::sample::select(b"VvMUOISPx".to_vec()), proptest::collection::vec(any::<u8>(), 0..40)), 0..20),
        chunk in 1usize..32,
        v in version(),
    ) {
        // Well-formed sizes and real type bytes around random payloads exercise the decoders.
        let mut bytes = Vec::new();
        for (t, payload) in &packages {
            bytes.extend_from_slice(&((payload.len() + 3) as u16).to_be_bytes());
            bytes.push(*t);
            bytes.extend_from_slice(payload);
        }
        let n_client = drain_all(Sender::Client, v, &bytes, chunk);
        let n_ctrl = drain_all(Sender::Controller, v, &bytes, chunk);
        prop_assert!(n_client <= packages.len() && n_ctrl <= packages.len());
    }

    #[test]
    fn client_messages_round_trip(m in client_message(), v in version()) {
        let mut bytes = Vec::new();
        m.encode(v, &mut bytes).expect("valid names and short texts encode");
        let (t, p) = split_package(&bytes).expect("split");
        let mut f = Framer::new(Sender::Client);
        f.set_protocol_version(v);
        f.push(&bytes);
        let frame = f.next_frame().expect("frame").expect("complete");
        prop_assert_eq!((frame.package_type, frame.payload), (t, p));
        let back = ClientMessage::decode(t, p, v).expect("decode");
        // v1 drops the frequency and the text source; compare re-encodings.
        let mut again = Vec::new();
        back.encode(v, &mut again).expect("re-encode");
        prop_assert_eq!(&again, &bytes);
        if v == ProtocolVersion::V2 {
            if let ClientMessage::SetupOutputs { frequency: Some(f), .. } = &m {
                let ClientMessage::SetupOutputs { frequency: Some(g), .. } = back else {
                    panic!("not outputs")
                };
                prop_assert_eq!(f.to_bits(), g.to_bits());
            } else if !matches!(m, ClientMessage::SetupOutputs { frequency: None, .. }) {
                prop_assert_eq!(back, m);
            }
        }
    }

    #[test]
    fn controller_messages_round_trip(m in controller_message(), v in version()) {
        let mut bytes = Vec::new();
        m.encode(v, &mut bytes).expect("encode");
        let (t, p) = split_package(&bytes).expect("split");
        let back = ControllerMessage::decode(t, p, v).expect("decode");
        let mut again = Vec::new();
        back.encode(v, &mut again).expect("re-encode");
        prop_assert_eq!(&again, &bytes);
        // v2 sends a missing recipe id as 0; otherwise the message comes back unchanged.
        if v == ProtocolVersion::V2 && !matches!(m, ControllerMessage::SetupOutputsReply { recipe_id: None, .. }) {
            prop_assert_eq!(back, m);
        }
    }

    #[test]
    fn data_packages_round_trip_in_chunks(vals in values(), id in proptest::option::of(1u8..=255), chunk in 1usize..50) {
        let names: Vec<String> = (0..vals.len()).map(|i| format!("f{i}")).collect();
        let types: Vec<DataType> = vals.iter().map(Value::data_type).collect();
        let recipe = Recipe::new(id, names, types).expect("recipe");
        let mut bytes = Vec::new();
        recipe.encode(&vals, &mut bytes).expect("encode");
        prop_assert_eq!(bytes.len(), recipe.package_len());
        let v = if id.is_some() { ProtocolVersion::V2 } else { ProtocolVersion::V1 };
        // Three copies in a row, fed in chunks.
        let stream = [bytes.clone(), bytes.clone(), bytes.clone()].concat();
        let mut f = Framer::new(Sender::Controller);
        f.set_protocol_version(v);
        f.set_data_len(id, recipe.data_len());
        let mut n = 0;
        for piece in stream.chunks(chunk) {
            f.push(piece);
            while let Some(frame) = f.next_frame().expect("frame") {
                let ControllerMessage::Data(raw) = ControllerMessage::decode(frame.package_type, frame.payload, v).expect("decode") else {
                    panic!("not data")
                };
                prop_assert_eq!(raw.recipe_id, id);
                let back = recipe.decode(&raw.payload).expect("values");
                let mut again = Vec::new();
                recipe.encode(&back, &mut again).expect("re-encode");
                prop_assert_eq!(&again, &bytes);
                n += 1;
            }
        }
        prop_assert_eq!(n, 3);
    }
}
