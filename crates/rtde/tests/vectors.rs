//! UR client library (URCL) byte vectors (UR's Universal_Robots_Client_Library tests), the two defective ones, the
//! project's derived recipe sizes, and framing edge cases.

use hrc_rtde::{
    ClientMessage, CodecError, ControllerMessage, ControllerVersion, DataType, Framer, PackageType, ProtocolVersion,
    Recipe, Sender, SetupSlot, Value, split_package,
};

const V1: ProtocolVersion = ProtocolVersion::V1;
const V2: ProtocolVersion = ProtocolVersion::V2;

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("test hex")).collect()
}

fn cat(a: &[u8], b: &[u8]) -> Vec<u8> {
    [a, b].concat()
}

fn enc_client(m: &ClientMessage, v: ProtocolVersion) -> Vec<u8> {
    let mut out = Vec::new();
    m.encode(v, &mut out).expect("encode");
    out
}

fn enc_ctrl(m: &ControllerMessage, v: ProtocolVersion) -> Vec<u8> {
    let mut out = Vec::new();
    m.encode(v, &mut out).expect("encode");
    out
}

fn dec_client(bytes: &[u8], v: ProtocolVersion) -> ClientMessage {
    let (t, p) = split_package(bytes).expect("split");
    // The framer must agree with split_package.
    let mut f = Framer::new(Sender::Client);
    f.set_protocol_version(v);
    if t == PackageType::DataPackage {
        // Register the recipe the package claims, so that only the framing is tested.
        let id = if v == V2 { p.first().copied() } else { None };
        f.set_data_len(id, p.len() - usize::from(id.is_some()));
    }
    f.push(bytes);
    let frame = f.next_frame().expect("frame").expect("complete");
    assert_eq!((frame.package_type, frame.payload), (t, p));
    ClientMessage::decode(t, p, v).expect("decode")
}

fn dec_ctrl(bytes: &[u8], v: ProtocolVersion) -> ControllerMessage {
    let (t, p) = split_package(bytes).expect("split");
    ControllerMessage::decode(t, p, v).expect("decode")
}

/// Encodes, compares with the vector, decodes the vector back to the same message.
fn client_vector(m: ClientMessage, v: ProtocolVersion, bytes: &[u8]) {
    assert_eq!(enc_client(&m, v), bytes, "{m:?}");
    assert_eq!(dec_client(bytes, v), m);
}

fn ctrl_vector(m: ControllerMessage, v: ProtocolVersion, bytes: &[u8]) {
    assert_eq!(enc_ctrl(&m, v), bytes, "{m:?}");
    assert_eq!(dec_ctrl(bytes, v), m);
}

#[test]
fn request_protocol_version_v2_and_v1() {
    client_vector(ClientMessage::RequestProtocolVersion(2), V2, &hex("00 05 56 00 02"));
    client_vector(ClientMessage::RequestProtocolVersion(1), V1, &hex("00 05 56 00 01"));
}

#[test]
fn protocol_version_accepted_reply() {
    ctrl_vector(ControllerMessage::ProtocolVersionReply { accepted: true }, V2, &hex("00 04 56 01"));
}

#[test]
fn get_urcontrol_version_request() {
    client_vector(ClientMessage::GetUrControlVersion, V2, &hex("00 03 76"));
}

#[test]
fn urcontrol_version_replies() {
    let v = ControllerVersion { major: 5, minor: 8, bugfix: 0, build: 0 };
    ctrl_vector(ControllerMessage::UrControlVersion(v), V2, &hex("00 13 76 00000005 00000008 00000000 00000000"));
    let payload = hex("00000005 0000000c 00000002 00000000");
    let m = ControllerMessage::decode(PackageType::GetUrControlVersion, &payload, V2).expect("decode");
    assert_eq!(m, ControllerMessage::UrControlVersion(ControllerVersion { major: 5, minor: 12, bugfix: 2, build: 0 }));
}

#[test]
fn setup_outputs_request_v2_and_v1() {
    let names = vec!["actual_q".to_owned(), "actual_qd".to_owned()];
    let v2 = cat(&hex("00 1d 4f 40 7f 40 00 00 00 00 00"), b"actual_q,actual_qd");
    assert_eq!(v2.len(), 29);
    client_vector(ClientMessage::SetupOutputs { frequency: Some(500.0), names: names.clone() }, V2, &v2);
    let v1 = cat(&hex("00 15 4f"), b"actual_q,actual_qd");
    assert_eq!(v1.len(), 21);
    client_vector(ClientMessage::SetupOutputs { frequency: None, names }, V1, &v1);
}

#[test]
fn setup_outputs_accepted_and_rejected_payloads() {
    let ok = cat(&[0x01], b"DOUBLE,VECTOR6D");
    let m = ControllerMessage::decode(PackageType::SetupOutputs, &ok, V2).expect("decode");
    let slots = vec![SetupSlot::Type(DataType::Double), SetupSlot::Type(DataType::Vector6d)];
    assert_eq!(m, ControllerMessage::SetupOutputsReply { recipe_id: Some(1), slots: slots.clone() });
    let names = ["timestamp".to_owned(), "actual_q".to_owned()];
    let recipe = Recipe::from_setup_reply(Some(1), &names, &slots).expect("recipe");
    assert_eq!(recipe.types(), &[DataType::Double, DataType::Vector6d]);
    assert_eq!(recipe.data_len(), 56);

    let rejected = cat(&[0x00], b"NOT_FOUND,VECTOR6D");
    let m = ControllerMessage::decode(PackageType::SetupOutputs, &rejected, V2).expect("decode");
    let ControllerMessage::SetupOutputsReply { recipe_id: Some(0), slots } = m else {
        panic!("not an output setup reply: {m:?}");
    };
    assert_eq!(slots, vec![SetupSlot::NotFound, SetupSlot::Type(DataType::Vector6d)]);
    let names = ["no_such_variable".to_owned(), "actual_q".to_owned()];
    assert_eq!(
        Recipe::from_setup_reply(Some(0), &names, &slots),
        Err(CodecError::NotFound("no_such_variable".to_owned()))
    );
}

#[test]
fn setup_inputs_request_and_replies() {
    let req = cat(&hex("00 2a 49"), b"speed_slider_mask,speed_slider_fraction");
    assert_eq!(req.len(), 42);
    let names = vec!["speed_slider_mask".to_owned(), "speed_slider_fraction".to_owned()];
    client_vector(ClientMessage::SetupInputs { names: names.clone() }, V2, &req);

    let accepted = cat(&hex("00 11 49 01"), b"UINT32,DOUBLE");
    ctrl_vector(
        ControllerMessage::SetupInputsReply {
            recipe_id: 1,
            slots: vec![SetupSlot::Type(DataType::Uint32), SetupSlot::Type(DataType::Double)],
        },
        V2,
        &accepted,
    );

    let rejected = cat(&[0x00], b"IN_USE,IN_USE");
    let m = ControllerMessage::decode(PackageType::SetupInputs, &rejected, V2).expect("decode");
    let ControllerMessage::SetupInputsReply { recipe_id: 0, slots } = m else {
        panic!("not an input setup reply: {m:?}");
    };
    assert_eq!(slots, vec![SetupSlot::InUse, SetupSlot::InUse]);
    assert_eq!(
        Recipe::from_setup_reply(Some(0), &names, &slots),
        Err(CodecError::InUse("speed_slider_mask".to_owned()))
    );
}

#[test]
fn start_and_pause_requests_and_replies() {
    client_vector(ClientMessage::Start, V2, &hex("00 03 53"));
    client_vector(ClientMessage::Pause, V2, &hex("00 03 50"));
    ctrl_vector(ControllerMessage::StartReply { accepted: true }, V2, &hex("00 04 53 01"));
    ctrl_vector(ControllerMessage::PauseReply { accepted: true }, V2, &hex("00 04 50 01"));
}

#[test]
fn input_data_package_speed_slider_mask() {
    let bytes = hex("00 08 55 01 00 00 00 01");
    let recipe = Recipe::inputs(Some(1), &["speed_slider_mask"]).expect("recipe");
    let mut out = Vec::new();
    recipe.encode(&[Value::Uint32(1)], &mut out).expect("encode");
    assert_eq!(out, bytes);
    let ClientMessage::Data(raw) = dec_client(&bytes, V2) else { panic!("not data") };
    assert_eq!(raw.recipe_id, Some(1));
    assert_eq!(recipe.decode(&raw.payload).expect("values"), vec![Value::Uint32(1)]);
}

#[test]
fn output_data_package_timestamp_and_speed_fraction() {
    let bytes = hex("00 14 55 01 40d0070d2f1a9fbe 3ff0000000000000");
    let recipe = Recipe::outputs(Some(1), &["timestamp", "target_speed_fraction"]).expect("recipe");
    assert_eq!(recipe.package_len(), bytes.len());
    let mut f = Framer::new(Sender::Controller);
    f.set_protocol_version(V2);
    f.set_data_len(Some(1), recipe.data_len());
    f.push(&bytes);
    let frame = f.next_frame().expect("frame").expect("complete");
    let ControllerMessage::Data(raw) =
        ControllerMessage::decode(frame.package_type, frame.payload, V2).expect("decode")
    else {
        panic!("not data")
    };
    let values = recipe.decode(&raw.payload).expect("values");
    assert_eq!(values, vec![Value::Double(16412.206), Value::Double(1.0)]);
    let mut out = Vec::new();
    recipe.encode(&values, &mut out).expect("encode");
    assert_eq!(out, bytes);
}

#[test]
fn output_payload_timestamp_and_actual_q() {
    let payload = hex("01 40d0758c49ba5e35 bff99c77d110b460 bffba233d110b460 c0019fbe68885a30 bfe9db22a22168c0 \
         3ff98587a0000000 bf9fbe74442d1800");
    assert_eq!(payload.len(), 57);
    let recipe = Recipe::outputs(Some(1), &["timestamp", "actual_q"]).expect("recipe");
    let ControllerMessage::Data(raw) =
        ControllerMessage::decode(PackageType::DataPackage, &payload, V2).expect("decode")
    else {
        panic!("not data")
    };
    assert_eq!(raw.recipe_id, Some(1));
    let values = recipe.decode(&raw.payload).expect("values");
    assert_eq!(values[0], Value::Double(16854.192));
    let q = values[1].as_vector6d().expect("vector6d");
    let expected = [-1.6007002, -1.7271002, -2.2029999, -0.8079999, 1.5951000, -0.0310000];
    for (a, b) in q.iter().zip(expected) {
        assert!((a - b).abs() < 1e-7, "{a} vs {b}");
    }
    let mut out = Vec::new();
    recipe.encode(&values, &mut out).expect("encode");
    assert_eq!(&out[3..], &payload[..]);
}

/// URCL `test_rtde_parser.cpp` `control_package_setup_outputs`: size field 0x0011 but
/// 19 bytes. Rejected as a whole; framed, it splits into a 17-byte package whose type
/// list ends in "VECTOR" (not a type) and 2 stray bytes whose size field is too large.
#[test]
fn defective_setup_outputs_vector_is_rejected() {
    let bytes = cat(&hex("00 11 4f 01"), b"DOUBLE,VECTOR6D");
    assert_eq!(bytes.len(), 19);
    assert_eq!(
        split_package(&bytes),
        Err(CodecError::SizeMismatch { what: "package size field", expected: 19, actual: 17 })
    );
    let mut f = Framer::new(Sender::Controller);
    f.set_protocol_version(V2);
    f.push(&bytes);
    let frame = f.next_frame().expect("frame").expect("17 bytes");
    assert_eq!(frame.payload.len(), 14);
    assert_eq!(
        ControllerMessage::decode(frame.package_type, frame.payload, V2),
        Err(CodecError::UnknownTypeName("VECTOR".to_owned()))
    );
    let err = f.next_frame().expect_err("stray bytes");
    assert_eq!(err, CodecError::TooLarge { size: 0x3644, max: hrc_rtde::DEFAULT_MAX_PACKAGE_LEN });
    assert!(err.is_fatal());
    // The corrected vector (size 0x13) is the accepted reply.
    let mut fixed = bytes.clone();
    fixed[1] = 0x13;
    assert_eq!(
        dec_ctrl(&fixed, V2),
        ControllerMessage::SetupOutputsReply {
            recipe_id: Some(1),
            slots: vec![SetupSlot::Type(DataType::Double), SetupSlot::Type(DataType::Vector6d)],
        }
    );
}

/// URCL's "robot_status_bits" data vector carries 8 bytes more than its recipe (one
/// UINT32) needs: whether the size field counts them or not, the framer detects it.
#[test]
fn defective_robot_status_bits_vector_is_detected() {
    let recipe = Recipe::outputs(Some(1), &["robot_status_bits"]).expect("recipe");
    assert_eq!(recipe.package_len(), 8);
    let mut f = Framer::new(Sender::Controller);
    f.set_protocol_version(V2);
    f.set_data_len(Some(1), recipe.data_len());

    // Size field counting the extra bytes: the package disagrees with its recipe.
    f.push(&hex("00 10 55 01 00000003 0000000000000000"));
    assert_eq!(f.next_frame(), Err(CodecError::SizeMismatch { what: "data package", expected: 5, actual: 13 }));
    assert_eq!(f.buffered(), 0, "the bad package is consumed");

    // Size field right, 8 bytes trailing: the trailing bytes are not a package.
    f.push(&hex("00 08 55 01 00000003 0000000000000000"));
    let frame = f.next_frame().expect("frame").expect("complete");
    let ControllerMessage::Data(raw) =
        ControllerMessage::decode(frame.package_type, frame.payload, V2).expect("decode")
    else {
        panic!("not data")
    };
    assert_eq!(recipe.decode(&raw.payload).expect("values"), vec![Value::Uint32(3)]);
    let err = f.next_frame().expect_err("trailing zeros");
    assert_eq!(err, CodecError::BadSize { size: 0 });
    assert!(err.is_fatal());
}

/// URCL `test_to_string`, `test_buffer_too_short`, `test_buffer_too_long`.
#[test]
fn urcl_parser_edge_cases() {
    let unknown = hex("00 05 02 00 00");
    assert_eq!(split_package(&unknown), Err(CodecError::UnknownType(2)));
    let mut f = Framer::new(Sender::Controller);
    f.push(&unknown);
    assert_eq!(f.next_frame(), Err(CodecError::UnknownType(2)));
    assert_eq!(f.buffered(), 0);

    let short = hex("00 06 02 00 00");
    assert!(split_package(&short).is_err());
    let mut f = Framer::new(Sender::Controller);
    f.push(&short);
    assert_eq!(f.next_frame(), Ok(None), "waits for the sixth byte");

    let long = hex("00 04 56 01 02 01 02");
    assert!(split_package(&long).is_err());
    let mut f = Framer::new(Sender::Controller);
    f.push(&long);
    let frame = f.next_frame().expect("frame").expect("V reply");
    assert_eq!(frame.package_type, PackageType::RequestProtocolVersion);
    assert_eq!(f.next_frame(), Ok(None), "0x0201-byte package still incomplete");
}

#[test]
fn wrong_sized_fixed_packages_are_rejected_by_the_framer() {
    let mut f = Framer::new(Sender::Controller);
    f.push(&hex("00 05 56 01 00")); // V reply must be 1 byte
    f.push(&hex("00 12 76 00000005 00000008 00000000 000000")); // v reply must be 16
    f.push(&hex("00 04 56 01"));
    assert!(matches!(f.next_frame(), Err(CodecError::SizeMismatch { expected: 1, actual: 2, .. })));
    assert!(matches!(f.next_frame(), Err(CodecError::SizeMismatch { expected: 16, actual: 15, .. })));
    assert_eq!(f.next_frame().expect("ok").map(|fr| fr.payload.to_vec()), Some(vec![1]));

    let mut f = Framer::new(Sender::Client);
    f.push(&hex("00 04 53 00")); // S request is empty
    assert!(matches!(f.next_frame(), Err(CodecError::SizeMismatch { expected: 0, actual: 1, .. })));
    f.push(&hex("00 02"));
    assert_eq!(f.next_frame(), Err(CodecError::BadSize { size: 2 }));

    // A data package for a recipe that was never set up.
    let mut f = Framer::new(Sender::Client);
    f.set_protocol_version(V2);
    f.push(&hex("00 08 55 07 00 00 00 01"));
    assert_eq!(f.next_frame(), Err(CodecError::UnknownRecipe(7)));
}

#[test]
fn framer_reassembles_byte_by_byte() {
    let mut stream = Vec::new();
    stream.extend(hex("00 04 56 01"));
    stream.extend(hex("00 13 76 00000005 00000008 00000000 00000000"));
    stream.extend(hex("00 14 55 01 40d0070d2f1a9fbe 3ff0000000000000"));
    let mut f = Framer::new(Sender::Controller);
    f.set_protocol_version(V2);
    f.set_data_len(Some(1), 16);
    let mut types = Vec::new();
    for b in &stream {
        f.push(&[*b]);
        while let Some(frame) = f.next_frame().expect("frame") {
            types.push(frame.package_type);
        }
    }
    assert_eq!(
        types,
        [PackageType::RequestProtocolVersion, PackageType::GetUrControlVersion, PackageType::DataPackage]
    );
}

/// Derived from the variable types: the project's output recipe is 168 bytes, the input
/// recipe `input_int_register_24, input_double_register_24..29` 56 bytes.
#[test]
fn project_recipe_sizes_and_input_example() {
    let out = Recipe::outputs(
        Some(1),
        &["timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "robot_mode", "safety_mode", "runtime_state"],
    )
    .expect("recipe");
    use DataType::*;
    assert_eq!(out.types(), &[Double, Vector6d, Vector6d, Vector6d, Int32, Int32, Uint32]);
    assert_eq!(out.package_len(), 168);

    let names: Vec<String> = std::iter::once("input_int_register_24".to_owned())
        .chain((24..30).map(|i| format!("input_double_register_{i}")))
        .collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let input = Recipe::inputs(Some(2), &names).expect("recipe");
    let mut values = vec![Value::Int32(0), Value::Double(0.1)];
    values.extend([Value::Double(0.0); 5]);
    let mut bytes = Vec::new();
    input.encode(&values, &mut bytes).expect("encode");
    let mut expected = hex("0038 55 02 00000000 3fb999999999999a");
    expected.extend([0u8; 40]);
    assert_eq!(bytes, expected);
    assert_eq!(bytes.len(), 56);
}

#[test]
fn text_messages_v2_and_v1() {
    use hrc_rtde::{MessageLevel, TextMessage};
    let t = TextMessage { message: "hello".to_owned(), source: "hrc".to_owned(), level: MessageLevel::Warning };
    let v2 = enc_ctrl(&ControllerMessage::Text(t.clone()), V2);
    assert_eq!(v2, cat(&cat(&hex("00 0e 4d 05"), b"hello"), &cat(&cat(&[3], b"hrc"), &[2])));
    assert_eq!(dec_ctrl(&v2, V2), ControllerMessage::Text(t.clone()));
    let v1 = enc_client(&ClientMessage::Text(t.clone()), V1);
    assert_eq!(v1, cat(&hex("00 09 4d 02"), b"hello"));
    assert_eq!(dec_client(&v1, V1), ClientMessage::Text(TextMessage { source: String::new(), ..t.clone() }));
    // Inconsistent inner lengths and bad UTF-8 are typed errors.
    assert!(matches!(
        ControllerMessage::decode(PackageType::TextMessage, &hex("09 41 00 03"), V2),
        Err(CodecError::Truncated { .. })
    ));
    assert_eq!(
        ControllerMessage::decode(PackageType::TextMessage, &hex("01 ff 00 03"), V2),
        Err(CodecError::BadUtf8 { what: "text message" })
    );
    let long = TextMessage { message: "x".repeat(256), ..t };
    assert!(matches!(
        ControllerMessage::Text(long).encode(V2, &mut Vec::new()),
        Err(CodecError::TooLong { len: 256, .. })
    ));
}

#[test]
fn encoding_checks_names_and_values() {
    let bad = ClientMessage::SetupInputs { names: vec!["a,b".to_owned()] };
    assert_eq!(bad.encode(V2, &mut Vec::new()), Err(CodecError::InvalidName("a,b".to_owned())));
    let many = ClientMessage::SetupOutputs { frequency: Some(1.0), names: vec!["actual_q".to_owned(); 300] };
    assert!(matches!(many.encode(V2, &mut Vec::new()), Err(CodecError::TooLong { max: 2048, .. })));
    let r = Recipe::inputs(Some(1), &["speed_slider_mask"]).expect("recipe");
    assert!(matches!(r.encode(&[Value::Double(1.0)], &mut Vec::new()), Err(CodecError::TypeMismatch { .. })));
    assert!(matches!(r.encode(&[], &mut Vec::new()), Err(CodecError::CountMismatch { expected: 1, actual: 0 })));
    assert_eq!(Recipe::outputs(Some(1), &["actual_Q"]), Err(CodecError::UnknownVariable("actual_Q".to_owned())));
}

/// ur_rtde ends its output name list with a comma (seen from PyPI ur-rtde 1.6.5); the
/// trailing comma is ignored, an empty name inside the list is not.
#[test]
fn a_trailing_comma_in_a_name_list_is_ignored() {
    let payload = cat(&hex("40 7f 40 00 00 00 00 00"), b"timestamp,actual_q,");
    assert_eq!(
        ClientMessage::decode(PackageType::SetupOutputs, &payload, V2),
        Ok(ClientMessage::SetupOutputs {
            frequency: Some(500.0),
            names: vec!["timestamp".to_owned(), "actual_q".to_owned()]
        })
    );
    assert_eq!(
        ClientMessage::decode(PackageType::SetupInputs, b"a,,b", V2),
        Ok(ClientMessage::SetupInputs { names: vec!["a".to_owned(), String::new(), "b".to_owned()] })
    );
}
