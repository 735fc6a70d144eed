//! Little-endian cursor over a payload and the matching writer. Every read is bounds-checked and
//! reports the section it belongs to; counts are bounded by the bytes that remain.

use crate::MAX_PAYLOAD;
use crate::error::{DecodeError, EncodeError, Section};

/// A cursor over one packet payload (the bytes after the 4-byte header).
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// The section being decoded, stamped on every error.
    pub(crate) section: Section,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8], section: Section) -> Reader<'a> {
        Reader { buf, pos: 0, section }
    }

    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.remaining() < n {
            return Err(DecodeError::Truncated { section: self.section, offset: self.pos, needed: n });
        }
        let bytes = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    pub(crate) fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.array::<1>()?[0])
    }

    pub(crate) fn u16(&mut self) -> Result<u16, DecodeError> {
        Ok(u16::from_le_bytes(self.array()?))
    }

    pub(crate) fn i32(&mut self) -> Result<i32, DecodeError> {
        Ok(i32::from_le_bytes(self.array()?))
    }

    pub(crate) fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    pub(crate) fn u64(&mut self) -> Result<u64, DecodeError> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    pub(crate) fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.array()?))
    }

    pub(crate) fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_le_bytes(self.array()?))
    }

    pub(crate) fn vec3(&mut self) -> Result<[f32; 3], DecodeError> {
        Ok([self.f32()?, self.f32()?, self.f32()?])
    }

    pub(crate) fn vec4(&mut self) -> Result<[f32; 4], DecodeError> {
        Ok([self.f32()?, self.f32()?, self.f32()?, self.f32()?])
    }

    pub(crate) fn version(&mut self) -> Result<crate::Version, DecodeError> {
        Ok(crate::Version::from_bytes(self.array()?))
    }

    /// A NUL-terminated string; invalid UTF-8 is replaced (names are shown, not parsed).
    pub(crate) fn cstring(&mut self) -> Result<String, DecodeError> {
        let rest = &self.buf[self.pos..];
        let Some(len) = rest.iter().position(|&b| b == 0) else {
            return Err(DecodeError::BadString { section: self.section, offset: self.pos });
        };
        let text = String::from_utf8_lossy(&rest[..len]).into_owned();
        self.pos += len + 1;
        Ok(text)
    }

    /// A string in a fixed field of `width` bytes, NUL-terminated inside it; the whole field is
    /// consumed (bytes after the NUL are ignored, as Motive leaves garbage there).
    pub(crate) fn fixed_string(&mut self, width: usize) -> Result<String, DecodeError> {
        let start = self.pos;
        let field = self.take(width)?;
        let Some(len) = field.iter().position(|&b| b == 0) else {
            return Err(DecodeError::BadString { section: self.section, offset: start });
        };
        Ok(String::from_utf8_lossy(&field[..len]).into_owned())
    }

    /// An `i32` element count, checked to be non-negative and to fit the remaining bytes given
    /// that each element takes at least `min_element_bytes` (so a caller can allocate it).
    pub(crate) fn count(&mut self, min_element_bytes: usize) -> Result<usize, DecodeError> {
        let count = self.i32()?;
        self.check_count(count, min_element_bytes)
    }

    pub(crate) fn check_count(&self, count: i32, min_element_bytes: usize) -> Result<usize, DecodeError> {
        let Ok(n) = usize::try_from(count) else {
            return Err(DecodeError::NegativeCount { section: self.section, count });
        };
        let needed = n.saturating_mul(min_element_bytes);
        if needed > self.remaining() {
            return Err(DecodeError::CountTooLarge {
                section: self.section,
                count,
                needed,
                remaining: self.remaining(),
            });
        }
        Ok(n)
    }

    /// Errors unless every byte was consumed.
    pub(crate) fn finish(&self) -> Result<(), DecodeError> {
        match self.remaining() {
            0 => Ok(()),
            count => Err(DecodeError::TrailingBytes { section: self.section, count }),
        }
    }
}

/// Builds one packet: header first, payload length patched by [`Writer::finish`].
pub(crate) struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    pub(crate) fn new(message_id: u16) -> Writer {
        let mut buf = Vec::with_capacity(256);
        buf.extend_from_slice(&message_id.to_le_bytes());
        buf.extend_from_slice(&[0, 0]);
        Writer { buf }
    }

    pub(crate) fn len(&self) -> usize {
        self.buf.len()
    }

    pub(crate) fn bytes(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    pub(crate) fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    pub(crate) fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn f64(&mut self, v: f64) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn f32s(&mut self, values: &[f32]) {
        for &v in values {
            self.f32(v);
        }
    }

    pub(crate) fn version(&mut self, v: crate::Version) {
        self.bytes(&v.to_bytes());
    }

    /// An element count; lengths beyond `i32` cannot fit a packet anyway.
    pub(crate) fn count(&mut self, n: usize) -> Result<(), EncodeError> {
        let n = i32::try_from(n).map_err(|_| EncodeError::Oversized { size: n })?;
        self.i32(n);
        Ok(())
    }

    /// A NUL-terminated string.
    pub(crate) fn cstring(&mut self, field: &'static str, s: &str) -> Result<(), EncodeError> {
        if s.as_bytes().contains(&0) {
            return Err(EncodeError::StringContainsNul { field });
        }
        self.bytes(s.as_bytes());
        self.u8(0);
        Ok(())
    }

    /// A string NUL-padded to a fixed field of `width` bytes.
    pub(crate) fn fixed_string(&mut self, field: &'static str, s: &str, width: usize) -> Result<(), EncodeError> {
        if s.as_bytes().contains(&0) {
            return Err(EncodeError::StringContainsNul { field });
        }
        if s.len() >= width {
            return Err(EncodeError::StringTooLong { field, len: s.len(), max: width });
        }
        self.bytes(s.as_bytes());
        self.buf.resize(self.buf.len() + width - s.len(), 0);
        Ok(())
    }

    /// Reserves an `i32` to be filled by [`Writer::patch_byte_count`]; returns its position.
    pub(crate) fn reserve_i32(&mut self) -> usize {
        let at = self.buf.len();
        self.i32(0);
        at
    }

    /// Writes at `at` the number of bytes written since the reserved field.
    pub(crate) fn patch_byte_count(&mut self, at: usize) -> Result<(), EncodeError> {
        let size = self.buf.len() - at - 4;
        let n = i32::try_from(size).map_err(|_| EncodeError::Oversized { size })?;
        self.buf[at..at + 4].copy_from_slice(&n.to_le_bytes());
        Ok(())
    }

    /// Patches the header's `nDataBytes`; errors if the payload exceeds [`MAX_PAYLOAD`].
    pub(crate) fn finish(mut self) -> Result<Vec<u8>, EncodeError> {
        let size = self.buf.len() - 4;
        if size > MAX_PAYLOAD {
            return Err(EncodeError::Oversized { size });
        }
        // MAX_PAYLOAD < u16::MAX, so the cast is exact.
        self.buf[2..4].copy_from_slice(&(size as u16).to_le_bytes());
        Ok(self.buf)
    }
}
