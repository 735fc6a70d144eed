//! Codec errors, their kinds and per-kind counters.

use crate::types::DataType;

/// Why bytes could not be framed, decoded or encoded.
///
/// [`is_fatal`](CodecError::is_fatal) errors mean the byte stream can no longer be split
/// into packages (the size field itself is unusable): the connection should be closed.
/// All other errors concern one package, which the [`Framer`](crate::Framer) has already
/// skipped, so reading may go on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CodecError {
    /// Fewer bytes than the package or value needs.
    #[error("{what}: needs at least {needed} bytes, has {available}")]
    Truncated {
        /// What was being decoded.
        what: &'static str,
        /// Bytes needed.
        needed: usize,
        /// Bytes present.
        available: usize,
    },
    /// A package size field below 3 (the header alone is 3 bytes). Fatal.
    #[error("package size field {size} is below the 3-byte header")]
    BadSize {
        /// The size field.
        size: u16,
    },
    /// The size disagrees with what the package type (or its recipe) requires.
    #[error("{what}: expected {expected} payload bytes, got {actual}")]
    SizeMismatch {
        /// What was being decoded.
        what: &'static str,
        /// Bytes required.
        expected: usize,
        /// Bytes present.
        actual: usize,
    },
    /// A package larger than the configured maximum (or than a u16 can state). Fatal.
    #[error("package of {size} bytes exceeds the maximum of {max}")]
    TooLarge {
        /// The package size.
        size: usize,
        /// The maximum.
        max: usize,
    },
    /// A package type byte that RTDE does not define.
    #[error("unknown package type 0x{0:02x}")]
    UnknownType(u8),
    /// A data package for a recipe id that was never set up (0 for protocol v1, which
    /// carries no id, when no recipe is set up).
    #[error("data package for unknown recipe {0}")]
    UnknownRecipe(u8),
    /// A variable name the controller does not have (local check before sending).
    #[error("unknown variable {0:?}")]
    UnknownVariable(String),
    /// A type name in a setup reply that RTDE does not define.
    #[error("unknown type name {0:?} in a setup reply")]
    UnknownTypeName(String),
    /// The controller answered `NOT_FOUND` for this variable.
    #[error("the controller does not know the variable {0:?} (NOT_FOUND)")]
    NotFound(String),
    /// The controller answered `IN_USE` for this input (held by a fieldbus or another client).
    #[error("the input {0:?} is in use by a fieldbus or another client (IN_USE)")]
    InUse(String),
    /// Text that is not UTF-8.
    #[error("{what} is not valid UTF-8")]
    BadUtf8 {
        /// What was being decoded.
        what: &'static str,
    },
    /// A string or list longer than its length field or the protocol allows.
    #[error("{what} is {len} bytes, more than the {max} allowed")]
    TooLong {
        /// What was being encoded.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// A variable name that cannot go into a comma-separated list (empty, comma, space,
    /// non-ASCII).
    #[error("invalid variable name {0:?}")]
    InvalidName(String),
    /// A value whose type differs from the recipe's.
    #[error("field {field:?} is {expected} in the recipe, the value given is {actual}")]
    TypeMismatch {
        /// The recipe field.
        field: String,
        /// The recipe's type.
        expected: DataType,
        /// The value's type.
        actual: DataType,
    },
    /// A count (of values, of types in a reply) differing from the recipe's.
    #[error("expected {expected} fields, got {actual}")]
    CountMismatch {
        /// The recipe's count.
        expected: usize,
        /// The count given.
        actual: usize,
    },
}

/// The variant of a [`CodecError`] without its data, for counting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum CodecErrorKind {
    /// [`CodecError::Truncated`].
    Truncated,
    /// [`CodecError::BadSize`].
    BadSize,
    /// [`CodecError::SizeMismatch`].
    SizeMismatch,
    /// [`CodecError::TooLarge`].
    TooLarge,
    /// [`CodecError::UnknownType`].
    UnknownType,
    /// [`CodecError::UnknownRecipe`].
    UnknownRecipe,
    /// [`CodecError::UnknownVariable`].
    UnknownVariable,
    /// [`CodecError::UnknownTypeName`].
    UnknownTypeName,
    /// [`CodecError::NotFound`].
    NotFound,
    /// [`CodecError::InUse`].
    InUse,
    /// [`CodecError::BadUtf8`].
    BadUtf8,
    /// [`CodecError::TooLong`].
    TooLong,
    /// [`CodecError::InvalidName`].
    InvalidName,
    /// [`CodecError::TypeMismatch`].
    TypeMismatch,
    /// [`CodecError::CountMismatch`].
    CountMismatch,
}

impl CodecErrorKind {
    /// Every kind, in declaration order.
    pub const ALL: [CodecErrorKind; 15] = [
        CodecErrorKind::Truncated,
        CodecErrorKind::BadSize,
        CodecErrorKind::SizeMismatch,
        CodecErrorKind::TooLarge,
        CodecErrorKind::UnknownType,
        CodecErrorKind::UnknownRecipe,
        CodecErrorKind::UnknownVariable,
        CodecErrorKind::UnknownTypeName,
        CodecErrorKind::NotFound,
        CodecErrorKind::InUse,
        CodecErrorKind::BadUtf8,
        CodecErrorKind::TooLong,
        CodecErrorKind::InvalidName,
        CodecErrorKind::TypeMismatch,
        CodecErrorKind::CountMismatch,
    ];

    fn index(self) -> usize {
        CodecErrorKind::ALL.iter().position(|k| *k == self).unwrap_or(0)
    }
}

impl CodecError {
    /// The variant without its data.
    pub fn kind(&self) -> CodecErrorKind {
        match self {
            CodecError::Truncated { .. } => CodecErrorKind::Truncated,
            CodecError::BadSize { .. } => CodecErrorKind::BadSize,
            CodecError::SizeMismatch { .. } => CodecErrorKind::SizeMismatch,
            CodecError::TooLarge { .. } => CodecErrorKind::TooLarge,
            CodecError::UnknownType(_) => CodecErrorKind::UnknownType,
            CodecError::UnknownRecipe(_) => CodecErrorKind::UnknownRecipe,
            CodecError::UnknownVariable(_) => CodecErrorKind::UnknownVariable,
            CodecError::UnknownTypeName(_) => CodecErrorKind::UnknownTypeName,
            CodecError::NotFound(_) => CodecErrorKind::NotFound,
            CodecError::InUse(_) => CodecErrorKind::InUse,
            CodecError::BadUtf8 { .. } => CodecErrorKind::BadUtf8,
            CodecError::TooLong { .. } => CodecErrorKind::TooLong,
            CodecError::InvalidName(_) => CodecErrorKind::InvalidName,
            CodecError::TypeMismatch { .. } => CodecErrorKind::TypeMismatch,
            CodecError::CountMismatch { .. } => CodecErrorKind::CountMismatch,
        }
    }

    /// Whether the byte stream is lost (size field unusable): close the connection.
    pub fn is_fatal(&self) -> bool {
        matches!(self, CodecError::BadSize { .. } | CodecError::TooLarge { .. })
    }
}

/// How many errors of each kind were seen.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DecodeCounters {
    counts: [u64; CodecErrorKind::ALL.len()],
}

impl DecodeCounters {
    /// Counts one error.
    pub fn record(&mut self, error: &CodecError) {
        let i = error.kind().index();
        if let Some(c) = self.counts.get_mut(i) {
            *c = c.saturating_add(1);
        }
    }

    /// Errors of this kind so far.
    pub fn get(&self, kind: CodecErrorKind) -> u64 {
        self.counts.get(kind.index()).copied().unwrap_or(0)
    }

    /// Errors of all kinds so far.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The non-zero counts.
    pub fn nonzero(&self) -> Vec<(CodecErrorKind, u64)> {
        CodecErrorKind::ALL.iter().map(|k| (*k, self.get(*k))).filter(|(_, n)| *n > 0).collect()
    }
}
