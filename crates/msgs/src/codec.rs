//! The runtime of the generated code: LCM's wire format, big-endian and unpadded.
//!
//! Decoding is total. Every read checks the bytes left; every length field is checked
//! for sign and against the bytes left (times the smallest encoding of one element)
//! before anything is allocated; strings must be NUL-terminated UTF-8 without an inner
//! NUL (which the encoder refuses too, so whatever decodes re-encodes); a message must use
//! its buffer exactly. Errors are values of [`DecodeError`].

/// A type with an LCM encoding. Implemented by the generated structs.
pub trait Message: Sized {
    /// The 64-bit type fingerprint that starts each encoded message (lcm-gen's rules).
    const FINGERPRINT: u64;
    /// `package.name` of the LCM type.
    const TYPE_NAME: &'static str;
    /// The fewest bytes a body of this type can encode to.
    const MIN_BODY_SIZE: usize;

    /// Bytes of the encoded body (without the fingerprint).
    fn encoded_body_size(&self) -> usize;
    /// Writes the body (nested structs are encoded this way, without fingerprint).
    fn encode_body(&self, w: &mut Writer<'_>) -> Result<(), EncodeError>;
    /// Reads a body.
    fn decode_body(r: &mut Reader<'_>) -> Result<Self, DecodeError>;

    /// Bytes of the whole message, fingerprint included.
    fn encoded_size(&self) -> usize {
        8 + self.encoded_body_size()
    }

    /// Encodes into `buf`, replacing its contents; reuses its capacity, so a buffer
    /// kept across calls stops allocating once it is large enough. On error the
    /// contents of `buf` are unspecified.
    fn encode_into(&self, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
        buf.clear();
        let mut w = Writer { buf };
        w.u64(Self::FINGERPRINT);
        self.encode_body(&mut w)
    }

    /// Encodes into a new buffer.
    fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let mut buf = Vec::with_capacity(self.encoded_size());
        self.encode_into(&mut buf)?;
        Ok(buf)
    }

    /// Decodes a whole message: fingerprint, body, and nothing after it.
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader::new(bytes);
        let found = r.u64()?;
        if found != Self::FINGERPRINT {
            return Err(DecodeError::Fingerprint { type_name: Self::TYPE_NAME, expected: Self::FINGERPRINT, found });
        }
        let v = Self::decode_body(&mut r)?;
        if r.remaining() != 0 {
            return Err(DecodeError::TrailingBytes { count: r.remaining() });
        }
        Ok(v)
    }
}

/// Why bytes are not a valid message. Offsets count from the start of the buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum DecodeError {
    /// The buffer ended early.
    Truncated {
        /// Where the read started.
        offset: usize,
        /// Bytes the read needed.
        needed: usize,
        /// Bytes that were left.
        remaining: usize,
    },
    /// The message is of another type (or another version of this one).
    Fingerprint {
        /// The type that was expected.
        type_name: &'static str,
        /// Its fingerprint.
        expected: u64,
        /// The fingerprint in the buffer.
        found: u64,
    },
    /// A length field is negative.
    NegativeLength {
        /// The array it sizes.
        field: &'static str,
        /// The value.
        value: i64,
    },
    /// A length field claims more elements than the bytes left can hold.
    LengthExceedsBuffer {
        /// The array it sizes.
        field: &'static str,
        /// Claimed element count.
        value: i64,
        /// Bytes left.
        remaining: usize,
    },
    /// A string's length prefix is zero or negative (it counts the NUL).
    BadStringLength {
        /// The member.
        field: &'static str,
        /// Where the prefix starts.
        offset: usize,
        /// The prefix.
        value: i32,
    },
    /// A string's last byte is not NUL.
    StringNotTerminated {
        /// The member.
        field: &'static str,
        /// Where the string starts.
        offset: usize,
    },
    /// A string holds a NUL byte before its end (LCM's C and Java decoders would cut
    /// it there, so it has no single meaning).
    NulInString {
        /// The member.
        field: &'static str,
        /// Where the string starts.
        offset: usize,
    },
    /// A string is not UTF-8.
    InvalidUtf8 {
        /// The member.
        field: &'static str,
        /// Where the string starts.
        offset: usize,
    },
    /// The message ends before the buffer does.
    TrailingBytes {
        /// Bytes left over.
        count: usize,
    },
}

impl std::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Truncated { offset, needed, remaining } => {
                write!(f, "truncated at byte {offset}: needed {needed} bytes, {remaining} left")
            }
            Self::Fingerprint { type_name, expected, found } => {
                write!(f, "fingerprint {found:#018x} is not {type_name} ({expected:#018x})")
            }
            Self::NegativeLength { field, value } => write!(f, "length of {field} is negative ({value})"),
            Self::LengthExceedsBuffer { field, value, remaining } => {
                write!(f, "length of {field} ({value}) exceeds what {remaining} remaining bytes can hold")
            }
            Self::BadStringLength { field, offset, value } => {
                write!(f, "string {field} at byte {offset} has length prefix {value}")
            }
            Self::StringNotTerminated { field, offset } => write!(f, "string {field} at byte {offset} lacks its NUL"),
            Self::NulInString { field, offset } => write!(f, "string {field} at byte {offset} holds a NUL byte"),
            Self::InvalidUtf8 { field, offset } => write!(f, "string {field} at byte {offset} is not UTF-8"),
            Self::TrailingBytes { count } => write!(f, "{count} bytes after the end of the message"),
        }
    }
}

impl std::error::Error for DecodeError {}

/// Why a value cannot be encoded.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// A variable-length array's length member disagrees with the array.
    LengthMismatch {
        /// The array.
        field: &'static str,
        /// The length member.
        length_field: &'static str,
        /// The length member's value.
        declared: i64,
        /// The array's actual length.
        actual: usize,
    },
    /// A string holds a NUL byte, which LCM's C and Java decoders would cut at.
    NulInString {
        /// The member.
        field: &'static str,
    },
    /// A string is longer than LCM's i32 length prefix allows.
    StringTooLong {
        /// The member.
        field: &'static str,
        /// Its length in bytes.
        len: usize,
    },
}

impl std::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::LengthMismatch { field, length_field, declared, actual } => {
                write!(f, "{field} has {actual} elements but {length_field} = {declared}")
            }
            Self::NulInString { field } => write!(f, "string {field} contains a NUL byte"),
            Self::StringTooLong { field, len } => write!(f, "string {field} is too long ({len} bytes)"),
        }
    }
}

impl std::error::Error for EncodeError {}

/// Appends big-endian values to a buffer.
#[derive(Debug)]
pub struct Writer<'a> {
    buf: &'a mut Vec<u8>,
}

macro_rules! put {
    ($($name:ident: $t:ty),*) => {$(
        #[doc = concat!("Appends a `", stringify!($t), "`.")]
        #[inline]
        pub fn $name(&mut self, v: $t) {
            self.buf.extend_from_slice(&v.to_be_bytes());
        }
    )*};
}

impl<'a> Writer<'a> {
    /// A writer appending to `buf`.
    pub fn new(buf: &'a mut Vec<u8>) -> Self {
        Writer { buf }
    }

    put!(i8: i8, i16: i16, i32: i32, i64: i64, u8: u8, u64: u64, f32: f32, f64: f64);

    /// Appends a boolean as one byte, 0 or 1.
    #[inline]
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// Appends a string: i32 length (bytes plus NUL), bytes, NUL.
    pub fn string(&mut self, field: &'static str, s: &str) -> Result<(), EncodeError> {
        if s.as_bytes().contains(&0) {
            return Err(EncodeError::NulInString { field });
        }
        let len = i32::try_from(s.len() + 1).map_err(|_| EncodeError::StringTooLong { field, len: s.len() })?;
        self.i32(len);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        Ok(())
    }

    /// Checks a variable-length array against its length member.
    pub fn check_len(
        &mut self,
        field: &'static str,
        length_field: &'static str,
        declared: i64,
        actual: usize,
    ) -> Result<(), EncodeError> {
        if usize::try_from(declared).ok() == Some(actual) {
            Ok(())
        } else {
            Err(EncodeError::LengthMismatch { field, length_field, declared, actual })
        }
    }
}

/// Reads big-endian values from a buffer, never past its end.
#[derive(Debug)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

macro_rules! get {
    ($($name:ident: $t:ty),*) => {$(
        #[doc = concat!("Reads a `", stringify!($t), "`.")]
        #[inline]
        pub fn $name(&mut self) -> Result<$t, DecodeError> {
            Ok(<$t>::from_be_bytes(self.take::<{ core::mem::size_of::<$t>() }>()?))
        }
    )*};
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Reader { buf, pos: 0 }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    #[inline]
    fn take<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let s = self.take_slice(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    #[inline]
    fn take_slice(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.remaining() < n {
            return Err(DecodeError::Truncated { offset: self.pos, needed: n, remaining: self.remaining() });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    get!(i8: i8, i16: i16, i32: i32, i64: i64, u8: u8, u64: u64, f32: f32, f64: f64);

    /// Reads a boolean; any non-zero byte is true (as LCM's C and Python decoders do).
    #[inline]
    pub fn bool(&mut self) -> Result<bool, DecodeError> {
        Ok(self.u8()? != 0)
    }

    /// Reads a string (i32 length including NUL, bytes, NUL).
    pub fn string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let offset = self.pos;
        let value = self.i32()?;
        let len = usize::try_from(value).ok().filter(|&l| l >= 1).ok_or(DecodeError::BadStringLength {
            field,
            offset,
            value,
        })?;
        let bytes = self.take_slice(len)?;
        let (text, nul) = bytes.split_at(len - 1);
        if nul != [0] {
            return Err(DecodeError::StringNotTerminated { field, offset });
        }
        if text.contains(&0) {
            return Err(DecodeError::NulInString { field, offset });
        }
        let text = std::str::from_utf8(text).map_err(|_| DecodeError::InvalidUtf8 { field, offset })?;
        Ok(text.to_owned())
    }

    /// Validates a length field before anything is allocated for it: it must not be
    /// negative, and `value` elements of at least `min_elem_size` bytes each must fit
    /// in the bytes left. Elements that may encode to nothing (rows of an empty
    /// variable dimension) are limited to [`MAX_EMPTY_ELEMENTS`] or one per byte left,
    /// whichever is more, so that no length field can make the decoder loop or allocate
    /// without bound.
    pub fn length(&self, field: &'static str, value: i64, min_elem_size: usize) -> Result<usize, DecodeError> {
        let n = usize::try_from(value).map_err(|_| DecodeError::NegativeLength { field, value })?;
        let fits = if min_elem_size == 0 {
            n <= self.remaining().max(MAX_EMPTY_ELEMENTS)
        } else {
            n.checked_mul(min_elem_size).is_some_and(|need| need <= self.remaining())
        };
        if fits { Ok(n) } else { Err(DecodeError::LengthExceedsBuffer { field, value, remaining: self.remaining() }) }
    }

    /// Checks that `n` elements (a fixed dimension, bounded by the schema) of at least
    /// `min_elem_size` bytes fit in the bytes left, before they are allocated.
    pub fn check_count(&self, field: &'static str, n: usize, min_elem_size: usize) -> Result<usize, DecodeError> {
        let _ = field;
        match n.checked_mul(min_elem_size) {
            Some(need) if need <= self.remaining() => Ok(n),
            need => Err(DecodeError::Truncated {
                offset: self.pos,
                needed: need.unwrap_or(usize::MAX),
                remaining: self.remaining(),
            }),
        }
    }
}

/// How many elements that encode to zero bytes a length field may announce beyond one
/// per remaining byte.
pub const MAX_EMPTY_ELEMENTS: usize = 1 << 16;

/// Multiplies sizes, saturating (used for minimum-size bounds only).
pub fn mul_sizes(factors: &[usize]) -> usize {
    factors.iter().fold(1usize, |a, &b| a.saturating_mul(b))
}

/// Turns a vector of exactly `N` decoded elements into an array.
pub fn into_array<T, const N: usize>(v: Vec<T>) -> Result<[T; N], DecodeError> {
    let remaining = v.len();
    v.try_into().map_err(|_| DecodeError::Truncated { offset: 0, needed: N, remaining })
}

/// The deterministic generator of `fill_random`: xoshiro256++ (`rand_xoshiro`) and the
/// nesting depth of the struct being filled.
#[cfg(feature = "fill")]
#[derive(Debug, Clone)]
pub struct FillRng {
    bits: rand_xoshiro::Xoshiro256PlusPlus,
    depth: u32,
}

#[cfg(feature = "fill")]
impl FillRng {
    /// A generator from a seed (any value, zero included).
    pub fn new(seed: u64) -> Self {
        use rand_xoshiro::rand_core::SeedableRng;
        FillRng { bits: rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed), depth: 0 }
    }

    /// Called when a struct starts being filled (nesting depth + 1).
    pub fn enter(&mut self) {
        self.depth += 1;
    }

    /// Called when a struct is filled (nesting depth - 1).
    pub fn leave(&mut self) {
        self.depth = self.depth.saturating_sub(1);
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        use rand_xoshiro::rand_core::Rng;
        self.bits.next_u64()
    }

    /// Random `i8`.
    pub fn i8(&mut self) -> i8 {
        self.next_u64() as i8
    }
    /// Random `i16`.
    pub fn i16(&mut self) -> i16 {
        self.next_u64() as i16
    }
    /// Random `i32`.
    pub fn i32(&mut self) -> i32 {
        self.next_u64() as i32
    }
    /// Random `i64`.
    pub fn i64(&mut self) -> i64 {
        self.next_u64() as i64
    }
    /// Random `u8`.
    pub fn u8(&mut self) -> u8 {
        self.next_u64() as u8
    }
    /// Random boolean.
    pub fn bool(&mut self) -> bool {
        self.next_u64() & 1 == 1
    }
    /// Random finite `f32` over many magnitudes, signed zeros included.
    pub fn f32(&mut self) -> f32 {
        let v = f32::from_bits(self.next_u64() as u32);
        if v.is_finite() { v } else { -0.0 }
    }
    /// Random finite `f64` over many magnitudes, signed zeros included.
    pub fn f64(&mut self) -> f64 {
        let v = f64::from_bits(self.next_u64());
        if v.is_finite() { v } else { 0.5 }
    }
    /// Random UTF-8 string of up to 12 characters, without NUL.
    pub fn string(&mut self) -> String {
        const PIECES: &[&str] = &["a", "Z", "7", " ", "é", "ß", "°", "→", "µs", "ロボ", "🤖", "_", "\n", "\"", "\\"];
        let n = (self.next_u64() % 13) as usize;
        (0..n).map(|_| PIECES[(self.next_u64() % PIECES.len() as u64) as usize]).collect()
    }
    /// A small non-negative length (0..=3) for a length member; 0 below the third
    /// nesting level, so that recursive types stay finite.
    pub fn small_len<T: TryFrom<u64> + Default>(&mut self) -> T {
        let n = self.next_u64() % 4;
        T::try_from(if self.depth > 3 { 0 } else { n }).unwrap_or_default()
    }
}
