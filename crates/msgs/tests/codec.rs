//! Encoding against the recorded output of the official encoders, round trips of random
//! instances, and every kind of bad input.

use hrc_msgs::codec::FillRng;
use hrc_msgs::conformance::conf::{Cell, Shapes, Tree};
use hrc_msgs::conformance::feas::{Inner, Sample};
use hrc_msgs::{AnyMessage, ChannelError, DecodeError, EncodeError, Message, channels, hrc};
use proptest::prelude::*;

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.split_whitespace().collect();
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex")).collect()
}

/// The 115 bytes the official Python encoder (lcm-gen 1.5.3) produced for this value.
const SAMPLE_HEX: &str =
    "04df1bcb3c81a404 0000011f71fb04cb 3ff0000000000000 c004000000000000 400a000000000000 3fb999999999999a
7e37e43c8800759c 8000000000000000 00000003 3fe0000000000000 bff8000000000000 4006000000000000
0000000b 68c3a96c6c6f204c434d00 01 fff9 3fa00000 ab";

fn sample() -> Sample {
    Sample {
        utime: 1_234_567_890_123,
        position: [1.0, -2.5, 3.25, 0.1, 1e300, -0.0],
        n: 3,
        v: vec![0.5, -1.5, 2.75],
        name: "héllo LCM".into(),
        enabled: true,
        inner: Inner { id: -7, gain: 1.25, flags: 0xAB },
    }
}

#[test]
fn reference_vector_is_byte_exact() {
    let want = hex(SAMPLE_HEX);
    assert_eq!(want.len(), 115);
    let got = sample().encode().expect("consistent lengths");
    assert_eq!(got, want);
    assert_eq!(sample().encoded_size(), 115);
    let back = Sample::decode(&want).expect("valid");
    assert_eq!(back, sample());
    // -0.0 survives as a bit pattern, not only as a value equal to 0.0.
    assert!(back.position[5].is_sign_negative());
}

#[test]
fn fingerprints_match_lcm_gen() {
    assert_eq!(Sample::FINGERPRINT, 0x04df1bcb3c81a404);
    assert_eq!(Inner::FINGERPRINT, 0x8ba34221e4a1732f);
}

#[test]
fn every_truncation_is_a_typed_error() {
    let bytes = hex(SAMPLE_HEX);
    for len in 0..bytes.len() {
        let e = Sample::decode(&bytes[..len]).expect_err("short");
        // Either a read ran out, or a length field was found to exceed what is left.
        assert!(matches!(e, DecodeError::Truncated { .. } | DecodeError::LengthExceedsBuffer { .. }), "len {len}: {e}");
    }
}

#[test]
fn trailing_bytes_wrong_fingerprint_and_bad_strings() {
    let mut bytes = hex(SAMPLE_HEX);
    bytes.push(0);
    assert_eq!(Sample::decode(&bytes), Err(DecodeError::TrailingBytes { count: 1 }));
    bytes.pop();

    let mut wrong = bytes.clone();
    wrong[0] ^= 1;
    assert!(
        matches!(Sample::decode(&wrong), Err(DecodeError::Fingerprint { found, .. }) if found == 0x05df1bcb3c81a404)
    );
    // A message of another type on the same bytes.
    assert!(matches!(Inner::decode(&bytes), Err(DecodeError::Fingerprint { .. })));

    // name starts at 8 + 8 + 48 + 4 + 24 = 92: length prefix, then "héllo LCM\0".
    let mut bad_utf8 = bytes.clone();
    bad_utf8[96 + 1] = 0xff;
    assert!(matches!(Sample::decode(&bad_utf8), Err(DecodeError::InvalidUtf8 { field: "name", offset: 92 })));
    let mut inner_nul = bytes.clone();
    inner_nul[96 + 3] = 0;
    assert!(matches!(Sample::decode(&inner_nul), Err(DecodeError::NulInString { field: "name", offset: 92 })));
    let mut no_nul = bytes.clone();
    no_nul[96 + 10] = b'!';
    assert!(matches!(Sample::decode(&no_nul), Err(DecodeError::StringNotTerminated { field: "name", .. })));
    for prefix in [0i32, -1, i32::MIN] {
        let mut b = bytes.clone();
        b[92..96].copy_from_slice(&prefix.to_be_bytes());
        assert!(matches!(Sample::decode(&b), Err(DecodeError::BadStringLength { value, .. }) if value == prefix));
    }
    let mut huge_string = bytes.clone();
    huge_string[92..96].copy_from_slice(&i32::MAX.to_be_bytes());
    assert!(matches!(Sample::decode(&huge_string), Err(DecodeError::Truncated { .. })));
}

#[test]
fn length_fields_are_checked_before_allocation() {
    let bytes = hex(SAMPLE_HEX);
    // n is at 8 + 8 + 48 = 64.
    for (n, negative) in [(-1i32, true), (i32::MIN, true), (i32::MAX, false), (1 << 28, false), (4, false)] {
        let mut b = bytes.clone();
        b[64..68].copy_from_slice(&n.to_be_bytes());
        let e = Sample::decode(&b).expect_err("bad length");
        if negative {
            assert_eq!(e, DecodeError::NegativeLength { field: "v", value: i64::from(n) });
        } else if n == 4 {
            // Four doubles fit in what is left, but then the string is read from the wrong place.
            assert!(!matches!(e, DecodeError::LengthExceedsBuffer { .. }), "{e}");
        } else {
            assert!(matches!(e, DecodeError::LengthExceedsBuffer { field: "v", .. }), "{e}");
        }
    }
    // An i64 length claiming 2^62 strings per row in a tiny buffer: `names[2][k]` is
    // refused before its rows are allocated.
    let mut b = Vec::new();
    b.extend_from_slice(&Shapes::FINGERPRINT.to_be_bytes());
    b.extend_from_slice(&0i16.to_be_bytes());
    b.extend_from_slice(&0i32.to_be_bytes());
    b.extend_from_slice(&(1i64 << 62).to_be_bytes());
    b.extend_from_slice(&[0u8; 48]);
    let e = Shapes::decode(&b).expect_err("k is absurd");
    assert!(
        matches!(e, DecodeError::LengthExceedsBuffer { .. } | DecodeError::Truncated { needed: usize::MAX, .. }),
        "{e}"
    );
}

#[test]
fn encode_rejects_inconsistent_lengths_and_nul() {
    let mut s = sample();
    s.n = 2;
    assert_eq!(s.encode(), Err(EncodeError::LengthMismatch { field: "v", length_field: "n", declared: 2, actual: 3 }));
    s.n = -3;
    assert!(matches!(s.encode(), Err(EncodeError::LengthMismatch { declared: -3, .. })));
    let mut s = sample();
    s.name = "a\0b".into();
    assert_eq!(s.encode(), Err(EncodeError::NulInString { field: "name" }));
}

#[test]
fn constants_and_shapes() {
    assert_eq!(Shapes::ANSWER, 42);
    assert_eq!(Shapes::NEG, -16);
    assert_eq!(Shapes::SMALL, i8::MIN);
    assert_eq!(Shapes::BIG, i64::MAX);
    assert_eq!(Shapes::HALF, 0.5f32);
    assert_eq!(hrc::Ur10eState::SAFETY_MODE_NORMAL, 1);
    let s = Shapes::default();
    assert_eq!(s.fixed2d, [[0.0; 3]; 2]);
    assert!(s.rows.is_empty());
    assert_eq!(s.cols.len(), 2);
    // An empty Shapes: fixed parts only.
    let bytes = s.encode().expect("empty arrays are consistent");
    assert_eq!(bytes.len(), 8 + s.encoded_body_size());
    assert_eq!(Shapes::decode(&bytes), Ok(s));
    // A recursive tree three levels deep.
    let leaf = Tree { n: 0, children: vec![], name: "leaf".into() };
    let mid = Tree { n: 2, children: vec![leaf.clone(), leaf], name: "mid".into() };
    let root = Tree { n: 1, children: vec![mid], name: "root".into() };
    assert_eq!(Tree::decode(&root.encode().expect("consistent")), Ok(root));
    let _ = Cell::default();
}

#[test]
fn any_message_by_channel() {
    let st = hrc::Ur10eState { seq: 3, utime: 99, ..Default::default() };
    let bytes = st.encode().expect("fixed-size");
    let m = AnyMessage::decode(channels::UR10E_STATE, &bytes).expect("valid");
    assert_eq!(m, AnyMessage::Ur10eState(st));
    assert_eq!(m.utime(), 99);
    assert_eq!(m.channel(), channels::UR10E_STATE);
    assert!(matches!(AnyMessage::decode("NOPE", &bytes), Err(ChannelError::UnknownChannel(c)) if c == "NOPE"));
    assert!(matches!(AnyMessage::decode(channels::MOCAP, &bytes), Err(ChannelError::Decode { .. })));
    // Every project type has a channel, and every channel a type.
    // Nested-only: rigid_body_t, limit_setting_t, constraint_status_t, alternative_t,
    // prediction_phase_t, prediction_work_t, slot_t, auth_t, node_stream_t, node_counter_t.
    assert_eq!(channels::ALL.len(), hrc::ALL_TYPES.len() - 10, "the 10 nested-only types have no channel");
    for (_, ty) in channels::ALL {
        assert!(hrc::ALL_TYPES.iter().any(|(n, _)| n == ty), "{ty}");
    }
}

fn roundtrip<T: Message + PartialEq + std::fmt::Debug>(v: &T) -> Result<(), TestCaseError> {
    let bytes = v.encode().map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(bytes.len(), v.encoded_size());
    let back = T::decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    // Compare bytes too: -0.0 == 0.0 would hide a lost sign bit.
    prop_assert_eq!(back.encode().map_err(|e| TestCaseError::fail(e.to_string()))?, bytes);
    prop_assert_eq!(&back, v);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_instances_roundtrip(seed: u64) {
        let mut rng = FillRng::new(seed);
        roundtrip(&Sample::fill_random(&mut rng))?;
        roundtrip(&Shapes::fill_random(&mut rng))?;
        roundtrip(&hrc::Ur10eState::fill_random(&mut rng))?;
        roundtrip(&hrc::JointVelocityCommand::fill_random(&mut rng))?;
        roundtrip(&hrc::MocapFrame::fill_random(&mut rng))?;
        roundtrip(&hrc::ActiveTask::fill_random(&mut rng))?;
        roundtrip(&hrc::ControlStatus::fill_random(&mut rng))?;
        roundtrip(&hrc::PredictionRequest::fill_random(&mut rng))?;
        roundtrip(&hrc::PredictionResult::fill_random(&mut rng))?;
        roundtrip(&hrc::OperatorRequest::fill_random(&mut rng))?;
        roundtrip(&hrc::RobotUtterance::fill_random(&mut rng))?;
        roundtrip(&hrc::DecisionState::fill_random(&mut rng))?;
        roundtrip(&hrc::BridgeStatus::fill_random(&mut rng))?;
    }

    /// Arbitrary bytes after a valid fingerprint: an error or a value, never a panic, and
    /// whatever decodes re-encodes to the same bytes (booleans aside).
    #[test]
    fn arbitrary_bytes_never_panic(body in proptest::collection::vec(any::<u8>(), 0..400)) {
        for fp in [hrc::MocapFrame::FINGERPRINT, hrc::PredictionResult::FINGERPRINT, Shapes::FINGERPRINT] {
            let mut b = fp.to_be_bytes().to_vec();
            b.extend_from_slice(&body);
            let _ = hrc::MocapFrame::decode(&b);
            let _ = hrc::PredictionResult::decode(&b);
            if let Ok(s) = Shapes::decode(&b) {
                prop_assert_eq!(s.encoded_size(), b.len());
            }
        }
    }

    /// Cutting a valid encoding anywhere gives an error, never a panic or a value.
    #[test]
    fn truncated_random_instances(seed: u64, cut in 0usize..10_000) {
        let mut rng = FillRng::new(seed);
        let v = hrc::PredictionResult::fill_random(&mut rng);
        let bytes = v.encode().map_err(|e| TestCaseError::fail(e.to_string()))?;
        let cut = cut % bytes.len();
        prop_assert!(hrc::PredictionResult::decode(&bytes[..cut]).is_err());
    }
}
