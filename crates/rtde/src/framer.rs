//! Splitting a byte stream into packages, checking each size against its type.

use crate::codec::{HEADER_LEN, MAX_PACKAGE_LEN, PackageType, ProtocolVersion};
use crate::error::CodecError;

/// Default largest package accepted by a [`Framer`]: the guide's 2048-byte name list
/// plus headroom for large output recipes.
pub const DEFAULT_MAX_PACKAGE_LEN: usize = 8192;

/// Whose packages a [`Framer`] reads; the size rules differ by direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sender {
    /// Packages from a client (the framer runs in the server).
    Client,
    /// Packages from the controller (the framer runs in a client).
    Controller,
}

/// One complete package borrowed from the framer's buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// The package type.
    pub package_type: PackageType,
    /// The payload (after the 3-byte header).
    pub payload: &'a [u8],
}

/// A streaming splitter of RTDE packages.
///
/// Feed bytes with [`push`](Self::push), take packages with
/// [`next_frame`](Self::next_frame). Each package's size is checked against what its type
/// requires in the framer's direction and protocol version (a `V` reply is exactly one
/// byte, a data package exactly its recipe's size, …); for data packages the recipe
/// sizes are registered with [`set_data_len`](Self::set_data_len). A package that fails
/// a check is consumed and reported; the next call continues after it. A size field
/// below 3 or above the maximum is fatal ([`CodecError::is_fatal`]): the buffer is
/// dropped, since the stream cannot be resynchronised.
#[derive(Debug, Clone)]
pub struct Framer {
    sender: Sender,
    version: ProtocolVersion,
    max_package_len: usize,
    buf: Vec<u8>,
    start: usize,
    /// Value bytes (after the id) of each v2 recipe id that is set up.
    data_lens: Vec<Option<usize>>,
    /// Value bytes of the v1 recipe (v1 data packages carry no id).
    v1_data_len: Option<usize>,
}

impl Framer {
    /// A framer reading `sender`'s packages, starting in protocol v1 (as a connection
    /// does) with [`DEFAULT_MAX_PACKAGE_LEN`].
    pub fn new(sender: Sender) -> Framer {
        Framer {
            sender,
            version: ProtocolVersion::V1,
            max_package_len: DEFAULT_MAX_PACKAGE_LEN,
            buf: Vec::new(),
            start: 0,
            data_lens: vec![None; 256],
            v1_data_len: None,
        }
    }

    /// Sets the largest accepted package (clamped to 3..=65535).
    pub fn set_max_package_len(&mut self, max: usize) {
        self.max_package_len = max.clamp(HEADER_LEN, MAX_PACKAGE_LEN);
    }

    /// The largest accepted package.
    pub fn max_package_len(&self) -> usize {
        self.max_package_len
    }

    /// Sets the protocol version that later packages are checked under.
    pub fn set_protocol_version(&mut self, version: ProtocolVersion) {
        self.version = version;
    }

    /// The protocol version packages are checked under.
    pub fn protocol_version(&self) -> ProtocolVersion {
        self.version
    }

    /// Registers the value bytes of a recipe's data packages: `Some(id)` for v2, `None`
    /// for the single v1 recipe.
    pub fn set_data_len(&mut self, recipe_id: Option<u8>, data_len: usize) {
        match recipe_id {
            Some(id) => {
                if let Some(slot) = self.data_lens.get_mut(usize::from(id)) {
                    *slot = Some(data_len);
                }
            }
            None => self.v1_data_len = Some(data_len),
        }
    }

    /// Forgets all registered recipe sizes.
    pub fn clear_data_lens(&mut self) {
        self.data_lens.iter_mut().for_each(|s| *s = None);
        self.v1_data_len = None;
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes received but not yet returned as packages.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.start
    }

    /// The next complete package, `Ok(None)` when more bytes are needed.
    pub fn next_frame(&mut self) -> Result<Option<Frame<'_>>, CodecError> {
        let avail = &self.buf[self.start..];
        if avail.len() < 2 {
            return Ok(None);
        }
        let size = u16::from_be_bytes([avail[0], avail[1]]);
        let len = usize::from(size);
        if len < HEADER_LEN {
            self.reset();
            return Err(CodecError::BadSize { size });
        }
        if len > self.max_package_len {
            self.reset();
            return Err(CodecError::TooLarge { size: len, max: self.max_package_len });
        }
        if avail.len() < len {
            return Ok(None);
        }
        let type_byte = avail[2];
        let begin = self.start;
        self.start += len;
        let Some(package_type) = PackageType::from_byte(type_byte) else {
            return Err(CodecError::UnknownType(type_byte));
        };
        let payload = &self.buf[begin + HEADER_LEN..begin + len];
        self.check(package_type, payload)?;
        Ok(Some(Frame { package_type, payload }))
    }

    fn reset(&mut self) {
        self.buf.clear();
        self.start = 0;
    }

    /// Checks a payload length against its type's rule.
    fn check(&self, package_type: PackageType, payload: &[u8]) -> Result<(), CodecError> {
        let v2 = self.version == ProtocolVersion::V2;
        let n = payload.len();
        let from_controller = self.sender == Sender::Controller;
        let rule = match (package_type, from_controller) {
            (PackageType::RequestProtocolVersion, true) => Rule::Exact(1, "protocol version reply"),
            (PackageType::RequestProtocolVersion, false) => Rule::Exact(2, "protocol version request"),
            (PackageType::GetUrControlVersion, true) => Rule::Exact(16, "controller version reply"),
            (PackageType::GetUrControlVersion, false) => Rule::Exact(0, "controller version request"),
            (PackageType::Start, true) => Rule::Exact(1, "start reply"),
            (PackageType::Start, false) => Rule::Exact(0, "start request"),
            (PackageType::Pause, true) => Rule::Exact(1, "pause reply"),
            (PackageType::Pause, false) => Rule::Exact(0, "pause request"),
            (PackageType::SetupOutputs, true) => Rule::AtLeast(usize::from(v2), "output setup reply"),
            (PackageType::SetupOutputs, false) => Rule::AtLeast(if v2 { 8 } else { 0 }, "output setup request"),
            (PackageType::SetupInputs, true) => Rule::AtLeast(1, "input setup reply"),
            (PackageType::SetupInputs, false) => Rule::AtLeast(0, "input setup request"),
            (PackageType::TextMessage, _) => Rule::AtLeast(if v2 { 3 } else { 1 }, "text message"),
            (PackageType::DataPackage, _) => {
                let expected = if v2 {
                    let Some(id) = payload.first() else {
                        return Err(CodecError::Truncated { what: "data package", needed: 1, available: 0 });
                    };
                    let len = self
                        .data_lens
                        .get(usize::from(*id))
                        .copied()
                        .flatten()
                        .ok_or(CodecError::UnknownRecipe(*id))?;
                    1 + len
                } else {
                    self.v1_data_len.ok_or(CodecError::UnknownRecipe(0))?
                };
                Rule::Exact(expected, "data package")
            }
        };
        match rule {
            Rule::Exact(expected, what) if n != expected => Err(CodecError::SizeMismatch { what, expected, actual: n }),
            Rule::AtLeast(needed, what) if n < needed => Err(CodecError::Truncated { what, needed, available: n }),
            _ => Ok(()),
        }
    }
}

enum Rule {
    Exact(usize, &'static str),
    AtLeast(usize, &'static str),
}
