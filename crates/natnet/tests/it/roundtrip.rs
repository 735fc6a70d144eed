//! Encoder ↔ decoder: round trips per version, every prefix and random bytes are errors without
//! panics, and crafted packets give the right error kinds.

use std::net::Ipv4Addr;

use hrc_natnet::*;
use proptest::prelude::*;
use proptest::test_runner::Config;

use crate::common::{frame, model_definitions, sample_frame, sample_models, versions};

fn config(cases: u32) -> Config {
    Config { cases, failure_persistence: None, ..Config::default() }
}

/// Every strict prefix of `packet`, both with the original header (the datagram is short of
/// `nDataBytes`) and with `nDataBytes` patched to the prefix (the payload decoder runs out).
fn assert_every_prefix_fails(packet: &[u8], decode_one: impl Fn(&[u8]) -> Result<(), DecodeError>) {
    for len in 0..packet.len() {
        let prefix = &packet[..len];
        assert!(decode_one(prefix).is_err(), "prefix of {len} bytes decoded with the original header");
        if len >= 4 {
            let mut patched = prefix.to_vec();
            patched[2..4].copy_from_slice(&((len - 4) as u16).to_le_bytes());
            let e = decode_one(&patched).expect_err("patched prefix decoded");
            assert!(
                matches!(
                    e.kind(),
                    ErrorKind::Truncated
                        | ErrorKind::CountTooLarge
                        | ErrorKind::ByteCountMismatch
                        | ErrorKind::BadString
                ),
                "prefix of {len}: unexpected {e:?}"
            );
        }
    }
}

proptest! {
    #![proptest_config(config(200))]

    #[test]
    fn frame_round_trips_3_0(f in frame(Version::V3_0)) {
        let bytes = encode_frame(&f, Version::V3_0).expect("encode");
        prop_assert_eq!(decode_frame(&bytes, Version::V3_0).expect("decode"), f);
    }

    #[test]
    fn frame_round_trips_3_1(f in frame(Version::V3_1)) {
        let bytes = encode_frame(&f, Version::V3_1).expect("encode");
        prop_assert_eq!(decode_frame(&bytes, Version::V3_1).expect("decode"), f);
    }

    #[test]
    fn frame_round_trips_4_0(f in frame(Version::V4_0)) {
        let bytes = encode_frame(&f, Version::V4_0).expect("encode");
        prop_assert_eq!(decode_frame(&bytes, Version::V4_0).expect("decode"), f);
    }

    #[test]
    fn frame_round_trips_4_1(f in frame(Version::V4_1)) {
        let bytes = encode_frame(&f, Version::V4_1).expect("encode");
        prop_assert_eq!(decode_frame(&bytes, Version::V4_1).expect("decode"), f);
    }

    #[test]
    fn frame_round_trips_4_3_as_4_1_layout(f in frame(Version::new(4, 3))) {
        let bytes = encode_frame(&f, Version::new(4, 3)).expect("encode");
        prop_assert_eq!(&bytes, &encode_frame(&f, Version::V4_1).expect("encode 4.1"));
        prop_assert_eq!(decode_frame(&bytes, Version::new(4, 3)).expect("decode"), f);
    }

    #[test]
    fn model_definitions_round_trip_3_0(d in model_definitions(Version::V3_0)) {
        let bytes = encode_model_definitions(&d, Version::V3_0).expect("encode");
        prop_assert_eq!(decode_model_definitions(&bytes, Version::V3_0).expect("decode"), d);
    }

    #[test]
    fn model_definitions_round_trip_4_0(d in model_definitions(Version::V4_0)) {
        let bytes = encode_model_definitions(&d, Version::V4_0).expect("encode");
        prop_assert_eq!(decode_model_definitions(&bytes, Version::V4_0).expect("decode"), d);
    }

    #[test]
    fn model_definitions_round_trip_4_1(d in model_definitions(Version::V4_1)) {
        let bytes = encode_model_definitions(&d, Version::V4_1).expect("encode");
        prop_assert_eq!(decode_model_definitions(&bytes, Version::V4_1).expect("decode"), d);
    }

    #[test]
    fn model_definitions_round_trip_4_2(d in model_definitions(Version::new(4, 2))) {
        let bytes = encode_model_definitions(&d, Version::new(4, 2)).expect("encode");
        prop_assert_eq!(decode_model_definitions(&bytes, Version::new(4, 2)).expect("decode"), d);
    }

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        for version in versions().into_iter().chain([Version::new(4, 2), Version::new(2, 9), Version::new(5, 0)]) {
            let _ = decode(&bytes, version);
        }
    }

    #[test]
    fn random_payloads_behind_a_valid_header_never_panic(
        id in prop_oneof![Just(5u16), Just(7u16), 0u16..16],
        payload in prop::collection::vec(any::<u8>(), 0..400),
    ) {
        let mut packet = Vec::with_capacity(payload.len() + 4);
        packet.extend_from_slice(&id.to_le_bytes());
        packet.extend_from_slice(&(payload.len() as u16).to_le_bytes());
        packet.extend_from_slice(&payload);
        for version in versions() {
            let _ = decode(&packet, version);
        }
    }

    #[test]
    fn mutated_valid_frames_never_panic(
        f in frame(Version::V4_1),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
    ) {
        let mut bytes = encode_frame(&f, Version::V4_1).expect("encode");
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        for version in versions() {
            let _ = decode(&bytes, version);
        }
    }
}

#[test]
fn every_prefix_of_a_frame_is_an_error() {
    for version in versions() {
        let bytes = encode_frame(&sample_frame(version, 7, 3), version).expect("encode");
        assert_every_prefix_fails(&bytes, |p| decode_frame(p, version).map(drop));
    }
}

#[test]
fn every_prefix_of_model_definitions_is_an_error() {
    for version in versions().into_iter().chain([Version::new(4, 2)]) {
        let bytes = encode_model_definitions(&sample_models(version, 3), version).expect("encode");
        assert_every_prefix_fails(&bytes, |p| decode_model_definitions(p, version).map(drop));
    }
}

fn server_info() -> ServerInfo {
    ServerInfo {
        app_name: "Motive".into(),
        app_version: Version::new(3, 1),
        natnet_version: Version::V4_1,
        high_res_clock_frequency: 10_000_000,
        data_port: 1511,
        multicast: true,
        multicast_group: Ipv4Addr::new(239, 255, 42, 99),
    }
}

#[test]
fn every_prefix_of_server_info_and_echo_is_an_error() {
    let bytes = encode_server_info(&server_info()).expect("encode");
    assert_eq!(bytes.len(), 4 + SERVER_INFO_BYTES);
    assert_every_prefix_fails(&bytes, |p| decode_server_info_packet(p).map(drop));
    let echo =
        encode(&Message::EchoResponse { client_timestamp: 1, server_timestamp: 2 }, Version::V3_0).expect("encode");
    assert_every_prefix_fails(&echo, |p| decode(p, Version::V3_0).map(drop));
}

#[test]
fn control_messages_round_trip() {
    let messages = [
        Message::Connect(Connect {
            name: "client".into(),
            app_version: Version::new(1, 2),
            natnet_version: Version::V3_0,
            options: None,
        }),
        Message::Connect(Connect {
            name: "client4".into(),
            app_version: Version::new(1, 2),
            natnet_version: Version::V4_1,
            options: Some(ConnectionOptions { subscribed_data_only: true, bitstream_version: Version::V3_1 }),
        }),
        Message::Discovery(Connect::default()),
        Message::ServerInfo(server_info()),
        Message::Request("FrameRate".into()),
        Message::Response(120f32.to_le_bytes().to_vec()),
        Message::RequestModelDef,
        Message::ModelDef(sample_models(Version::V4_1, 2)),
        Message::RequestFrameOfData,
        Message::FrameOfData(Box::new(sample_frame(Version::V4_1, 1, 2))),
        Message::MessageString("hello".into()),
        Message::Disconnect,
        Message::KeepAlive,
        Message::DisconnectByTimeout,
        Message::EchoRequest { client_timestamp: 0x109a_664e },
        Message::EchoResponse { client_timestamp: 1, server_timestamp: u64::MAX },
        Message::UnrecognizedRequest(vec![]),
    ];
    for m in messages {
        let bytes = encode(&m, Version::V4_1).expect("encode");
        assert_eq!(decode(&bytes, Version::V4_1).expect("decode"), m);
    }
}

#[test]
fn connect_forms_have_the_sdk_sizes() {
    let c3 =
        Connect { name: "NatNetLib".into(), app_version: Version::V3_0, natnet_version: Version::V3_0, options: None };
    let bytes = encode_connect(&c3).expect("encode");
    assert_eq!(bytes.len(), 4 + CONNECT_V3_BYTES);
    assert_eq!(&bytes[..4], &[0, 0, 0x08, 0x01]);
    let c4 = Connect { options: Some(ConnectionOptions::default()), ..c3 };
    assert_eq!(encode_connect(&c4).expect("encode").len(), 4 + CONNECT_V4_BYTES);
    // PyPI `natnet` sends CONNECT with the payload "Ping\0".
    let ping = decode(&[0, 0, 5, 0, b'P', b'i', b'n', b'g', 0], Version::V3_0).expect("decode");
    assert_eq!(ping, Message::Connect(Connect { name: "Ping".into(), ..Connect::default() }));
    // And KEEPALIVE / REQUEST_MODELDEF with a lone NUL.
    assert_eq!(decode(&[10, 0, 1, 0, 0], Version::V3_0).expect("decode"), Message::KeepAlive);
    assert_eq!(encode_keepalive(), [10, 0, 0, 0]);
    assert_eq!(encode_request("FrameRate").expect("encode"), b"\x02\x00\x0a\x00FrameRate\x00");
    let too_long = Connect { name: "x".repeat(256), ..Connect::default() };
    assert!(matches!(encode_connect(&too_long), Err(EncodeError::StringTooLong { .. })));
}

fn header(id: u16, payload: &[u8]) -> Vec<u8> {
    let mut p = id.to_le_bytes().to_vec();
    p.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    p.extend_from_slice(payload);
    p
}

#[test]
fn header_errors_have_their_kinds() {
    assert_eq!(decode(&[7, 0], Version::V3_0).expect_err("short").kind(), ErrorKind::Truncated);
    // nDataBytes larger than the datagram.
    assert_eq!(decode(&[4, 0, 2, 0, 0], Version::V3_0).expect_err("short payload").kind(), ErrorKind::Truncated);
    // nDataBytes smaller than the datagram.
    let e = decode(&[4, 0, 0, 0, 0, 0], Version::V3_0).expect_err("long payload");
    assert_eq!(e, DecodeError::TrailingBytes { section: Section::Header, count: 2 });
    // Over the SDK 4.3 limit: declared, or actual.
    assert_eq!(decode(&[7, 0, 0xE0, 0xFF], Version::V3_0).expect_err("oversized").kind(), ErrorKind::Oversized);
    let big = header(7, &vec![0u8; MAX_PAYLOAD + 1]);
    assert_eq!(decode(&big, Version::V3_0).expect_err("oversized").kind(), ErrorKind::Oversized);
    assert_eq!(decode(&header(99, &[]), Version::V3_0).expect_err("unknown"), DecodeError::UnknownMessage { id: 99 });
    assert_eq!(decode(&header(100, &[]), Version::V3_0).expect("100"), Message::UnrecognizedRequest(vec![]));
    let e = decode_frame(&header(5, &[0, 0, 0, 0]), Version::V3_0).expect_err("not a frame");
    assert_eq!(e.kind(), ErrorKind::UnexpectedMessage);
    // A REQUEST without its NUL.
    assert_eq!(decode(&header(2, b"FrameRate"), Version::V3_0).expect_err("no NUL").kind(), ErrorKind::BadString);
}

#[test]
fn frame_errors_have_their_kinds() {
    let f = sample_frame(Version::V3_0, 1, 0);
    let good =
        encode_frame(&FrameOfData { marker_sets: vec![], unlabeled_markers: vec![], ..f.clone() }, Version::V3_0)
            .expect("encode");
    // Layout: header 4, frame number 4, marker sets count at 8, unlabeled count at 12, rigid
    // bodies count at 16.
    let mut huge = good.clone();
    huge[16..20].copy_from_slice(&i32::MAX.to_le_bytes());
    let e = decode_frame(&huge, Version::V3_0).expect_err("huge count");
    assert!(matches!(e, DecodeError::CountTooLarge { section: Section::RigidBodies, count: i32::MAX, .. }), "{e:?}");
    let mut negative = good.clone();
    negative[16..20].copy_from_slice(&(-1i32).to_le_bytes());
    let e = decode_frame(&negative, Version::V3_0).expect_err("negative count");
    assert_eq!(e, DecodeError::NegativeCount { section: Section::RigidBodies, count: -1 });
    // Trailing bytes inside nDataBytes.
    let mut trailing = good[4..].to_vec();
    trailing.push(0);
    let e = decode_frame(&header(7, &trailing), Version::V3_0).expect_err("trailing");
    assert_eq!(e, DecodeError::TrailingBytes { section: Section::Suffix, count: 1 });
    // A marker set name without NUL up to the end of the packet.
    let named = FrameOfData { marker_sets: vec![MarkerSet { name: "abc".into(), markers: vec![] }], ..f.clone() };
    let mut bad = encode_frame(&named, Version::V3_0).expect("encode");
    // The name starts at packet offset 12 (header, frame number, count); no NUL from there on.
    for b in &mut bad[12..] {
        *b = b'x';
    }
    assert_eq!(decode_frame(&bad, Version::V3_0).expect_err("no NUL").kind(), ErrorKind::BadString);
    // Versions outside 3.0..=4.x.
    for v in [Version::new(2, 9), Version::new(5, 0), Version::new(0, 0)] {
        assert_eq!(decode_frame(&good, v).expect_err("version"), DecodeError::UnsupportedVersion { version: v });
        assert!(matches!(encode_frame(&f, v), Err(EncodeError::UnsupportedVersion { .. })));
    }
}

#[test]
fn a_4_1_byte_count_that_disagrees_is_detected() {
    let version = Version::V4_1;
    let f = FrameOfData { marker_sets: vec![], unlabeled_markers: vec![], ..sample_frame(version, 1, 2) };
    let good = encode_frame(&f, version).expect("encode");
    // Layout: header 4, frame number 4, marker sets count + bytes at 8, unlabeled at 16, rigid
    // bodies count at 24 and byte count at 28.
    assert_eq!(i32::from_le_bytes(good[24..28].try_into().expect("4 bytes")), 2);
    assert_eq!(i32::from_le_bytes(good[28..32].try_into().expect("4 bytes")), 2 * RIGID_BODY_BYTES as i32);
    for wrong in [0, 75, 77, -1, i32::MAX] {
        let mut bad = good.clone();
        bad[28..32].copy_from_slice(&wrong.to_le_bytes());
        let e = decode_frame(&bad, version).expect_err("mismatch");
        assert_eq!(e, DecodeError::ByteCountMismatch { section: Section::RigidBodies, declared: wrong, actual: 76 });
    }
    // The same bytes read as 4.0 (no byte counts) are an error, not a frame.
    assert!(decode_frame(&good, Version::V4_0).is_err());
}

#[test]
fn a_description_size_that_disagrees_is_detected() {
    let version = Version::V4_1;
    let defs = sample_models(version, 1);
    let good = encode_model_definitions(&defs, version).expect("encode");
    // Layout: header 4, count 4, first type 4, first size at 12.
    let size = i32::from_le_bytes(good[12..16].try_into().expect("4 bytes"));
    let mut bad = good.clone();
    bad[12..16].copy_from_slice(&(size - 1).to_le_bytes());
    let e = decode_model_definitions(&bad, version).expect_err("mismatch");
    assert_eq!(e.kind(), ErrorKind::ByteCountMismatch);
}

#[test]
fn unknown_description_types_need_a_size() {
    // 3.0: one dataset of type 42 → error.
    let payload = [1i32.to_le_bytes(), 42i32.to_le_bytes()].concat();
    let e = decode_model_definitions(&header(5, &payload), Version::V3_0).expect_err("unknown type");
    assert_eq!(e, DecodeError::UnknownDescriptionType { type_id: 42 });
    // 4.1: skipped by its size.
    let payload = [&1i32.to_le_bytes()[..], &42i32.to_le_bytes(), &3i32.to_le_bytes(), &[1, 2, 3]].concat();
    let defs = decode_model_definitions(&header(5, &payload), Version::V4_1).expect("skip");
    assert_eq!(defs.descriptions, [DataDescription::Unknown { type_id: 42, data: vec![1, 2, 3] }]);
}

#[test]
fn encoding_rejects_what_the_version_cannot_carry() {
    let f41 = sample_frame(Version::V4_1, 1, 1);
    assert!(matches!(encode_frame(&f41, Version::V3_0), Err(EncodeError::NotRepresentable { field: "assets", .. })));
    let no_precision = FrameOfData { precision_timestamp: None, ..f41 };
    assert!(matches!(encode_frame(&no_precision, Version::V4_1), Err(EncodeError::NotRepresentable { .. })));
    let m40 = sample_models(Version::V4_0, 1);
    assert!(matches!(encode_model_definitions(&m40, Version::V3_0), Err(EncodeError::NotRepresentable { .. })));
    let nul = FrameOfData {
        marker_sets: vec![MarkerSet { name: "a\0b".into(), markers: vec![] }],
        ..sample_frame(Version::V3_0, 1, 1)
    };
    assert!(matches!(encode_frame(&nul, Version::V3_0), Err(EncodeError::StringContainsNul { .. })));
    let huge = FrameOfData { unlabeled_markers: vec![[0.0; 3]; 6000], ..sample_frame(Version::V3_0, 1, 1) };
    assert!(matches!(encode_frame(&huge, Version::V3_0), Err(EncodeError::Oversized { .. })));
}

#[test]
fn error_kinds_are_indexable() {
    for (i, k) in ErrorKind::ALL.iter().enumerate() {
        assert_eq!(k.index(), i);
        assert!(!k.as_str().is_empty());
    }
    assert_eq!(ErrorKind::COUNT, ErrorKind::ALL.len());
}
