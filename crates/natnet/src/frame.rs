//! FRAMEOFDATA (message 7): the types of one mocap frame, its decoder and its encoder.
//!
//! Layout per version as the NatNet SDK's PacketClient unpacks it. Supported: 3.0 and 3.1 (identical frames), 4.0 (= 3.x)
//! and 4.1+ (a byte count after every section count, the assets section, precision timestamps;
//! 4.2 and 4.3 frames are laid out as 4.1).

use crate::error::{DecodeError, EncodeError, Section};
use crate::version::Version;
use crate::wire::{Reader, Writer};

/// Bytes of one rigid body on the wire in NatNet 3.x/4.x (id, position, orientation, mean error,
/// params).
pub const RIGID_BODY_BYTES: usize = 38;
/// Bytes of one labeled (or asset) marker in NatNet 3.x/4.x.
pub const LABELED_MARKER_BYTES: usize = 26;

/// One frame of motion-capture data, fully decoded.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameOfData {
    /// Motive's frame number.
    pub frame_number: i32,
    /// Marker sets: the markers of each named model, as measured.
    pub marker_sets: Vec<MarkerSet>,
    /// Legacy unlabeled ("other") marker positions (m).
    pub unlabeled_markers: Vec<[f32; 3]>,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBody>,
    /// Skeletons.
    pub skeletons: Vec<Skeleton>,
    /// Assets (NatNet 4.1+ only; always empty for earlier versions).
    pub assets: Vec<Asset>,
    /// Labeled markers (all markers with an id, including unlabeled point-cloud ones).
    pub labeled_markers: Vec<LabeledMarker>,
    /// Force plates: per plate, per channel, the samples of this mocap frame.
    pub force_plates: Vec<AnalogData>,
    /// Other devices (e.g. NI-DAQ), same layout as force plates.
    pub devices: Vec<AnalogData>,
    /// SMPTE timecode (hours, minutes, seconds, frame in the 4 bytes, high to low).
    pub timecode: u32,
    /// Timecode subframe.
    pub timecode_subframe: u32,
    /// Motive's timestamp (s since the start of streaming or of the take).
    pub timestamp: f64,
    /// Camera mid-exposure time, in ticks of the server's high-resolution clock
    /// ([`crate::ServerInfo::high_res_clock_frequency`]).
    pub camera_mid_exposure: u64,
    /// When the camera data reached Motive, in ticks.
    pub camera_data_received: u64,
    /// When Motive sent the frame, in ticks.
    pub transmit: u64,
    /// Precision (e.g. PTP) timestamp: present exactly in 4.1+ frames.
    pub precision_timestamp: Option<PrecisionTimestamp>,
    /// Frame flags ([`FrameParams::RECORDING`], …).
    pub params: FrameParams,
}

/// A marker set: a model's name and its markers' positions (m).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerSet {
    /// Model name ("all" is Motive's set of every labeled marker).
    pub name: String,
    /// Marker positions (m).
    pub markers: Vec<[f32; 3]>,
}

/// One rigid body's pose in a frame (38 bytes on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigidBody {
    /// Streaming id (names come from MODELDEF). Skeleton bones: `skeleton_id << 16 | bone_id`.
    pub id: i32,
    /// Position (m), in Motive's frame (Y up by default).
    pub position: [f32; 3],
    /// Orientation quaternion, scalar last: `[qx, qy, qz, qw]`.
    pub orientation: [f32; 4],
    /// Mean marker error (m).
    pub mean_error: f32,
    /// Flags; bit [`RigidBody::TRACKING_VALID`].
    pub params: u16,
}

impl RigidBody {
    /// `params` bit: the rigid body was tracked in this frame.
    pub const TRACKING_VALID: u16 = 0x01;

    /// Whether the rigid body was tracked in this frame (otherwise the pose is stale or zero).
    pub fn tracking_valid(&self) -> bool {
        self.params & Self::TRACKING_VALID != 0
    }
}

/// A skeleton: its id and its bones as rigid bodies.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Skeleton {
    /// Skeleton id.
    pub id: i32,
    /// Bones (rigid body ids are `id << 16 | bone_id`).
    pub bones: Vec<RigidBody>,
}

/// An asset (NatNet 4.1+, e.g. a trained markerset): its rigid bodies and markers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Asset {
    /// Asset id.
    pub id: i32,
    /// Rigid bodies of the asset.
    pub rigid_bodies: Vec<RigidBody>,
    /// Markers of the asset.
    pub markers: Vec<LabeledMarker>,
}

/// A labeled marker (26 bytes on the wire); also the layout of asset markers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LabeledMarker {
    /// Id: `model_id << 16 | marker_id` for passive markers of a model, else a point-cloud or
    /// active id.
    pub id: i32,
    /// Position (m).
    pub position: [f32; 3],
    /// Marker size (m).
    pub size: f32,
    /// Flags ([`LabeledMarker::OCCLUDED`], …).
    pub params: u16,
    /// Residual (m).
    pub residual: f32,
}

impl LabeledMarker {
    /// `params`: not visible in this frame.
    pub const OCCLUDED: u16 = 0x01;
    /// `params`: position from the point-cloud solve.
    pub const POINT_CLOUD_SOLVED: u16 = 0x02;
    /// `params`: position from the model solve.
    pub const MODEL_SOLVED: u16 = 0x04;
    /// `params`: has an associated model.
    pub const HAS_MODEL: u16 = 0x08;
    /// `params`: unlabeled, with a point-cloud id.
    pub const UNLABELED: u16 = 0x10;
    /// `params`: an active (LED) marker.
    pub const ACTIVE: u16 = 0x20;

    /// The model part of the id (`id >> 16`).
    pub fn model_id(&self) -> i32 {
        self.id >> 16
    }

    /// The marker part of the id (`id & 0xFFFF`).
    pub fn marker_id(&self) -> i32 {
        self.id & 0xFFFF
    }

    /// Whether the marker was occluded in this frame.
    pub fn occluded(&self) -> bool {
        self.params & Self::OCCLUDED != 0
    }
}

/// Analog samples of a force plate or device: per channel, the samples of this mocap frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AnalogData {
    /// Plate or device id.
    pub id: i32,
    /// Per channel, its samples.
    pub channels: Vec<Vec<f32>>,
}

/// The 4.1+ precision timestamp (e.g. from PTP): whole seconds and fraction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PrecisionTimestamp {
    /// Whole seconds.
    pub seconds: u32,
    /// Fractional seconds, in units of 2⁻³² s.
    pub fraction: u32,
}

impl PrecisionTimestamp {
    /// As seconds.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.seconds) + f64::from(self.fraction) / 4_294_967_296.0
    }
}

/// The frame suffix flags (`i16 params` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameParams(pub u16);

impl FrameParams {
    /// Motive is recording.
    pub const RECORDING: u16 = 0x01;
    /// The list of actively tracked models changed: request MODELDEF again.
    pub const MODELS_CHANGED: u16 = 0x02;
    /// The bitstream version changed (after a `Bitstream,…` request).
    pub const BITSTREAM_CHANGED: u16 = 0x04;

    /// Whether Motive is recording.
    pub fn recording(self) -> bool {
        self.0 & Self::RECORDING != 0
    }

    /// Whether the tracked model list changed.
    pub fn models_changed(self) -> bool {
        self.0 & Self::MODELS_CHANGED != 0
    }

    /// Whether the bitstream version changed.
    pub fn bitstream_changed(self) -> bool {
        self.0 & Self::BITSTREAM_CHANGED != 0
    }
}

/// Minimum bytes of each element, for bounding counts before allocating.
const MARKER_SET_MIN: usize = 1 + 4;
const VEC3_BYTES: usize = 12;
const SKELETON_MIN: usize = 8;
const ASSET_MIN: usize = 12;
const ANALOG_MIN: usize = 8;

/// Reads a section's element count, its 4.1+ byte count, the elements, and checks the byte count.
fn section<T>(
    r: &mut Reader<'_>,
    version: Version,
    section: Section,
    min_element_bytes: usize,
    mut element: impl FnMut(&mut Reader<'_>) -> Result<T, DecodeError>,
) -> Result<Vec<T>, DecodeError> {
    r.section = section;
    let count = r.i32()?;
    let declared = if version.has_byte_counts() { Some(r.i32()?) } else { None };
    let n = r.check_count(count, min_element_bytes)?;
    let start = r.position();
    let mut items = Vec::with_capacity(n);
    for _ in 0..n {
        items.push(element(r)?);
    }
    if let Some(declared) = declared {
        let actual = r.position() - start;
        if usize::try_from(declared) != Ok(actual) {
            return Err(DecodeError::ByteCountMismatch { section, declared, actual });
        }
    }
    Ok(items)
}

fn read_rigid_body(r: &mut Reader<'_>) -> Result<RigidBody, DecodeError> {
    Ok(RigidBody { id: r.i32()?, position: r.vec3()?, orientation: r.vec4()?, mean_error: r.f32()?, params: r.u16()? })
}

fn read_labeled_marker(r: &mut Reader<'_>) -> Result<LabeledMarker, DecodeError> {
    Ok(LabeledMarker { id: r.i32()?, position: r.vec3()?, size: r.f32()?, params: r.u16()?, residual: r.f32()? })
}

fn read_analog(r: &mut Reader<'_>) -> Result<AnalogData, DecodeError> {
    let id = r.i32()?;
    let n_channels = r.count(4)?;
    let mut channels = Vec::with_capacity(n_channels);
    for _ in 0..n_channels {
        let n = r.count(4)?;
        let mut samples = Vec::with_capacity(n);
        for _ in 0..n {
            samples.push(r.f32()?);
        }
        channels.push(samples);
    }
    Ok(AnalogData { id, channels })
}

/// Decodes a FRAMEOFDATA payload (the bytes after the header) of the given version.
pub(crate) fn decode_frame_payload(payload: &[u8], version: Version) -> Result<FrameOfData, DecodeError> {
    version.check_decode()?;
    let r = &mut Reader::new(payload, Section::FramePrefix);
    let frame_number = r.i32()?;
    let marker_sets = section(r, version, Section::MarkerSets, MARKER_SET_MIN, |r| {
        let name = r.cstring()?;
        let n = r.count(VEC3_BYTES)?;
        let mut markers = Vec::with_capacity(n);
        for _ in 0..n {
            markers.push(r.vec3()?);
        }
        Ok(MarkerSet { name, markers })
    })?;
    let unlabeled_markers = section(r, version, Section::UnlabeledMarkers, VEC3_BYTES, |r| r.vec3())?;
    let rigid_bodies = section(r, version, Section::RigidBodies, RIGID_BODY_BYTES, read_rigid_body)?;
    let skeletons = section(r, version, Section::Skeletons, SKELETON_MIN, |r| {
        let id = r.i32()?;
        let n = r.count(RIGID_BODY_BYTES)?;
        let mut bones = Vec::with_capacity(n);
        for _ in 0..n {
            bones.push(read_rigid_body(r)?);
        }
        Ok(Skeleton { id, bones })
    })?;
    let assets = if version.has_byte_counts() {
        section(r, version, Section::Assets, ASSET_MIN, |r| {
            let id = r.i32()?;
            let n = r.count(RIGID_BODY_BYTES)?;
            let mut rigid_bodies = Vec::with_capacity(n);
            for _ in 0..n {
                rigid_bodies.push(read_rigid_body(r)?);
            }
            let n = r.count(LABELED_MARKER_BYTES)?;
            let mut markers = Vec::with_capacity(n);
            for _ in 0..n {
                markers.push(read_labeled_marker(r)?);
            }
            Ok(Asset { id, rigid_bodies, markers })
        })?
    } else {
        Vec::new()
    };
    let labeled_markers = section(r, version, Section::LabeledMarkers, LABELED_MARKER_BYTES, read_labeled_marker)?;
    let force_plates = section(r, version, Section::ForcePlates, ANALOG_MIN, read_analog)?;
    let devices = section(r, version, Section::Devices, ANALOG_MIN, read_analog)?;

    r.section = Section::Suffix;
    let timecode = r.u32()?;
    let timecode_subframe = r.u32()?;
    let timestamp = r.f64()?;
    let camera_mid_exposure = r.u64()?;
    let camera_data_received = r.u64()?;
    let transmit = r.u64()?;
    let precision_timestamp = if version.has_byte_counts() {
        Some(PrecisionTimestamp { seconds: r.u32()?, fraction: r.u32()? })
    } else {
        None
    };
    let params = FrameParams(r.u16()?);
    // End-of-data tag: always 0 from Motive; its value is not checked (the SDK ignores it).
    let _end_of_data = r.i32()?;
    r.finish()?;

    Ok(FrameOfData {
        frame_number,
        marker_sets,
        unlabeled_markers,
        rigid_bodies,
        skeletons,
        assets,
        labeled_markers,
        force_plates,
        devices,
        timecode,
        timecode_subframe,
        timestamp,
        camera_mid_exposure,
        camera_data_received,
        transmit,
        precision_timestamp,
        params,
    })
}

fn write_section<T>(
    w: &mut Writer,
    version: Version,
    items: &[T],
    mut element: impl FnMut(&mut Writer, &T) -> Result<(), EncodeError>,
) -> Result<(), EncodeError> {
    w.count(items.len())?;
    let at = version.has_byte_counts().then(|| w.reserve_i32());
    for item in items {
        element(w, item)?;
    }
    if let Some(at) = at {
        w.patch_byte_count(at)?;
    }
    Ok(())
}

fn write_rigid_body(w: &mut Writer, rb: &RigidBody) {
    w.i32(rb.id);
    w.f32s(&rb.position);
    w.f32s(&rb.orientation);
    w.f32(rb.mean_error);
    w.u16(rb.params);
}

fn write_labeled_marker(w: &mut Writer, m: &LabeledMarker) {
    w.i32(m.id);
    w.f32s(&m.position);
    w.f32(m.size);
    w.u16(m.params);
    w.f32(m.residual);
}

fn write_analog(w: &mut Writer, a: &AnalogData) -> Result<(), EncodeError> {
    w.i32(a.id);
    w.count(a.channels.len())?;
    for channel in &a.channels {
        w.count(channel.len())?;
        w.f32s(channel);
    }
    Ok(())
}

/// Encodes a FRAMEOFDATA packet (header included) as the given version.
pub(crate) fn encode_frame_into(w: &mut Writer, frame: &FrameOfData, version: Version) -> Result<(), EncodeError> {
    version.check_encode()?;
    if !version.has_byte_counts() && !frame.assets.is_empty() {
        return Err(EncodeError::NotRepresentable { field: "assets", version, reason: "assets need NatNet 4.1+" });
    }
    if version.has_byte_counts() != frame.precision_timestamp.is_some() {
        return Err(EncodeError::NotRepresentable {
            field: "precision_timestamp",
            version,
            reason: "present exactly in NatNet 4.1+ frames",
        });
    }
    w.i32(frame.frame_number);
    write_section(w, version, &frame.marker_sets, |w, set| {
        w.cstring("marker set name", &set.name)?;
        w.count(set.markers.len())?;
        for m in &set.markers {
            w.f32s(m);
        }
        Ok(())
    })?;
    write_section(w, version, &frame.unlabeled_markers, |w, m| {
        w.f32s(m);
        Ok(())
    })?;
    write_section(w, version, &frame.rigid_bodies, |w, rb| {
        write_rigid_body(w, rb);
        Ok(())
    })?;
    write_section(w, version, &frame.skeletons, |w, s| {
        w.i32(s.id);
        w.count(s.bones.len())?;
        for rb in &s.bones {
            write_rigid_body(w, rb);
        }
        Ok(())
    })?;
    if version.has_byte_counts() {
        write_section(w, version, &frame.assets, |w, a| {
            w.i32(a.id);
            w.count(a.rigid_bodies.len())?;
            for rb in &a.rigid_bodies {
                write_rigid_body(w, rb);
            }
            w.count(a.markers.len())?;
            for m in &a.markers {
                write_labeled_marker(w, m);
            }
            Ok(())
        })?;
    }
    write_section(w, version, &frame.labeled_markers, |w, m| {
        write_labeled_marker(w, m);
        Ok(())
    })?;
    write_section(w, version, &frame.force_plates, write_analog)?;
    write_section(w, version, &frame.devices, write_analog)?;
    w.u32(frame.timecode);
    w.u32(frame.timecode_subframe);
    w.f64(frame.timestamp);
    w.u64(frame.camera_mid_exposure);
    w.u64(frame.camera_data_received);
    w.u64(frame.transmit);
    if let Some(p) = frame.precision_timestamp {
        w.u32(p.seconds);
        w.u32(p.fraction);
    }
    w.u16(frame.params.0);
    w.i32(0);
    Ok(())
}
