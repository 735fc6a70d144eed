//! Recorded NatNet 3.0 traffic from Motive 2.1.0.0 (shared/data/natnet-v3): single packets, the
//! pcapng capture, and what the official SDK SampleClient printed for it.

use std::net::Ipv4Addr;

use hrc_natnet::*;

use crate::common::{data_dir, matches_2dp, parse_sample_client, read_pcapng_udp};

fn read(dir: &std::path::Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("read {name}: {e}"))
}

#[test]
fn every_recorded_packet_decodes_to_its_message_type() {
    let Some(dir) = data_dir() else { return };
    let expected = [
        ("connect_packet_v3.bin", MessageId::Connect),
        ("discovery_packet_v3.bin", MessageId::Discovery),
        ("echorequest_packet_v3.bin", MessageId::EchoRequest),
        ("echoresponse_packet_v3.bin", MessageId::EchoResponse),
        ("mocapframe_packet_occluded_v3.bin", MessageId::FrameOfData),
        ("mocapframe_packet_v3.bin", MessageId::FrameOfData),
        ("modeldef_packet_v3.bin", MessageId::ModelDef),
        ("requestmodeldef_packet_v3.bin", MessageId::RequestModelDef),
        ("serverinfo_packet_v3.bin", MessageId::ServerInfo),
    ];
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).expect("list the data dir") {
        let path = entry.expect("dir entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_owned();
        if !name.ends_with("_packet_v3.bin") && !name.contains("_packet_") {
            continue;
        }
        let (_, id) = expected.iter().find(|(n, _)| *n == name).unwrap_or_else(|| panic!("unexpected file {name}"));
        let message = decode(&read(&dir, &name), Version::V3_0).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(message.id(), *id, "{name}");
        seen += 1;
    }
    assert_eq!(seen, expected.len());
}

#[test]
fn connect_and_echo_packets_hold_the_recorded_values() {
    let Some(dir) = data_dir() else { return };
    let Message::Connect(c) = decode(&read(&dir, "connect_packet_v3.bin"), Version::V3_0).expect("decode") else {
        panic!("not CONNECT")
    };
    assert_eq!(c.name, "NatNetLib");
    assert_eq!((c.app_version, c.natnet_version), (Version::V3_0, Version::V3_0));
    assert_eq!(c.options, None);
    // The 3.x CONNECT re-encodes byte for byte.
    assert_eq!(encode_connect(&c).expect("encode"), read(&dir, "connect_packet_v3.bin"));

    let echo = decode(&read(&dir, "echoresponse_packet_v3.bin"), Version::V3_0).expect("decode");
    assert_eq!(echo, Message::EchoResponse { client_timestamp: 0x109a_664e, server_timestamp: 0x0149_cde4_8504 });
    let request = read(&dir, "requestmodeldef_packet_v3.bin");
    assert_eq!(request, encode_request_model_definitions());
}

#[test]
fn server_info_holds_the_recorded_values() {
    let Some(dir) = data_dir() else { return };
    let info = decode_server_info_packet(&read(&dir, "serverinfo_packet_v3.bin")).expect("decode");
    assert_eq!(info.app_name, "Motive");
    assert_eq!(info.app_version, Version { major: 2, minor: 1, revision: 0, build: 0 });
    assert_eq!(info.natnet_version, Version::V3_0);
    assert_eq!(info.high_res_clock_frequency, 3_312_787);
    assert_eq!(info.data_port, 1511);
    assert!(info.multicast);
    assert_eq!(info.multicast_group, Ipv4Addr::new(239, 255, 42, 99));
}

#[test]
fn model_definitions_hold_the_recorded_values() {
    let Some(dir) = data_dir() else { return };
    let defs = decode_model_definitions(&read(&dir, "modeldef_packet_v3.bin"), Version::V3_0).expect("decode");
    assert_eq!(defs.descriptions.len(), 3);
    let DataDescription::RigidBody(rb) = &defs.descriptions[0] else { panic!("first is not a rigid body") };
    assert_eq!((rb.name.as_str(), rb.id, rb.parent_id, rb.offset), ("RaceQuad", 2, -1, [0.0, 0.0, 0.0]));
    assert_eq!(rb.markers.len(), 5);
    assert!(rb.markers.iter().all(|m| m.name.is_none() && m.active_label == 0));
    // SampleClient printed "Marker #0: Position: 0.16, 0.04, -0.03".
    let p = rb.markers[0].position;
    assert!(matches_2dp(p[0].into(), 0.16) && matches_2dp(p[1].into(), 0.04) && matches_2dp(p[2].into(), -0.03));
    let DataDescription::MarkerSet(quad) = &defs.descriptions[1] else { panic!("second is not a marker set") };
    assert_eq!(quad.name, "RaceQuad");
    assert_eq!(quad.marker_names, ["Marker1", "Marker2", "Marker3", "Marker4", "Marker5"]);
    let DataDescription::MarkerSet(all) = &defs.descriptions[2] else { panic!("third is not a marker set") };
    assert_eq!(all.name, "all");
    assert_eq!(all.marker_names.len(), 5);
    assert_eq!(defs.rigid_body_names().get(&2).map(String::as_str), Some("RaceQuad"));
    // Re-encoding as 3.0 reproduces the recorded bytes.
    assert_eq!(encode_model_definitions(&defs, Version::V3_0).expect("encode"), read(&dir, "modeldef_packet_v3.bin"));
}

#[test]
fn mocap_frame_holds_the_recorded_values() {
    let Some(dir) = data_dir() else { return };
    let bytes = read(&dir, "mocapframe_packet_v3.bin");
    let f = decode_frame(&bytes, Version::V3_0).expect("decode");
    assert_eq!(f.frame_number, 162_734);
    assert!(f.marker_sets.is_empty());
    assert_eq!(f.unlabeled_markers.len(), 5);
    assert_eq!(f.rigid_bodies.len(), 1);
    let rb = f.rigid_bodies[0];
    assert_eq!(rb.id, 2);
    // Expected values (8 significant digits) as decoded independently from the recorded bytes.
    let close = |a: f32, b: f64| (f64::from(a) - b).abs() <= 1e-8;
    let expected = [0.174_446_64, 1.447_131_4, -0.734_304_01];
    assert!(rb.position.iter().zip(expected).all(|(a, b)| close(*a, b)), "{:?}", rb.position);
    let expected = [-0.054_594_23, 0.509_948_19, 0.043_703_57, -0.857_357_68];
    assert!(rb.orientation.iter().zip(expected).all(|(a, b)| close(*a, b)), "{:?}", rb.orientation);
    assert!(close(rb.mean_error, 0.000_515_22), "{}", rb.mean_error);
    assert!(rb.tracking_valid());
    assert_eq!(f.labeled_markers.len(), 6);
    assert_eq!((f.labeled_markers[0].model_id(), f.labeled_markers[0].marker_id()), (2, 1));
    assert_eq!(f.labeled_markers[0].params, 10);
    assert_eq!((f.labeled_markers[5].model_id(), f.labeled_markers[5].marker_id()), (0, 50007));
    assert_eq!(f.labeled_markers[5].params, 18);
    assert!((f.timestamp - 1_356.116_666_7).abs() < 1e-6);
    assert_eq!(
        (f.camera_mid_exposure, f.camera_data_received, f.transmit),
        (1_416_497_730_518, 1_416_497_745_808, 1_416_497_748_722)
    );
    assert_eq!(f.params, FrameParams(0));
    assert_eq!(f.precision_timestamp, None);
    // Re-encoding as 3.0 reproduces the recorded bytes.
    assert_eq!(encode_frame(&f, Version::V3_0).expect("encode"), bytes);
}

/// The "occluded" recording: the occlusion is on the labeled markers (params 11 = occluded +
/// point-cloud solved + has model); the rigid body itself is reported as tracked (params 1).
#[test]
fn occluded_frame_flags_the_occluded_markers() {
    let Some(dir) = data_dir() else { return };
    let f = decode_frame(&read(&dir, "mocapframe_packet_occluded_v3.bin"), Version::V3_0).expect("decode");
    let names: Vec<&str> = f.marker_sets.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["FakeTree", "all"]);
    assert_eq!(f.marker_sets[0].markers.len(), 5);
    assert_eq!(f.rigid_bodies.len(), 1);
    assert_eq!(f.rigid_bodies[0].id, 7);
    assert!(f.rigid_bodies[0].tracking_valid(), "the recording marks rigid body 7 as tracked (params 1)");
    assert_eq!(f.labeled_markers.len(), 4);
    let occluded: Vec<i32> = f.labeled_markers.iter().filter(|m| m.occluded()).map(|m| m.marker_id()).collect();
    assert_eq!(occluded, [2]);
    assert_eq!(f.labeled_markers[0].params, 11);
    assert!(f.labeled_markers.iter().all(|m| m.model_id() == 7));
}

#[test]
fn capture_frames_match_the_sdk_sample_client_printout() {
    let Some(dir) = data_dir() else { return };
    let capture = std::fs::read(dir.join("raw/traffic.pcapng")).expect("read the capture");
    let datagrams = read_pcapng_udp(&capture).expect("parse the capture");
    assert_eq!(datagrams.len(), 550, "UDP datagrams in the capture");

    let group = (Ipv4Addr::new(239, 255, 42, 99), 1511);
    let frames: Vec<FrameOfData> = datagrams
        .iter()
        .filter(|d| d.dst == group)
        .map(|d| decode_frame(&d.payload, Version::V3_0).unwrap_or_else(|e| panic!("frame to {group:?}: {e}")))
        .collect();
    assert_eq!(frames.len(), 518, "FRAMEOFDATA datagrams to 239.255.42.99:1511");
    for pair in frames.windows(2) {
        assert_eq!(pair[1].frame_number, pair[0].frame_number + 1, "frames are consecutive");
    }
    // Every other datagram decodes too (SERVERINFO, MODELDEF, echo, requests, responses, 100).
    for d in datagrams.iter().filter(|d| d.dst != group) {
        decode(&d.payload, Version::V3_0).unwrap_or_else(|e| panic!("{:?} → {:?}: {e}", d.src, d.dst));
    }

    let text = std::fs::read_to_string(dir.join("raw/SampleClient_output.txt")).expect("read the printout");
    let printed = parse_sample_client(&text).expect("parse the printout");
    // SampleClient printed the first 251 of the 518 captured frames (its output stops there).
    assert_eq!(printed.len(), 251, "frames in the printout");

    let mut matched = 0;
    for (p, f) in printed.iter().zip(&frames) {
        assert_eq!(p.frame_id, f.frame_number, "frames matched in order");
        assert!(
            matches_2dp(f.timestamp, p.timestamp),
            "frame {}: timestamp {} vs {}",
            p.frame_id,
            f.timestamp,
            p.timestamp
        );
        assert_eq!(p.rigid_bodies.len(), f.rigid_bodies.len(), "frame {}: rigid body count", p.frame_id);
        for (prb, rb) in p.rigid_bodies.iter().zip(&f.rigid_bodies) {
            assert_eq!(prb.id, rb.id, "frame {}", p.frame_id);
            assert_eq!(prb.valid, rb.tracking_valid(), "frame {} rigid body {}", p.frame_id, rb.id);
            assert!(matches_2dp(rb.mean_error.into(), prb.error), "frame {} error", p.frame_id);
            let decoded = [
                rb.position[0],
                rb.position[1],
                rb.position[2],
                rb.orientation[0],
                rb.orientation[1],
                rb.orientation[2],
                rb.orientation[3],
            ];
            for (k, (d, v)) in decoded.iter().zip(prb.values).enumerate() {
                assert!(
                    matches_2dp(f64::from(*d), v),
                    "frame {} rigid body {} value {k}: {d} vs {v}",
                    p.frame_id,
                    rb.id
                );
            }
        }
        matched += 1;
    }
    assert_eq!(matched, 251);
    assert_eq!(printed[0].frame_id, 162_734);
    assert_eq!(printed[250].frame_id, 162_984);
}
