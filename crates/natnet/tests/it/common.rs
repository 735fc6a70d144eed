//! Test helpers: the recorded-data directory, a minimal pcapng reader, a parser of the SDK
//! SampleClient printout, typed reads of the interop script's JSON, and proptest generators of NatNet values.

use std::net::Ipv4Addr;
use std::path::PathBuf;

use hrc_natnet::*;
use proptest::prelude::*;

/// The recorded NatNet 3.0 data: `$HRC_NATNET_DATA`, else `shared/data/natnet-v3` beside the
/// workspace. `None` (after printing why) if it is absent.
pub fn data_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("HRC_NATNET_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/natnet-v3"),
    };
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipped: {} not found (set HRC_NATNET_DATA)", dir.display());
        None
    }
}

// ---------------------------------------------------------------------------------------------
// pcapng: only what the recorded capture needs (little-endian sections; SHB, IDB, EPB, SPB;
// Ethernet II with optional 802.1Q tag; IPv4 without fragments; UDP).

/// One UDP datagram from a capture.
#[derive(Debug, Clone)]
pub struct UdpDatagram {
    pub src: (Ipv4Addr, u16),
    pub dst: (Ipv4Addr, u16),
    pub payload: Vec<u8>,
}

fn le_u32(b: &[u8], at: usize) -> Result<u32, String> {
    b.get(at..at + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]])).ok_or_else(|| format!("short read at {at}"))
}

fn be_u16(b: &[u8], at: usize) -> Option<u16> {
    b.get(at..at + 2).map(|s| u16::from_be_bytes([s[0], s[1]]))
}

/// The UDP-over-IPv4-over-Ethernet datagrams of a pcapng file, in capture order.
pub fn read_pcapng_udp(bytes: &[u8]) -> Result<Vec<UdpDatagram>, String> {
    const SHB: u32 = 0x0A0D_0D0A;
    const IDB: u32 = 1;
    const SPB: u32 = 3;
    const EPB: u32 = 6;
    let mut out = Vec::new();
    let mut link_types: Vec<(u16, u32)> = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let block_type = le_u32(bytes, at)?;
        let len = le_u32(bytes, at + 4)? as usize;
        if len < 12 || !len.is_multiple_of(4) || at + len > bytes.len() {
            return Err(format!("bad block length {len} at {at}"));
        }
        let body = &bytes[at + 8..at + len - 4];
        match block_type {
            SHB => {
                if le_u32(body, 0)? != 0x1A2B_3C4D {
                    return Err("big-endian pcapng sections are not supported".into());
                }
                link_types.clear();
            }
            IDB => {
                let link = u16::from_le_bytes([body[0], body[1]]);
                link_types.push((link, le_u32(body, 4)?));
            }
            EPB | SPB => {
                let (iface, data) = if block_type == EPB {
                    let cap = le_u32(body, 12)? as usize;
                    (le_u32(body, 0)? as usize, body.get(20..20 + cap).ok_or("EPB data past block")?)
                } else {
                    let orig = le_u32(body, 0)? as usize;
                    let snap = link_types.first().map_or(u32::MAX, |l| l.1) as usize;
                    let snap = if snap == 0 { usize::MAX } else { snap };
                    let cap = orig.min(snap).min(body.len() - 4);
                    (0, &body[4..4 + cap])
                };
                let (link, _) = *link_types.get(iface).ok_or("packet on an undeclared interface")?;
                if link == 1
                    && let Some(d) = parse_ethernet_udp(data)
                {
                    out.push(d);
                }
            }
            _ => {} // statistics, name resolution, custom blocks
        }
        at += len;
    }
    Ok(out)
}

fn parse_ethernet_udp(frame: &[u8]) -> Option<UdpDatagram> {
    let mut ether_type = be_u16(frame, 12)?;
    let mut ip_at = 14;
    if ether_type == 0x8100 {
        ether_type = be_u16(frame, 16)?;
        ip_at = 18;
    }
    if ether_type != 0x0800 {
        return None;
    }
    let ip = frame.get(ip_at..)?;
    if ip.first()? >> 4 != 4 {
        return None;
    }
    let ihl = usize::from(ip[0] & 0x0F) * 4;
    let total = usize::from(be_u16(ip, 2)?);
    let fragment = be_u16(ip, 6)?;
    if fragment & 0x3FFF != 0 || *ip.get(9)? != 17 || total > ip.len() || ihl < 20 {
        return None; // fragments and non-UDP
    }
    let src_ip = Ipv4Addr::new(ip[12], ip[13], ip[14], ip[15]);
    let dst_ip = Ipv4Addr::new(ip[16], ip[17], ip[18], ip[19]);
    let udp = ip.get(ihl..total)?;
    let udp_len = usize::from(be_u16(udp, 4)?);
    let payload = udp.get(8..udp_len)?.to_vec();
    Some(UdpDatagram { src: (src_ip, be_u16(udp, 0)?), dst: (dst_ip, be_u16(udp, 2)?), payload })
}

// ---------------------------------------------------------------------------------------------
// The SDK SampleClient printout (raw/SampleClient_output.txt).

/// One rigid body as SampleClient printed it.
#[derive(Debug, Clone)]
pub struct PrintedRigidBody {
    pub id: i32,
    pub error: f64,
    pub valid: bool,
    /// x y z qx qy qz qw.
    pub values: [f64; 7],
}

/// One frame as SampleClient printed it.
#[derive(Debug, Clone)]
pub struct PrintedFrame {
    pub frame_id: i32,
    pub timestamp: f64,
    pub rigid_bodies: Vec<PrintedRigidBody>,
}

fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    let start = line.find(key)? + key.len();
    let rest = &line[start..];
    let end = rest.find(|c: char| c.is_whitespace() || c == ']').unwrap_or(rest.len());
    Some(&rest[..end])
}

/// Parses the printout. Other output (server info, descriptions, interleaved messages such as
/// "Analog Samples Per Mocap Frame") is skipped.
pub fn parse_sample_client(text: &str) -> Result<Vec<PrintedFrame>, String> {
    let mut frames: Vec<PrintedFrame> = Vec::new();
    let mut pending_rb: Option<(i32, f64, bool)> = None;
    for (n, line) in text.lines().enumerate() {
        let bad = |what: &str| format!("line {}: bad {what}: {line:?}", n + 1);
        if let Some(id) = line.strip_prefix("FrameID : ") {
            frames.push(PrintedFrame {
                frame_id: id.trim().parse().map_err(|_| bad("FrameID"))?,
                timestamp: f64::NAN,
                rigid_bodies: Vec::new(),
            });
            pending_rb = None;
        } else if let Some(t) = line.strip_prefix("Timestamp : ") {
            let frame = frames.last_mut().ok_or_else(|| bad("Timestamp before any FrameID"))?;
            frame.timestamp = t.trim().parse().map_err(|_| bad("Timestamp"))?;
        } else if line.starts_with("Rigid Body [") {
            let id = field(line, "ID=").and_then(|s| s.parse().ok()).ok_or_else(|| bad("rigid body ID"))?;
            let error = field(line, "Error=").and_then(|s| s.parse().ok()).ok_or_else(|| bad("rigid body Error"))?;
            let valid: i32 = field(line, "Valid=").and_then(|s| s.parse().ok()).ok_or_else(|| bad("Valid"))?;
            pending_rb = Some((id, error, valid != 0));
        } else if let Some((id, error, valid)) = pending_rb {
            let numbers: Vec<f64> = line.split_whitespace().filter_map(|s| s.parse().ok()).collect();
            if line.starts_with('\t') && numbers.len() == 7 {
                let mut values = [0.0; 7];
                values.copy_from_slice(&numbers);
                let frame = frames.last_mut().ok_or_else(|| bad("rigid body before any FrameID"))?;
                frame.rigid_bodies.push(PrintedRigidBody { id, error, valid, values });
                pending_rb = None;
            }
        }
    }
    Ok(frames)
}

/// Whether `decoded` printed with 2 decimals (`%3.2f`) could read `printed`.
pub fn matches_2dp(decoded: f64, printed: f64) -> bool {
    (decoded - printed).abs() <= 0.005 + 1e-9
}

// ---------------------------------------------------------------------------------------------
// The Python interop script's JSON output, read with serde_json; these accessors panic with
// what was found, as a test should.

/// Typed reads of a JSON value that fail the test when the value has another type.
pub trait JsonExt {
    /// A number.
    fn f64(&self) -> f64;
    /// A whole number.
    fn i64(&self) -> i64;
    /// A boolean.
    fn bool(&self) -> bool;
    /// A string.
    fn str(&self) -> &str;
    /// An array.
    fn array(&self) -> &[serde_json::Value];
}

impl JsonExt for serde_json::Value {
    fn f64(&self) -> f64 {
        self.as_f64().unwrap_or_else(|| panic!("not a number: {self}"))
    }
    fn i64(&self) -> i64 {
        self.as_i64().unwrap_or_else(|| {
            let n = self.f64();
            assert_eq!(n.fract(), 0.0, "not an integer: {n}");
            n as i64
        })
    }
    fn bool(&self) -> bool {
        self.as_bool().unwrap_or_else(|| panic!("not a bool: {self}"))
    }
    fn str(&self) -> &str {
        self.as_str().unwrap_or_else(|| panic!("not a string: {self}"))
    }
    fn array(&self) -> &[serde_json::Value] {
        self.as_array().map_or_else(|| panic!("not an array: {self}"), Vec::as_slice)
    }
}

// ---------------------------------------------------------------------------------------------
// Generators.

pub fn versions() -> [Version; 4] {
    [Version::V3_0, Version::V3_1, Version::V4_0, Version::V4_1]
}

fn float() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1000.0f32..1000.0,
        prop::num::f32::NORMAL | prop::num::f32::SUBNORMAL | prop::num::f32::ZERO | prop::num::f32::INFINITE,
    ]
}

fn vec3() -> impl Strategy<Value = [f32; 3]> {
    [float(), float(), float()]
}

fn name() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_ .-]{0,12}"
}

pub fn rigid_body() -> impl Strategy<Value = RigidBody> {
    (any::<i32>(), vec3(), [float(), float(), float(), float()], float(), any::<u16>()).prop_map(
        |(id, position, orientation, mean_error, params)| RigidBody { id, position, orientation, mean_error, params },
    )
}

pub fn labeled_marker() -> impl Strategy<Value = LabeledMarker> {
    (any::<i32>(), vec3(), float(), any::<u16>(), float())
        .prop_map(|(id, position, size, params, residual)| LabeledMarker { id, position, size, params, residual })
}

fn analog() -> impl Strategy<Value = AnalogData> {
    (any::<i32>(), prop::collection::vec(prop::collection::vec(float(), 0..4), 0..3))
        .prop_map(|(id, channels)| AnalogData { id, channels })
}

/// A frame that the given version can carry.
pub fn frame(version: Version) -> impl Strategy<Value = FrameOfData> {
    let v41 = version.has_byte_counts();
    let sets = prop::collection::vec(
        (name(), prop::collection::vec(vec3(), 0..4)).prop_map(|(name, markers)| MarkerSet { name, markers }),
        0..3,
    );
    let skeletons = prop::collection::vec(
        (any::<i32>(), prop::collection::vec(rigid_body(), 0..3)).prop_map(|(id, bones)| Skeleton { id, bones }),
        0..2,
    );
    let assets = prop::collection::vec(
        (any::<i32>(), prop::collection::vec(rigid_body(), 0..3), prop::collection::vec(labeled_marker(), 0..3))
            .prop_map(|(id, rigid_bodies, markers)| Asset { id, rigid_bodies, markers }),
        if v41 { 0..3 } else { 0..1 },
    );
    let body = (
        any::<i32>(),
        sets,
        prop::collection::vec(vec3(), 0..4),
        prop::collection::vec(rigid_body(), 0..6),
        skeletons,
        assets,
        prop::collection::vec(labeled_marker(), 0..5),
        prop::collection::vec(analog(), 0..2),
        prop::collection::vec(analog(), 0..2),
    );
    let suffix = (
        any::<u32>(),
        any::<u32>(),
        prop_oneof![-1e9f64..1e9, Just(0.0)],
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        (any::<u32>(), any::<u32>()),
        any::<u16>(),
    );
    (body, suffix).prop_map(move |(b, s)| FrameOfData {
        frame_number: b.0,
        marker_sets: b.1,
        unlabeled_markers: b.2,
        rigid_bodies: b.3,
        skeletons: b.4,
        assets: b.5,
        labeled_markers: b.6,
        force_plates: b.7,
        devices: b.8,
        timecode: s.0,
        timecode_subframe: s.1,
        timestamp: s.2,
        camera_mid_exposure: s.3,
        camera_data_received: s.4,
        transmit: s.5,
        precision_timestamp: v41.then_some(PrecisionTimestamp { seconds: s.6.0, fraction: s.6.1 }),
        params: FrameParams(s.7),
    })
}

fn rigid_body_description(version: Version) -> impl Strategy<Value = RigidBodyDescription> {
    let markers = prop::collection::vec(
        (vec3(), any::<i32>(), name()).prop_map(move |(position, active_label, n)| RigidBodyMarkerDescription {
            position,
            active_label,
            name: version.has_marker_names().then_some(n),
        }),
        0..4,
    );
    (name(), any::<i32>(), any::<i32>(), vec3(), [float(), float(), float(), float()], markers).prop_map(
        move |(name, id, parent_id, offset, q, markers)| RigidBodyDescription {
            name,
            id,
            parent_id,
            offset,
            orientation_offset: version.has_description_orientation().then_some(q),
            markers,
        },
    )
}

/// Model definitions that the given version can carry.
pub fn model_definitions(version: Version) -> impl Strategy<Value = ModelDefinitions> {
    let marker_set = (name(), prop::collection::vec(name(), 0..4))
        .prop_map(|(name, marker_names)| DataDescription::MarkerSet(MarkerSetDescription { name, marker_names }));
    let rigid_body = rigid_body_description(version).prop_map(DataDescription::RigidBody);
    let skeleton = (name(), any::<i32>(), prop::collection::vec(rigid_body_description(version), 0..3))
        .prop_map(|(name, id, bones)| DataDescription::Skeleton(SkeletonDescription { name, id, bones }));
    let force_plate = (any::<i32>(), name(), float(), vec3(), prop::collection::vec(name(), 0..3)).prop_map(
        |(id, serial_number, width, origin, channel_names)| {
            let mut calibration_matrix = Box::new([[0f32; 12]; 12]);
            for (i, row) in calibration_matrix.iter_mut().enumerate() {
                row[i] = width + i as f32;
            }
            DataDescription::ForcePlate(ForcePlateDescription {
                id,
                serial_number,
                width,
                length: -width,
                origin,
                calibration_matrix,
                corners: [origin, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]],
                plate_type: id.wrapping_add(1),
                channel_data_type: 2,
                channel_names,
            })
        },
    );
    let device = (any::<i32>(), name(), name(), any::<i32>(), prop::collection::vec(name(), 0..3)).prop_map(
        |(id, name, serial_number, device_type, channel_names)| {
            DataDescription::Device(DeviceDescription {
                id,
                name,
                serial_number,
                device_type,
                channel_data_type: 1,
                channel_names,
            })
        },
    );
    let camera = (name(), vec3(), [float(), float(), float(), float()]).prop_map(|(name, position, orientation)| {
        DataDescription::Camera(CameraDescription { name, position, orientation })
    });
    let asset = (
        name(),
        any::<i32>(),
        prop::collection::vec(rigid_body_description(version), 0..2),
        prop::collection::vec(
            (name(), any::<i32>(), vec3(), float(), any::<u16>()).prop_map(|(name, id, position, size, params)| {
                AssetMarkerDescription { name, id, position, size, params }
            }),
            0..3,
        ),
    )
        .prop_map(|(name, id, rigid_bodies, markers)| {
            DataDescription::Asset(AssetDescription { name, asset_type: 1, id, rigid_bodies, markers })
        });
    let unknown = (7i32..100, prop::collection::vec(any::<u8>(), 0..16))
        .prop_map(|(type_id, data)| DataDescription::Unknown { type_id, data });
    let any_description = if version.has_byte_counts() {
        prop_oneof![marker_set, rigid_body, skeleton, force_plate, device, camera, asset, unknown].boxed()
    } else {
        prop_oneof![marker_set, rigid_body, skeleton, force_plate, device, camera, asset].boxed()
    };
    prop::collection::vec(any_description, 0..5).prop_map(|descriptions| ModelDefinitions { descriptions })
}

/// A deterministic frame for socket tests: `n_rigid_bodies` bodies (the second one untracked),
/// plus markers, a skeleton and (4.1+) an asset so every section is exercised.
pub fn sample_frame(version: Version, frame_number: i32, n_rigid_bodies: usize) -> FrameOfData {
    let t = frame_number as f32 * 0.01;
    let rigid_bodies = (0..n_rigid_bodies)
        .map(|i| {
            let k = i as f32;
            RigidBody {
                id: i as i32 + 1,
                position: [0.1 + k + t, 1.2 - k * 0.5, -0.3 + t * k],
                orientation: [0.1 * k, -0.2, 0.3 + t, 0.9],
                mean_error: 0.0001 * (k + 1.0),
                params: if i == 1 { 0 } else { RigidBody::TRACKING_VALID },
            }
        })
        .collect();
    FrameOfData {
        frame_number,
        marker_sets: vec![MarkerSet { name: "tool".into(), markers: vec![[0.1, 0.2, 0.3], [0.4, 0.5, 0.6 + t]] }],
        unlabeled_markers: vec![[1.0, 2.0, 3.0]],
        rigid_bodies,
        skeletons: vec![Skeleton {
            id: 3,
            bones: vec![RigidBody {
                id: 3 << 16 | 1,
                position: [0.5, 0.6, 0.7],
                orientation: [0.0, 0.0, 0.0, 1.0],
                mean_error: 0.001,
                params: 1,
            }],
        }],
        assets: if version.has_byte_counts() {
            vec![Asset {
                id: 9,
                rigid_bodies: vec![],
                markers: vec![LabeledMarker {
                    id: 9 << 16 | 2,
                    position: [1.0, 1.0, 1.0],
                    size: 0.01,
                    params: 2,
                    residual: 0.0,
                }],
            }]
        } else {
            vec![]
        },
        labeled_markers: vec![
            LabeledMarker {
                id: 1 << 16 | 1,
                position: [0.1, 0.2, 0.3 + t],
                size: 0.014,
                params: 0x0A,
                residual: 0.0002,
            },
            LabeledMarker { id: 50007, position: [-0.1, 0.0, 0.5], size: 0.02, params: 0x12, residual: 0.0 },
        ],
        force_plates: vec![],
        devices: vec![AnalogData { id: 4, channels: vec![vec![1.5, 2.5], vec![]] }],
        timecode: 0x0102_0304,
        timecode_subframe: 5,
        timestamp: 100.0 + f64::from(frame_number) / 120.0,
        camera_mid_exposure: 1_000_000 + frame_number as u64,
        camera_data_received: 1_000_100 + frame_number as u64,
        transmit: 1_000_200 + frame_number as u64,
        precision_timestamp: version
            .has_byte_counts()
            .then_some(PrecisionTimestamp { seconds: 1_700_000_000, fraction: frame_number as u32 }),
        params: FrameParams(0),
    }
}

/// Model definitions naming rigid bodies 1..=n as "body-<id>".
pub fn sample_models(version: Version, n_rigid_bodies: usize) -> ModelDefinitions {
    let mut descriptions = vec![DataDescription::MarkerSet(MarkerSetDescription {
        name: "tool".into(),
        marker_names: vec!["tool_1".into(), "tool_2".into()],
    })];
    for i in 0..n_rigid_bodies {
        descriptions.push(DataDescription::RigidBody(RigidBodyDescription {
            name: format!("body-{}", i + 1),
            id: i as i32 + 1,
            parent_id: -1,
            offset: [0.0, 0.0, 0.0],
            orientation_offset: version.has_description_orientation().then_some([0.0, 0.0, 0.0, 1.0]),
            markers: vec![RigidBodyMarkerDescription {
                position: [0.01, 0.02, 0.03],
                active_label: 0,
                name: version.has_marker_names().then(|| format!("m{}", i + 1)),
            }],
        }));
    }
    ModelDefinitions { descriptions }
}
