//! MODELDEF (message 5): data descriptions (marker sets, rigid bodies, skeletons, force plates,
//! devices, cameras, assets), their decoder and encoder.
//!
//! Layout: `i32 nDatasets`, then per dataset `i32 type`, [`i32 sizeInBytes` 4.1+], body. Rigid
//! body descriptions: [name], id, parent id, offset, [4.2+ quaternion offset], then (3.0+) the
//! markers' positions, active labels and (4.0+) names.

use std::collections::BTreeMap;

use crate::error::{DecodeError, EncodeError, Section};
use crate::version::Version;
use crate::wire::{Reader, Writer};

/// The data descriptions of a MODELDEF message, in wire order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelDefinitions {
    /// Every description, in the order the server sent them.
    pub descriptions: Vec<DataDescription>,
}

impl ModelDefinitions {
    /// The top-level rigid body descriptions.
    pub fn rigid_bodies(&self) -> impl Iterator<Item = &RigidBodyDescription> {
        self.descriptions.iter().filter_map(|d| match d {
            DataDescription::RigidBody(rb) => Some(rb),
            _ => None,
        })
    }

    /// Rigid body id → name, for the top-level rigid bodies (the ids of [`crate::RigidBody::id`]).
    pub fn rigid_body_names(&self) -> BTreeMap<i32, String> {
        self.rigid_bodies().map(|rb| (rb.id, rb.name.clone())).collect()
    }
}

/// One data description.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum DataDescription {
    /// Type 0.
    MarkerSet(MarkerSetDescription),
    /// Type 1.
    RigidBody(RigidBodyDescription),
    /// Type 2.
    Skeleton(SkeletonDescription),
    /// Type 3.
    ForcePlate(ForcePlateDescription),
    /// Type 4.
    Device(DeviceDescription),
    /// Type 5.
    Camera(CameraDescription),
    /// Type 6.
    Asset(AssetDescription),
    /// A type this crate does not know, kept raw; only possible in 4.1+ where its size is given.
    Unknown {
        /// Type id on the wire.
        type_id: i32,
        /// The description's bytes.
        data: Vec<u8>,
    },
}

impl DataDescription {
    /// The type id on the wire.
    pub fn type_id(&self) -> i32 {
        match self {
            DataDescription::MarkerSet(_) => 0,
            DataDescription::RigidBody(_) => 1,
            DataDescription::Skeleton(_) => 2,
            DataDescription::ForcePlate(_) => 3,
            DataDescription::Device(_) => 4,
            DataDescription::Camera(_) => 5,
            DataDescription::Asset(_) => 6,
            DataDescription::Unknown { type_id, .. } => *type_id,
        }
    }
}

/// A marker set: its name and marker names.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerSetDescription {
    /// Set name.
    pub name: String,
    /// Marker names.
    pub marker_names: Vec<String>,
}

/// A rigid body definition.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RigidBodyDescription {
    /// Name (as in Motive's asset list).
    pub name: String,
    /// Streaming id, as in frames.
    pub id: i32,
    /// Parent id, −1 if none.
    pub parent_id: i32,
    /// Offset from the parent (m).
    pub offset: [f32; 3],
    /// Orientation offset `[qx, qy, qz, qw]`: present exactly in 4.2+.
    pub orientation_offset: Option<[f32; 4]>,
    /// The markers that define the body.
    pub markers: Vec<RigidBodyMarkerDescription>,
}

/// One marker of a rigid body definition.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RigidBodyMarkerDescription {
    /// Position in the body frame (m).
    pub position: [f32; 3],
    /// Required active label (0 for passive markers).
    pub active_label: i32,
    /// Marker name: present exactly in 4.0+.
    pub name: Option<String>,
}

/// A skeleton: its name, id and bones.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SkeletonDescription {
    /// Name.
    pub name: String,
    /// Skeleton id.
    pub id: i32,
    /// Bones as rigid body descriptions.
    pub bones: Vec<RigidBodyDescription>,
}

/// A force plate.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ForcePlateDescription {
    /// Plate id.
    pub id: i32,
    /// Serial number.
    pub serial_number: String,
    /// Width (m).
    pub width: f32,
    /// Length (m).
    pub length: f32,
    /// Electrical centre offset (m).
    pub origin: [f32; 3],
    /// 12 × 12 calibration matrix, row-major.
    pub calibration_matrix: Box<[[f32; 12]; 12]>,
    /// The 4 corners (m).
    pub corners: [[f32; 3]; 4],
    /// Plate type.
    pub plate_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channel_names: Vec<String>,
}

/// A peripheral device (e.g. NI-DAQ).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DeviceDescription {
    /// Device id.
    pub id: i32,
    /// Name.
    pub name: String,
    /// Serial number.
    pub serial_number: String,
    /// Device type.
    pub device_type: i32,
    /// Channel data type.
    pub channel_data_type: i32,
    /// Channel names.
    pub channel_names: Vec<String>,
}

/// A camera.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraDescription {
    /// Name.
    pub name: String,
    /// Position (m).
    pub position: [f32; 3],
    /// Orientation `[qx, qy, qz, qw]`.
    pub orientation: [f32; 4],
}

/// An asset (4.1+ in practice): rigid bodies and markers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AssetDescription {
    /// Name.
    pub name: String,
    /// Asset type.
    pub asset_type: i32,
    /// Asset id.
    pub id: i32,
    /// Rigid bodies.
    pub rigid_bodies: Vec<RigidBodyDescription>,
    /// Markers.
    pub markers: Vec<AssetMarkerDescription>,
}

/// A marker of an asset.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AssetMarkerDescription {
    /// Name.
    pub name: String,
    /// Marker id.
    pub id: i32,
    /// Initial position (m).
    pub position: [f32; 3],
    /// Size (m).
    pub size: f32,
    /// Flags.
    pub params: u16,
}

const RB_DESCRIPTION_MIN: usize = 1 + 4 + 4 + 12 + 4;
const FORCE_PLATE_CHANNEL_MIN: usize = 1;

fn strings(r: &mut Reader<'_>) -> Result<Vec<String>, DecodeError> {
    let n = r.count(1)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(r.cstring()?);
    }
    Ok(out)
}

fn read_rigid_body_description(r: &mut Reader<'_>, version: Version) -> Result<RigidBodyDescription, DecodeError> {
    let name = r.cstring()?;
    let id = r.i32()?;
    let parent_id = r.i32()?;
    let offset = r.vec3()?;
    let orientation_offset = if version.has_description_orientation() { Some(r.vec4()?) } else { None };
    let per_marker = 16 + usize::from(version.has_marker_names());
    let n = r.count(per_marker)?;
    let mut positions = Vec::with_capacity(n);
    for _ in 0..n {
        positions.push(r.vec3()?);
    }
    let mut labels = Vec::with_capacity(n);
    for _ in 0..n {
        labels.push(r.i32()?);
    }
    let mut markers = Vec::with_capacity(n);
    for (position, active_label) in positions.into_iter().zip(labels) {
        markers.push(RigidBodyMarkerDescription { position, active_label, name: None });
    }
    if version.has_marker_names() {
        for m in &mut markers {
            m.name = Some(r.cstring()?);
        }
    }
    Ok(RigidBodyDescription { name, id, parent_id, offset, orientation_offset, markers })
}

fn read_description(
    r: &mut Reader<'_>,
    version: Version,
    type_id: i32,
    size: Option<usize>,
) -> Result<DataDescription, DecodeError> {
    let d = match type_id {
        0 => {
            r.section = Section::MarkerSetDescription;
            DataDescription::MarkerSet(MarkerSetDescription { name: r.cstring()?, marker_names: strings(r)? })
        }
        1 => {
            r.section = Section::RigidBodyDescription;
            DataDescription::RigidBody(read_rigid_body_description(r, version)?)
        }
        2 => {
            r.section = Section::SkeletonDescription;
            let name = r.cstring()?;
            let id = r.i32()?;
            let n = r.count(RB_DESCRIPTION_MIN)?;
            let mut bones = Vec::with_capacity(n);
            for _ in 0..n {
                bones.push(read_rigid_body_description(r, version)?);
            }
            DataDescription::Skeleton(SkeletonDescription { name, id, bones })
        }
        3 => {
            r.section = Section::ForcePlateDescription;
            let id = r.i32()?;
            let serial_number = r.cstring()?;
            let width = r.f32()?;
            let length = r.f32()?;
            let origin = r.vec3()?;
            let mut calibration_matrix = Box::new([[0f32; 12]; 12]);
            for row in calibration_matrix.iter_mut() {
                for v in row.iter_mut() {
                    *v = r.f32()?;
                }
            }
            let mut corners = [[0f32; 3]; 4];
            for c in &mut corners {
                *c = r.vec3()?;
            }
            let plate_type = r.i32()?;
            let channel_data_type = r.i32()?;
            let n = r.count(FORCE_PLATE_CHANNEL_MIN)?;
            let mut channel_names = Vec::with_capacity(n);
            for _ in 0..n {
                channel_names.push(r.cstring()?);
            }
            DataDescription::ForcePlate(ForcePlateDescription {
                id,
                serial_number,
                width,
                length,
                origin,
                calibration_matrix,
                corners,
                plate_type,
                channel_data_type,
                channel_names,
            })
        }
        4 => {
            r.section = Section::DeviceDescription;
            DataDescription::Device(DeviceDescription {
                id: r.i32()?,
                name: r.cstring()?,
                serial_number: r.cstring()?,
                device_type: r.i32()?,
                channel_data_type: r.i32()?,
                channel_names: strings(r)?,
            })
        }
        5 => {
            r.section = Section::CameraDescription;
            DataDescription::Camera(CameraDescription {
                name: r.cstring()?,
                position: r.vec3()?,
                orientation: r.vec4()?,
            })
        }
        6 => {
            r.section = Section::AssetDescription;
            let name = r.cstring()?;
            let asset_type = r.i32()?;
            let id = r.i32()?;
            let n = r.count(RB_DESCRIPTION_MIN)?;
            let mut rigid_bodies = Vec::with_capacity(n);
            for _ in 0..n {
                rigid_bodies.push(read_rigid_body_description(r, version)?);
            }
            r.section = Section::AssetDescription;
            let n = r.count(1 + 4 + 12 + 4 + 2)?;
            let mut markers = Vec::with_capacity(n);
            for _ in 0..n {
                markers.push(AssetMarkerDescription {
                    name: r.cstring()?,
                    id: r.i32()?,
                    position: r.vec3()?,
                    size: r.f32()?,
                    params: r.u16()?,
                });
            }
            DataDescription::Asset(AssetDescription { name, asset_type, id, rigid_bodies, markers })
        }
        _ => match size {
            Some(size) => DataDescription::Unknown { type_id, data: r.take(size)?.to_vec() },
            None => return Err(DecodeError::UnknownDescriptionType { type_id }),
        },
    };
    Ok(d)
}

/// Decodes a MODELDEF payload (the bytes after the header) of the given version.
pub(crate) fn decode_model_definitions_payload(
    payload: &[u8],
    version: Version,
) -> Result<ModelDefinitions, DecodeError> {
    version.check_decode()?;
    let r = &mut Reader::new(payload, Section::ModelDef);
    let min_dataset = if version.has_byte_counts() { 8 } else { 4 };
    let n = r.count(min_dataset)?;
    let mut descriptions = Vec::with_capacity(n);
    for _ in 0..n {
        r.section = Section::ModelDef;
        let type_id = r.i32()?;
        let declared = if version.has_byte_counts() { Some(r.i32()?) } else { None };
        let size = match declared {
            Some(d) => match usize::try_from(d) {
                Ok(size) if size <= r.remaining() => Some(size),
                _ => {
                    return Err(DecodeError::ByteCountMismatch {
                        section: Section::ModelDef,
                        declared: d,
                        actual: r.remaining(),
                    });
                }
            },
            None => None,
        };
        let start = r.position();
        let d = read_description(r, version, type_id, size)?;
        if let (Some(declared), Some(size)) = (declared, size) {
            let actual = r.position() - start;
            if actual != size {
                return Err(DecodeError::ByteCountMismatch { section: r.section, declared, actual });
            }
        }
        descriptions.push(d);
    }
    r.section = Section::ModelDef;
    r.finish()?;
    Ok(ModelDefinitions { descriptions })
}

fn write_strings(w: &mut Writer, field: &'static str, items: &[String]) -> Result<(), EncodeError> {
    w.count(items.len())?;
    for s in items {
        w.cstring(field, s)?;
    }
    Ok(())
}

fn write_rigid_body_description(
    w: &mut Writer,
    rb: &RigidBodyDescription,
    version: Version,
) -> Result<(), EncodeError> {
    if rb.orientation_offset.is_some() != version.has_description_orientation() {
        return Err(EncodeError::NotRepresentable {
            field: "orientation_offset",
            version,
            reason: "present exactly in NatNet 4.2+",
        });
    }
    if rb.markers.iter().any(|m| m.name.is_some() != version.has_marker_names()) {
        return Err(EncodeError::NotRepresentable {
            field: "rigid body marker name",
            version,
            reason: "present exactly in NatNet 4.0+",
        });
    }
    w.cstring("rigid body name", &rb.name)?;
    w.i32(rb.id);
    w.i32(rb.parent_id);
    w.f32s(&rb.offset);
    if let Some(q) = &rb.orientation_offset {
        w.f32s(q);
    }
    w.count(rb.markers.len())?;
    for m in &rb.markers {
        w.f32s(&m.position);
    }
    for m in &rb.markers {
        w.i32(m.active_label);
    }
    for m in &rb.markers {
        if let Some(name) = &m.name {
            w.cstring("rigid body marker name", name)?;
        }
    }
    Ok(())
}

fn write_description(w: &mut Writer, d: &DataDescription, version: Version) -> Result<(), EncodeError> {
    match d {
        DataDescription::MarkerSet(m) => {
            w.cstring("marker set name", &m.name)?;
            write_strings(w, "marker name", &m.marker_names)?;
        }
        DataDescription::RigidBody(rb) => write_rigid_body_description(w, rb, version)?,
        DataDescription::Skeleton(s) => {
            w.cstring("skeleton name", &s.name)?;
            w.i32(s.id);
            w.count(s.bones.len())?;
            for b in &s.bones {
                write_rigid_body_description(w, b, version)?;
            }
        }
        DataDescription::ForcePlate(f) => {
            w.i32(f.id);
            w.cstring("force plate serial number", &f.serial_number)?;
            w.f32(f.width);
            w.f32(f.length);
            w.f32s(&f.origin);
            for row in f.calibration_matrix.iter() {
                w.f32s(row);
            }
            for c in &f.corners {
                w.f32s(c);
            }
            w.i32(f.plate_type);
            w.i32(f.channel_data_type);
            write_strings(w, "force plate channel name", &f.channel_names)?;
        }
        DataDescription::Device(dev) => {
            w.i32(dev.id);
            w.cstring("device name", &dev.name)?;
            w.cstring("device serial number", &dev.serial_number)?;
            w.i32(dev.device_type);
            w.i32(dev.channel_data_type);
            write_strings(w, "device channel name", &dev.channel_names)?;
        }
        DataDescription::Camera(c) => {
            w.cstring("camera name", &c.name)?;
            w.f32s(&c.position);
            w.f32s(&c.orientation);
        }
        DataDescription::Asset(a) => {
            w.cstring("asset name", &a.name)?;
            w.i32(a.asset_type);
            w.i32(a.id);
            w.count(a.rigid_bodies.len())?;
            for rb in &a.rigid_bodies {
                write_rigid_body_description(w, rb, version)?;
            }
            w.count(a.markers.len())?;
            for m in &a.markers {
                w.cstring("asset marker name", &m.name)?;
                w.i32(m.id);
                w.f32s(&m.position);
                w.f32(m.size);
                w.u16(m.params);
            }
        }
        DataDescription::Unknown { type_id, data } => {
            if !version.has_byte_counts() || (0..=6).contains(type_id) {
                return Err(EncodeError::NotRepresentable {
                    field: "unknown description",
                    version,
                    reason: "needs NatNet 4.1+ and a type id outside 0..=6",
                });
            }
            w.bytes(data);
        }
    }
    Ok(())
}

/// Encodes MODELDEF (header included) as the given version.
pub(crate) fn encode_model_definitions_into(
    w: &mut Writer,
    defs: &ModelDefinitions,
    version: Version,
) -> Result<(), EncodeError> {
    version.check_encode()?;
    w.count(defs.descriptions.len())?;
    for d in &defs.descriptions {
        w.i32(d.type_id());
        let at = version.has_byte_counts().then(|| w.reserve_i32());
        write_description(w, d, version)?;
        if let Some(at) = at {
            w.patch_byte_count(at)?;
        }
    }
    Ok(())
}
