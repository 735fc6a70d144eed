//! The NatNet protocol version and the layout gates that depend on it.

use crate::error::{DecodeError, EncodeError};

/// A NatNet (or application) version `major.minor.revision.build`, as 4 bytes on the wire.
///
/// Ordering is lexicographic on (major, minor, revision, build).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Version {
    /// Major version.
    pub major: u8,
    /// Minor version.
    pub minor: u8,
    /// Revision.
    pub revision: u8,
    /// Build.
    pub build: u8,
}

impl Version {
    /// NatNet 3.0 (Motive 2.0–2.2).
    pub const V3_0: Version = Version::new(3, 0);
    /// NatNet 3.1 (Motive 2.3); frames laid out as 3.0.
    pub const V3_1: Version = Version::new(3, 1);
    /// NatNet 4.0 (Motive 3.0); frames as 3.x, MODELDEF adds rigid body marker names.
    pub const V4_0: Version = Version::new(4, 0);
    /// NatNet 4.1 (Motive 3.1): per-section byte counts, assets, precision timestamps.
    pub const V4_1: Version = Version::new(4, 1);

    /// `major.minor.0.0`.
    pub const fn new(major: u8, minor: u8) -> Version {
        Version { major, minor, revision: 0, build: 0 }
    }

    /// From the 4 wire bytes `[major, minor, revision, build]`.
    pub const fn from_bytes(bytes: [u8; 4]) -> Version {
        Version { major: bytes[0], minor: bytes[1], revision: bytes[2], build: bytes[3] }
    }

    /// The 4 wire bytes.
    pub const fn to_bytes(self) -> [u8; 4] {
        [self.major, self.minor, self.revision, self.build]
    }

    /// Whether FRAMEOFDATA and MODELDEF of this version can be decoded and encoded (3.0 to 4.x).
    pub fn is_supported(self) -> bool {
        self.major == 3 || self.major == 4
    }

    /// The decode-side check: `Ok` for 3.0–4.x, else [`DecodeError::UnsupportedVersion`].
    pub(crate) fn check_decode(self) -> Result<(), DecodeError> {
        if self.is_supported() { Ok(()) } else { Err(DecodeError::UnsupportedVersion { version: self }) }
    }

    /// The encode-side check.
    pub(crate) fn check_encode(self) -> Result<(), EncodeError> {
        if self.is_supported() { Ok(()) } else { Err(EncodeError::UnsupportedVersion { version: self }) }
    }

    /// 4.1+: an `i32` byte count follows each frame section count and each description type;
    /// frames carry assets and precision timestamps.
    pub fn has_byte_counts(self) -> bool {
        self.major > 4 || (self.major == 4 && self.minor >= 1)
    }

    /// 4.0+: rigid body descriptions list marker names.
    pub fn has_marker_names(self) -> bool {
        self.major >= 4
    }

    /// 4.2+: rigid body descriptions carry a quaternion offset (PacketClient 4.3 gates on
    /// `major == 4 && minor >= 2`).
    pub fn has_description_orientation(self) -> bool {
        self.major == 4 && self.minor >= 2
    }
}

impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}.{}.{}", self.major, self.minor, self.revision, self.build)
    }
}
