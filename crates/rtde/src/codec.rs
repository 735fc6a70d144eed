//! Package types and the messages of both directions, encoded and decoded byte-exactly.
//!
//! Every package is `u16 size | u8 type | payload`, big-endian, where `size` counts the
//! whole package including the 3 header bytes. Data packages (`U`) are carried here as
//! raw payload; a [`Recipe`](crate::Recipe) turns them into typed values.

use std::fmt;

use crate::error::CodecError;
use crate::types::DataType;

/// Bytes in a package header (`u16 size`, `u8 type`).
pub const HEADER_LEN: usize = 3;
/// The guide's limit on a comma-separated name list in a setup request.
pub const MAX_NAME_LIST_LEN: usize = 2048;
/// The largest package a `u16` size field can state.
pub const MAX_PACKAGE_LEN: usize = u16::MAX as usize;

/// The eight RTDE package types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PackageType {
    /// `V` 0x56 REQUEST_PROTOCOL_VERSION.
    RequestProtocolVersion,
    /// `v` 0x76 GET_URCONTROL_VERSION.
    GetUrControlVersion,
    /// `M` 0x4D TEXT_MESSAGE.
    TextMessage,
    /// `U` 0x55 DATA_PACKAGE.
    DataPackage,
    /// `O` 0x4F CONTROL_PACKAGE_SETUP_OUTPUTS.
    SetupOutputs,
    /// `I` 0x49 CONTROL_PACKAGE_SETUP_INPUTS.
    SetupInputs,
    /// `S` 0x53 CONTROL_PACKAGE_START.
    Start,
    /// `P` 0x50 CONTROL_PACKAGE_PAUSE.
    Pause,
}

impl PackageType {
    /// The type byte on the wire.
    pub const fn byte(self) -> u8 {
        match self {
            PackageType::RequestProtocolVersion => b'V',
            PackageType::GetUrControlVersion => b'v',
            PackageType::TextMessage => b'M',
            PackageType::DataPackage => b'U',
            PackageType::SetupOutputs => b'O',
            PackageType::SetupInputs => b'I',
            PackageType::Start => b'S',
            PackageType::Pause => b'P',
        }
    }

    /// The type with this byte, if RTDE defines one.
    pub const fn from_byte(byte: u8) -> Option<PackageType> {
        Some(match byte {
            b'V' => PackageType::RequestProtocolVersion,
            b'v' => PackageType::GetUrControlVersion,
            b'M' => PackageType::TextMessage,
            b'U' => PackageType::DataPackage,
            b'O' => PackageType::SetupOutputs,
            b'I' => PackageType::SetupInputs,
            b'S' => PackageType::Start,
            b'P' => PackageType::Pause,
            _ => return None,
        })
    }
}

impl fmt::Display for PackageType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", char::from(self.byte()))
    }
}

/// The negotiated RTDE protocol version. A connection starts in v1 until a `V(2)` is
/// accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ProtocolVersion {
    /// Version 1: no recipe ids in data packages, no frequency in output setup.
    V1,
    /// Version 2.
    V2,
}

impl ProtocolVersion {
    /// The number sent in `V`.
    pub const fn number(self) -> u16 {
        match self {
            ProtocolVersion::V1 => 1,
            ProtocolVersion::V2 => 2,
        }
    }

    /// The version with this number, if supported.
    pub const fn from_number(n: u16) -> Option<ProtocolVersion> {
        match n {
            1 => Some(ProtocolVersion::V1),
            2 => Some(ProtocolVersion::V2),
            _ => None,
        }
    }
}

/// The controller software version from a `v` reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ControllerVersion {
    /// Major (3 = CB3, 5 = e-Series).
    pub major: u32,
    /// Minor.
    pub minor: u32,
    /// Bugfix.
    pub bugfix: u32,
    /// Build.
    pub build: u32,
}

impl fmt::Display for ControllerVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}.{}", self.major, self.minor, self.bugfix, self.build)
    }
}

/// Severity of a text message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageLevel {
    /// 0.
    Exception,
    /// 1.
    Error,
    /// 2.
    Warning,
    /// 3.
    Info,
    /// Any other byte, kept as received.
    Other(u8),
}

impl MessageLevel {
    /// The byte on the wire.
    pub const fn byte(self) -> u8 {
        match self {
            MessageLevel::Exception => 0,
            MessageLevel::Error => 1,
            MessageLevel::Warning => 2,
            MessageLevel::Info => 3,
            MessageLevel::Other(b) => b,
        }
    }

    /// The level for a byte.
    pub const fn from_byte(b: u8) -> MessageLevel {
        match b {
            0 => MessageLevel::Exception,
            1 => MessageLevel::Error,
            2 => MessageLevel::Warning,
            3 => MessageLevel::Info,
            other => MessageLevel::Other(other),
        }
    }
}

/// A text message (`M`), in either direction.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextMessage {
    /// The text (v2: at most 255 bytes).
    pub message: String,
    /// Who sent it (v2: at most 255 bytes; v1 has no source and decodes as empty).
    pub source: String,
    /// Severity.
    pub level: MessageLevel,
}

impl TextMessage {
    /// Appends the payload (no header) for `version`.
    fn encode_payload(&self, version: ProtocolVersion, out: &mut Vec<u8>) -> Result<(), CodecError> {
        match version {
            ProtocolVersion::V2 => {
                let m = short_len(&self.message, "text message")?;
                let s = short_len(&self.source, "text message source")?;
                out.push(m);
                out.extend_from_slice(self.message.as_bytes());
                out.push(s);
                out.extend_from_slice(self.source.as_bytes());
                out.push(self.level.byte());
            }
            ProtocolVersion::V1 => {
                out.push(self.level.byte());
                out.extend_from_slice(self.message.as_bytes());
            }
        }
        Ok(())
    }

    /// Decodes a payload (no header) of `version`.
    pub fn decode(payload: &[u8], version: ProtocolVersion) -> Result<TextMessage, CodecError> {
        match version {
            ProtocolVersion::V2 => {
                let mut r = Reader::new(payload, "text message");
                let m = usize::from(r.u8()?);
                let message = utf8(r.take(m)?, "text message")?;
                let s = usize::from(r.u8()?);
                let source = utf8(r.take(s)?, "text message source")?;
                let level = MessageLevel::from_byte(r.u8()?);
                r.finish()?;
                Ok(TextMessage { message, source, level })
            }
            ProtocolVersion::V1 => {
                let (level, text) = payload.split_first().ok_or(CodecError::Truncated {
                    what: "text message",
                    needed: 1,
                    available: 0,
                })?;
                Ok(TextMessage {
                    message: utf8(text, "text message")?,
                    source: String::new(),
                    level: MessageLevel::from_byte(*level),
                })
            }
        }
    }
}

/// One slot of a setup reply: the variable's type, or why it was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SetupSlot {
    /// Accepted with this type.
    Type(DataType),
    /// `NOT_FOUND`: the controller has no such variable.
    NotFound,
    /// `IN_USE`: the input is held by a fieldbus or another client.
    InUse,
}

impl SetupSlot {
    /// The text in a reply.
    pub const fn name(self) -> &'static str {
        match self {
            SetupSlot::Type(t) => t.name(),
            SetupSlot::NotFound => "NOT_FOUND",
            SetupSlot::InUse => "IN_USE",
        }
    }

    fn parse(s: &str) -> Result<SetupSlot, CodecError> {
        match s {
            "NOT_FOUND" => Ok(SetupSlot::NotFound),
            "IN_USE" => Ok(SetupSlot::InUse),
            other => DataType::from_name(other)
                .map(SetupSlot::Type)
                .ok_or_else(|| CodecError::UnknownTypeName(other.to_owned())),
        }
    }
}

/// A data package's recipe id (absent in v1) and its undecoded values.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawData {
    /// The recipe id (`None` in protocol v1).
    pub recipe_id: Option<u8>,
    /// The values' bytes, in recipe order.
    pub payload: Vec<u8>,
}

/// A package sent by a client to the controller.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientMessage {
    /// `V`: ask for this protocol version.
    RequestProtocolVersion(u16),
    /// `v`: ask for the controller version.
    GetUrControlVersion,
    /// `O`: set up the output recipe (frequency only in v2).
    SetupOutputs {
        /// Output frequency in Hz (`None` in v1).
        frequency: Option<f64>,
        /// Variable names.
        names: Vec<String>,
    },
    /// `I`: set up one input recipe.
    SetupInputs {
        /// Variable names.
        names: Vec<String>,
    },
    /// `S`: start streaming.
    Start,
    /// `P`: pause streaming.
    Pause,
    /// `M`: a text message.
    Text(TextMessage),
    /// `U`: input values for a recipe.
    Data(RawData),
}

/// A package sent by the controller to a client.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerMessage {
    /// `V` reply.
    ProtocolVersionReply {
        /// Whether the requested version was accepted.
        accepted: bool,
    },
    /// `v` reply.
    UrControlVersion(ControllerVersion),
    /// `O` reply: recipe id (`None` in v1) and one slot per requested name.
    SetupOutputsReply {
        /// The output recipe id (0 = refused; `None` in v1).
        recipe_id: Option<u8>,
        /// One slot per requested name.
        slots: Vec<SetupSlot>,
    },
    /// `I` reply.
    SetupInputsReply {
        /// The input recipe id (0 = refused).
        recipe_id: u8,
        /// One slot per requested name.
        slots: Vec<SetupSlot>,
    },
    /// `S` reply.
    StartReply {
        /// Whether streaming started.
        accepted: bool,
    },
    /// `P` reply.
    PauseReply {
        /// Whether streaming paused.
        accepted: bool,
    },
    /// `M`: a text message.
    Text(TextMessage),
    /// `U`: output values for a recipe.
    Data(RawData),
}

impl ClientMessage {
    /// The package type.
    pub fn package_type(&self) -> PackageType {
        match self {
            ClientMessage::RequestProtocolVersion(_) => PackageType::RequestProtocolVersion,
            ClientMessage::GetUrControlVersion => PackageType::GetUrControlVersion,
            ClientMessage::SetupOutputs { .. } => PackageType::SetupOutputs,
            ClientMessage::SetupInputs { .. } => PackageType::SetupInputs,
            ClientMessage::Start => PackageType::Start,
            ClientMessage::Pause => PackageType::Pause,
            ClientMessage::Text(_) => PackageType::TextMessage,
            ClientMessage::Data(_) => PackageType::DataPackage,
        }
    }

    /// Appends the whole package (header included) as sent under `version`. In v1 the
    /// output frequency and data recipe ids are not sent even when present.
    pub fn encode(&self, version: ProtocolVersion, out: &mut Vec<u8>) -> Result<(), CodecError> {
        let start = begin_package(out, self.package_type());
        let v2 = version == ProtocolVersion::V2;
        match self {
            ClientMessage::RequestProtocolVersion(n) => out.extend_from_slice(&n.to_be_bytes()),
            ClientMessage::GetUrControlVersion | ClientMessage::Start | ClientMessage::Pause => {}
            ClientMessage::SetupOutputs { frequency, names } => {
                if v2 {
                    out.extend_from_slice(&frequency.unwrap_or(0.0).to_be_bytes());
                }
                push_name_list(names, out)?;
            }
            ClientMessage::SetupInputs { names } => push_name_list(names, out)?,
            ClientMessage::Text(t) => t.encode_payload(version, out)?,
            ClientMessage::Data(d) => push_raw_data(d, v2, out),
        }
        finish_package(out, start)
    }

    /// Decodes a payload of type `package_type` received under `version`.
    pub fn decode(
        package_type: PackageType,
        payload: &[u8],
        version: ProtocolVersion,
    ) -> Result<ClientMessage, CodecError> {
        let v2 = version == ProtocolVersion::V2;
        Ok(match package_type {
            PackageType::RequestProtocolVersion => {
                exact(payload, 2, "protocol version request")?;
                ClientMessage::RequestProtocolVersion(u16::from_be_bytes([payload[0], payload[1]]))
            }
            PackageType::GetUrControlVersion => {
                exact(payload, 0, "controller version request")?;
                ClientMessage::GetUrControlVersion
            }
            PackageType::Start => {
                exact(payload, 0, "start request")?;
                ClientMessage::Start
            }
            PackageType::Pause => {
                exact(payload, 0, "pause request")?;
                ClientMessage::Pause
            }
            PackageType::SetupOutputs => {
                if v2 {
                    let mut r = Reader::new(payload, "output setup request");
                    let frequency = f64::from_be_bytes(r.array8()?);
                    let names = parse_name_list(r.rest(), "output setup names")?;
                    ClientMessage::SetupOutputs { frequency: Some(frequency), names }
                } else {
                    let names = parse_name_list(payload, "output setup names")?;
                    ClientMessage::SetupOutputs { frequency: None, names }
                }
            }
            PackageType::SetupInputs => {
                ClientMessage::SetupInputs { names: parse_name_list(payload, "input setup names")? }
            }
            PackageType::TextMessage => ClientMessage::Text(TextMessage::decode(payload, version)?),
            PackageType::DataPackage => ClientMessage::Data(split_raw_data(payload, v2)?),
        })
    }
}

impl ControllerMessage {
    /// The package type.
    pub fn package_type(&self) -> PackageType {
        match self {
            ControllerMessage::ProtocolVersionReply { .. } => PackageType::RequestProtocolVersion,
            ControllerMessage::UrControlVersion(_) => PackageType::GetUrControlVersion,
            ControllerMessage::SetupOutputsReply { .. } => PackageType::SetupOutputs,
            ControllerMessage::SetupInputsReply { .. } => PackageType::SetupInputs,
            ControllerMessage::StartReply { .. } => PackageType::Start,
            ControllerMessage::PauseReply { .. } => PackageType::Pause,
            ControllerMessage::Text(_) => PackageType::TextMessage,
            ControllerMessage::Data(_) => PackageType::DataPackage,
        }
    }

    /// Appends the whole package (header included) as sent under `version`.
    pub fn encode(&self, version: ProtocolVersion, out: &mut Vec<u8>) -> Result<(), CodecError> {
        let start = begin_package(out, self.package_type());
        let v2 = version == ProtocolVersion::V2;
        match self {
            ControllerMessage::ProtocolVersionReply { accepted }
            | ControllerMessage::StartReply { accepted }
            | ControllerMessage::PauseReply { accepted } => out.push(u8::from(*accepted)),
            ControllerMessage::UrControlVersion(v) => {
                for n in [v.major, v.minor, v.bugfix, v.build] {
                    out.extend_from_slice(&n.to_be_bytes());
                }
            }
            ControllerMessage::SetupOutputsReply { recipe_id, slots } => {
                if v2 {
                    out.push(recipe_id.unwrap_or(0));
                }
                push_slot_list(slots, out);
            }
            ControllerMessage::SetupInputsReply { recipe_id, slots } => {
                out.push(*recipe_id);
                push_slot_list(slots, out);
            }
            ControllerMessage::Text(t) => t.encode_payload(version, out)?,
            ControllerMessage::Data(d) => push_raw_data(d, v2, out),
        }
        finish_package(out, start)
    }

    /// Decodes a payload of type `package_type` received under `version`.
    pub fn decode(
        package_type: PackageType,
        payload: &[u8],
        version: ProtocolVersion,
    ) -> Result<ControllerMessage, CodecError> {
        let v2 = version == ProtocolVersion::V2;
        Ok(match package_type {
            PackageType::RequestProtocolVersion => {
                exact(payload, 1, "protocol version reply")?;
                ControllerMessage::ProtocolVersionReply { accepted: payload[0] != 0 }
            }
            PackageType::GetUrControlVersion => {
                exact(payload, 16, "controller version reply")?;
                let w = |i: usize| {
                    u32::from_be_bytes([payload[4 * i], payload[4 * i + 1], payload[4 * i + 2], payload[4 * i + 3]])
                };
                ControllerMessage::UrControlVersion(ControllerVersion {
                    major: w(0),
                    minor: w(1),
                    bugfix: w(2),
                    build: w(3),
                })
            }
            PackageType::Start => {
                exact(payload, 1, "start reply")?;
                ControllerMessage::StartReply { accepted: payload[0] != 0 }
            }
            PackageType::Pause => {
                exact(payload, 1, "pause reply")?;
                ControllerMessage::PauseReply { accepted: payload[0] != 0 }
            }
            PackageType::SetupOutputs => {
                if v2 {
                    let (id, rest) = split_id(payload, "output setup reply")?;
                    ControllerMessage::SetupOutputsReply { recipe_id: Some(id), slots: parse_slot_list(rest)? }
                } else {
                    ControllerMessage::SetupOutputsReply { recipe_id: None, slots: parse_slot_list(payload)? }
                }
            }
            PackageType::SetupInputs => {
                let (id, rest) = split_id(payload, "input setup reply")?;
                ControllerMessage::SetupInputsReply { recipe_id: id, slots: parse_slot_list(rest)? }
            }
            PackageType::TextMessage => ControllerMessage::Text(TextMessage::decode(payload, version)?),
            PackageType::DataPackage => ControllerMessage::Data(split_raw_data(payload, v2)?),
        })
    }
}

/// Splits one complete package into its type and payload, checking that the size field
/// equals `bytes.len()`.
pub fn split_package(bytes: &[u8]) -> Result<(PackageType, &[u8]), CodecError> {
    if bytes.len() < HEADER_LEN {
        return Err(CodecError::Truncated { what: "package header", needed: HEADER_LEN, available: bytes.len() });
    }
    let size = u16::from_be_bytes([bytes[0], bytes[1]]);
    if usize::from(size) < HEADER_LEN {
        return Err(CodecError::BadSize { size });
    }
    if usize::from(size) != bytes.len() {
        return Err(CodecError::SizeMismatch {
            what: "package size field",
            expected: bytes.len(),
            actual: usize::from(size),
        });
    }
    let package_type = PackageType::from_byte(bytes[2]).ok_or(CodecError::UnknownType(bytes[2]))?;
    Ok((package_type, &bytes[HEADER_LEN..]))
}

/// Pushes a header with a placeholder size; returns where the package starts.
pub(crate) fn begin_package(out: &mut Vec<u8>, package_type: PackageType) -> usize {
    let start = out.len();
    out.extend_from_slice(&[0, 0, package_type.byte()]);
    start
}

/// Writes the size of the package that began at `start`.
pub(crate) fn finish_package(out: &mut Vec<u8>, start: usize) -> Result<(), CodecError> {
    let len = out.len().saturating_sub(start);
    let Ok(size) = u16::try_from(len) else {
        out.truncate(start);
        return Err(CodecError::TooLarge { size: len, max: MAX_PACKAGE_LEN });
    };
    if let Some(slot) = out.get_mut(start..start + 2) {
        slot.copy_from_slice(&size.to_be_bytes());
    }
    Ok(())
}

fn push_raw_data(d: &RawData, v2: bool, out: &mut Vec<u8>) {
    if v2 {
        out.push(d.recipe_id.unwrap_or(0));
    }
    out.extend_from_slice(&d.payload);
}

fn split_raw_data(payload: &[u8], v2: bool) -> Result<RawData, CodecError> {
    if v2 {
        let (id, rest) = split_id(payload, "data package")?;
        Ok(RawData { recipe_id: Some(id), payload: rest.to_vec() })
    } else {
        Ok(RawData { recipe_id: None, payload: payload.to_vec() })
    }
}

/// Checks a variable name for a comma-separated list.
pub(crate) fn check_name(name: &str) -> Result<(), CodecError> {
    if name.is_empty() || !name.bytes().all(|b| b.is_ascii_graphic() && b != b',') {
        return Err(CodecError::InvalidName(name.to_owned()));
    }
    Ok(())
}

fn push_name_list(names: &[String], out: &mut Vec<u8>) -> Result<(), CodecError> {
    let mut len = 0usize;
    for (i, name) in names.iter().enumerate() {
        check_name(name)?;
        len += name.len() + usize::from(i > 0);
    }
    if len > MAX_NAME_LIST_LEN {
        return Err(CodecError::TooLong { what: "name list", len, max: MAX_NAME_LIST_LEN });
    }
    for (i, name) in names.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(name.as_bytes());
    }
    Ok(())
}

fn push_slot_list(slots: &[SetupSlot], out: &mut Vec<u8>) {
    for (i, slot) in slots.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(slot.name().as_bytes());
    }
}

/// Splits a comma-separated list; an empty payload is an empty list. One trailing comma
/// is ignored: ur_rtde (C++, also behind PyPI `ur-rtde`) ends its output name list with
/// one, and controllers accept that. Other items are kept as sent (an empty item stays
/// an empty name, which no table contains).
fn parse_name_list(bytes: &[u8], what: &'static str) -> Result<Vec<String>, CodecError> {
    let text = std::str::from_utf8(bytes).map_err(|_| CodecError::BadUtf8 { what })?;
    let text = text.strip_suffix(',').unwrap_or(text);
    if text.is_empty() {
        return Ok(Vec::new());
    }
    Ok(text.split(',').map(str::to_owned).collect())
}

fn parse_slot_list(bytes: &[u8]) -> Result<Vec<SetupSlot>, CodecError> {
    let text = std::str::from_utf8(bytes).map_err(|_| CodecError::BadUtf8 { what: "setup reply types" })?;
    if text.is_empty() {
        return Ok(Vec::new());
    }
    text.split(',').map(SetupSlot::parse).collect()
}

fn split_id<'a>(payload: &'a [u8], what: &'static str) -> Result<(u8, &'a [u8]), CodecError> {
    payload.split_first().map(|(id, rest)| (*id, rest)).ok_or(CodecError::Truncated { what, needed: 1, available: 0 })
}

fn exact(payload: &[u8], len: usize, what: &'static str) -> Result<(), CodecError> {
    if payload.len() == len {
        Ok(())
    } else {
        Err(CodecError::SizeMismatch { what, expected: len, actual: payload.len() })
    }
}

fn short_len(s: &str, what: &'static str) -> Result<u8, CodecError> {
    u8::try_from(s.len()).map_err(|_| CodecError::TooLong { what, len: s.len(), max: 255 })
}

fn utf8(bytes: &[u8], what: &'static str) -> Result<String, CodecError> {
    std::str::from_utf8(bytes).map(str::to_owned).map_err(|_| CodecError::BadUtf8 { what })
}

/// A bounds-checked cursor over a payload.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], what: &'static str) -> Self {
        Reader { bytes, pos: 0, what }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        let end = self.pos.saturating_add(n);
        let s = self.bytes.get(self.pos..end).ok_or(CodecError::Truncated {
            what: self.what,
            needed: end,
            available: self.bytes.len(),
        })?;
        self.pos = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, CodecError> {
        Ok(self.take(1)?[0])
    }

    fn array8(&mut self) -> Result<[u8; 8], CodecError> {
        let s = self.take(8)?;
        Ok(std::array::from_fn(|i| s[i]))
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = self.bytes.get(self.pos..).unwrap_or(&[]);
        self.pos = self.bytes.len();
        s
    }

    fn finish(&self) -> Result<(), CodecError> {
        if self.pos == self.bytes.len() {
            Ok(())
        } else {
            Err(CodecError::SizeMismatch { what: self.what, expected: self.pos, actual: self.bytes.len() })
        }
    }
}
