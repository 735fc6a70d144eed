//! Decoding and encoding errors: one enum each, plus the field-less [`ErrorKind`] for counting.

use crate::message::MessageId;
use crate::version::Version;

/// Where in a packet a decoding error happened.
///
/// Frame sections follow the order on the wire (as the SDK's PacketClient unpacks them); description sections are the
/// MODELDEF dataset types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[non_exhaustive]
pub enum Section {
    /// The 4-byte packet header (`u16 message_id, u16 nDataBytes`).
    Header,
    /// A CONNECT or DISCOVERY payload.
    Connect,
    /// A SERVERINFO payload.
    ServerInfo,
    /// A REQUEST string.
    Request,
    /// A MESSAGESTRING string.
    MessageString,
    /// An ECHOREQUEST or ECHORESPONSE payload.
    Echo,
    /// FRAMEOFDATA: the frame number.
    FramePrefix,
    /// FRAMEOFDATA: marker sets.
    MarkerSets,
    /// FRAMEOFDATA: legacy unlabeled ("other") markers.
    UnlabeledMarkers,
    /// FRAMEOFDATA: rigid bodies.
    RigidBodies,
    /// FRAMEOFDATA: skeletons.
    Skeletons,
    /// FRAMEOFDATA: assets (4.1+).
    Assets,
    /// FRAMEOFDATA: labeled markers.
    LabeledMarkers,
    /// FRAMEOFDATA: force plates.
    ForcePlates,
    /// FRAMEOFDATA: devices.
    Devices,
    /// FRAMEOFDATA: the suffix (timecode, timestamps, params, end of data).
    Suffix,
    /// MODELDEF: the dataset count and each dataset's type and size.
    ModelDef,
    /// MODELDEF: a marker set description.
    MarkerSetDescription,
    /// MODELDEF: a rigid body description.
    RigidBodyDescription,
    /// MODELDEF: a skeleton description.
    SkeletonDescription,
    /// MODELDEF: a force plate description.
    ForcePlateDescription,
    /// MODELDEF: a device description.
    DeviceDescription,
    /// MODELDEF: a camera description.
    CameraDescription,
    /// MODELDEF: an asset description.
    AssetDescription,
}

/// Why a packet could not be decoded. Decoding returns a whole message or one of these, never a
/// partial message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// The packet ends before a field: `needed` bytes at payload offset `offset`.
    #[error("{section:?}: packet truncated, needed {needed} byte(s) at offset {offset}")]
    Truncated {
        /// Section being decoded.
        section: Section,
        /// Offset in the payload (after the 4-byte header) where the field starts.
        offset: usize,
        /// Bytes the field needs.
        needed: usize,
    },
    /// Bytes are left over after the message (or the datagram is longer than `nDataBytes`).
    #[error("{section:?}: {count} trailing byte(s)")]
    TrailingBytes {
        /// Section after which the bytes remain.
        section: Section,
        /// Number of bytes left over.
        count: usize,
    },
    /// The payload (declared or actual) exceeds [`crate::MAX_PAYLOAD`].
    #[error("payload of {size} bytes exceeds the NatNet limit of {} bytes", crate::MAX_PAYLOAD)]
    Oversized {
        /// Payload size in bytes.
        size: usize,
    },
    /// The message id is not a NatNet message.
    #[error("unknown message id {id}")]
    UnknownMessage {
        /// The id on the wire.
        id: u16,
    },
    /// A typed decoder (e.g. [`crate::decode_frame`]) was given another message.
    #[error("expected {expected:?}, got {found:?}")]
    UnexpectedMessage {
        /// What the caller asked for.
        expected: MessageId,
        /// What the packet holds.
        found: MessageId,
    },
    /// An element count is negative.
    #[error("{section:?}: negative count {count}")]
    NegativeCount {
        /// Section whose count it is.
        section: Section,
        /// The count on the wire.
        count: i32,
    },
    /// An element count cannot fit in the bytes that remain (checked before allocating).
    #[error("{section:?}: count {count} needs at least {needed} bytes, {remaining} remain")]
    CountTooLarge {
        /// Section whose count it is.
        section: Section,
        /// The count on the wire.
        count: i32,
        /// Minimum bytes that many elements need.
        needed: usize,
        /// Bytes remaining in the payload.
        remaining: usize,
    },
    /// A 4.1+ byte count (frame section or description size) disagrees with the decoded content.
    #[error("{section:?}: byte count says {declared}, content has {actual}")]
    ByteCountMismatch {
        /// Section whose byte count it is.
        section: Section,
        /// The byte count on the wire.
        declared: i32,
        /// Bytes actually decoded for the section.
        actual: usize,
    },
    /// A C string has no NUL terminator before the end of the packet (or of its fixed field).
    #[error("{section:?}: string at offset {offset} has no NUL terminator")]
    BadString {
        /// Section of the string.
        section: Section,
        /// Offset in the payload where the string starts.
        offset: usize,
    },
    /// The NatNet version cannot be decoded by this crate (3.0 to 4.x are supported).
    #[error("NatNet version {version} is not supported (3.0 to 4.x are)")]
    UnsupportedVersion {
        /// The version asked for.
        version: Version,
    },
    /// A MODELDEF dataset type is unknown and the version (before 4.1) gives no size to skip it.
    #[error("unknown data description type {type_id} (no size to skip it before NatNet 4.1)")]
    UnknownDescriptionType {
        /// The type on the wire.
        type_id: i32,
    },
}

/// The kind of a [`DecodeError`], without its data: for counting errors per kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ErrorKind {
    /// [`DecodeError::Truncated`].
    Truncated,
    /// [`DecodeError::TrailingBytes`].
    TrailingBytes,
    /// [`DecodeError::Oversized`].
    Oversized,
    /// [`DecodeError::UnknownMessage`].
    UnknownMessage,
    /// [`DecodeError::UnexpectedMessage`].
    UnexpectedMessage,
    /// [`DecodeError::NegativeCount`].
    NegativeCount,
    /// [`DecodeError::CountTooLarge`].
    CountTooLarge,
    /// [`DecodeError::ByteCountMismatch`].
    ByteCountMismatch,
    /// [`DecodeError::BadString`].
    BadString,
    /// [`DecodeError::UnsupportedVersion`].
    UnsupportedVersion,
    /// [`DecodeError::UnknownDescriptionType`].
    UnknownDescriptionType,
}

impl ErrorKind {
    /// Every kind, in declaration order (`ALL[k.index()] == k`).
    pub const ALL: [ErrorKind; 11] = [
        ErrorKind::Truncated,
        ErrorKind::TrailingBytes,
        ErrorKind::Oversized,
        ErrorKind::UnknownMessage,
        ErrorKind::UnexpectedMessage,
        ErrorKind::NegativeCount,
        ErrorKind::CountTooLarge,
        ErrorKind::ByteCountMismatch,
        ErrorKind::BadString,
        ErrorKind::UnsupportedVersion,
        ErrorKind::UnknownDescriptionType,
    ];

    /// Number of kinds (the length of [`ErrorKind::ALL`]).
    pub const COUNT: usize = ErrorKind::ALL.len();

    /// Position in [`ErrorKind::ALL`], for array-indexed counters.
    pub fn index(self) -> usize {
        self as usize
    }

    /// A stable snake_case name ("truncated", "count_too_large", …) for logs and metrics.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::Truncated => "truncated",
            ErrorKind::TrailingBytes => "trailing_bytes",
            ErrorKind::Oversized => "oversized",
            ErrorKind::UnknownMessage => "unknown_message",
            ErrorKind::UnexpectedMessage => "unexpected_message",
            ErrorKind::NegativeCount => "negative_count",
            ErrorKind::CountTooLarge => "count_too_large",
            ErrorKind::ByteCountMismatch => "byte_count_mismatch",
            ErrorKind::BadString => "bad_string",
            ErrorKind::UnsupportedVersion => "unsupported_version",
            ErrorKind::UnknownDescriptionType => "unknown_description_type",
        }
    }
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl DecodeError {
    /// This error's kind.
    pub fn kind(&self) -> ErrorKind {
        match self {
            DecodeError::Truncated { .. } => ErrorKind::Truncated,
            DecodeError::TrailingBytes { .. } => ErrorKind::TrailingBytes,
            DecodeError::Oversized { .. } => ErrorKind::Oversized,
            DecodeError::UnknownMessage { .. } => ErrorKind::UnknownMessage,
            DecodeError::UnexpectedMessage { .. } => ErrorKind::UnexpectedMessage,
            DecodeError::NegativeCount { .. } => ErrorKind::NegativeCount,
            DecodeError::CountTooLarge { .. } => ErrorKind::CountTooLarge,
            DecodeError::ByteCountMismatch { .. } => ErrorKind::ByteCountMismatch,
            DecodeError::BadString { .. } => ErrorKind::BadString,
            DecodeError::UnsupportedVersion { .. } => ErrorKind::UnsupportedVersion,
            DecodeError::UnknownDescriptionType { .. } => ErrorKind::UnknownDescriptionType,
        }
    }
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The payload would exceed [`crate::MAX_PAYLOAD`] bytes.
    #[error("payload of {size} bytes exceeds the NatNet limit of {} bytes", crate::MAX_PAYLOAD)]
    Oversized {
        /// Payload size in bytes.
        size: usize,
    },
    /// A string holds a NUL byte, which would end it early on the wire.
    #[error("{field}: string contains a NUL byte")]
    StringContainsNul {
        /// Which field.
        field: &'static str,
    },
    /// A string does not fit its fixed-size field (NUL included).
    #[error("{field}: string of {len} bytes does not fit {max} bytes with its NUL")]
    StringTooLong {
        /// Which field.
        field: &'static str,
        /// The string's length in bytes.
        len: usize,
        /// The field's size in bytes.
        max: usize,
    },
    /// A value is present that the version cannot carry, or missing where it must.
    #[error("{field} cannot be encoded as NatNet {version}: {reason}")]
    NotRepresentable {
        /// Which field.
        field: &'static str,
        /// The version asked for.
        version: Version,
        /// What is wrong.
        reason: &'static str,
    },
    /// The version is outside 3.0 to 4.x.
    #[error("NatNet version {version} is not supported (3.0 to 4.x are)")]
    UnsupportedVersion {
        /// The version asked for.
        version: Version,
    },
}
