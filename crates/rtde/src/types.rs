//! The RTDE wire types (`DOUBLE`, `VECTOR6D`, …) and the typed value of one field.

use std::fmt;

/// One RTDE field type as named in setup replies; all encodings are big-endian.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// `BOOL`, one byte, 0 or 1 (any non-zero byte decodes as `true`).
    Bool,
    /// `UINT8`, one byte.
    Uint8,
    /// `UINT32`, four bytes.
    Uint32,
    /// `UINT64`, eight bytes.
    Uint64,
    /// `INT32`, four bytes, two's complement.
    Int32,
    /// `DOUBLE`, IEEE 754 binary64.
    Double,
    /// `VECTOR3D`, three doubles.
    Vector3d,
    /// `VECTOR6D`, six doubles.
    Vector6d,
    /// `VECTOR6INT32`, six `INT32`.
    Vector6Int32,
    /// `VECTOR6UINT32`, six `UINT32`.
    Vector6Uint32,
}

impl DataType {
    /// Every type, in the order of the table above.
    pub const ALL: [DataType; 10] = [
        DataType::Bool,
        DataType::Uint8,
        DataType::Uint32,
        DataType::Uint64,
        DataType::Int32,
        DataType::Double,
        DataType::Vector3d,
        DataType::Vector6d,
        DataType::Vector6Int32,
        DataType::Vector6Uint32,
    ];

    /// The encoded size in bytes.
    pub const fn size(self) -> usize {
        match self {
            DataType::Bool | DataType::Uint8 => 1,
            DataType::Uint32 | DataType::Int32 => 4,
            DataType::Uint64 | DataType::Double => 8,
            DataType::Vector3d | DataType::Vector6Int32 | DataType::Vector6Uint32 => 24,
            DataType::Vector6d => 48,
        }
    }

    /// The name used in setup replies (`"VECTOR6D"`).
    pub const fn name(self) -> &'static str {
        match self {
            DataType::Bool => "BOOL",
            DataType::Uint8 => "UINT8",
            DataType::Uint32 => "UINT32",
            DataType::Uint64 => "UINT64",
            DataType::Int32 => "INT32",
            DataType::Double => "DOUBLE",
            DataType::Vector3d => "VECTOR3D",
            DataType::Vector6d => "VECTOR6D",
            DataType::Vector6Int32 => "VECTOR6INT32",
            DataType::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// The type with this setup-reply name, if any (exact, case-sensitive).
    pub fn from_name(name: &str) -> Option<DataType> {
        DataType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The all-zero value of this type.
    pub const fn zero(self) -> Value {
        match self {
            DataType::Bool => Value::Bool(false),
            DataType::Uint8 => Value::Uint8(0),
            DataType::Uint32 => Value::Uint32(0),
            DataType::Uint64 => Value::Uint64(0),
            DataType::Int32 => Value::Int32(0),
            DataType::Double => Value::Double(0.0),
            DataType::Vector3d => Value::Vector3d([0.0; 3]),
            DataType::Vector6d => Value::Vector6d([0.0; 6]),
            DataType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            DataType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
        }
    }
}

impl fmt::Display for DataType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The value of one field of a data package.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// `BOOL`.
    Bool(bool),
    /// `UINT8`.
    Uint8(u8),
    /// `UINT32`.
    Uint32(u32),
    /// `UINT64`.
    Uint64(u64),
    /// `INT32`.
    Int32(i32),
    /// `DOUBLE`.
    Double(f64),
    /// `VECTOR3D`.
    Vector3d([f64; 3]),
    /// `VECTOR6D`.
    Vector6d([f64; 6]),
    /// `VECTOR6INT32`.
    Vector6Int32([i32; 6]),
    /// `VECTOR6UINT32`.
    Vector6Uint32([u32; 6]),
}

impl Value {
    /// The wire type of this value.
    pub const fn data_type(&self) -> DataType {
        match self {
            Value::Bool(_) => DataType::Bool,
            Value::Uint8(_) => DataType::Uint8,
            Value::Uint32(_) => DataType::Uint32,
            Value::Uint64(_) => DataType::Uint64,
            Value::Int32(_) => DataType::Int32,
            Value::Double(_) => DataType::Double,
            Value::Vector3d(_) => DataType::Vector3d,
            Value::Vector6d(_) => DataType::Vector6d,
            Value::Vector6Int32(_) => DataType::Vector6Int32,
            Value::Vector6Uint32(_) => DataType::Vector6Uint32,
        }
    }

    /// The double, if this is a `DOUBLE`.
    pub const fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Double(v) => Some(*v),
            _ => None,
        }
    }

    /// The six doubles, if this is a `VECTOR6D`.
    pub const fn as_vector6d(&self) -> Option<[f64; 6]> {
        match self {
            Value::Vector6d(v) => Some(*v),
            _ => None,
        }
    }

    /// The three doubles, if this is a `VECTOR3D`.
    pub const fn as_vector3d(&self) -> Option<[f64; 3]> {
        match self {
            Value::Vector3d(v) => Some(*v),
            _ => None,
        }
    }

    /// The integer, if this is an `INT32`.
    pub const fn as_i32(&self) -> Option<i32> {
        match self {
            Value::Int32(v) => Some(*v),
            _ => None,
        }
    }

    /// The integer, if this is a `UINT32`.
    pub const fn as_u32(&self) -> Option<u32> {
        match self {
            Value::Uint32(v) => Some(*v),
            _ => None,
        }
    }

    /// The integer, if this is a `UINT64`.
    pub const fn as_u64(&self) -> Option<u64> {
        match self {
            Value::Uint64(v) => Some(*v),
            _ => None,
        }
    }

    /// The byte, if this is a `UINT8`.
    pub const fn as_u8(&self) -> Option<u8> {
        match self {
            Value::Uint8(v) => Some(*v),
            _ => None,
        }
    }

    /// The flag, if this is a `BOOL`.
    pub const fn as_bool(&self) -> Option<bool> {
        match self {
            Value::Bool(v) => Some(*v),
            _ => None,
        }
    }

    /// Appends the big-endian encoding (exactly `data_type().size()` bytes).
    pub fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(v) => out.push(u8::from(*v)),
            Value::Uint8(v) => out.push(*v),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    /// Decodes one value of type `ty` from the start of `bytes`; `None` when `bytes` is
    /// shorter than `ty.size()`. Extra bytes are ignored.
    pub fn decode(ty: DataType, bytes: &[u8]) -> Option<Value> {
        let b = bytes.get(..ty.size())?;
        Some(match ty {
            DataType::Bool => Value::Bool(b[0] != 0),
            DataType::Uint8 => Value::Uint8(b[0]),
            DataType::Uint32 => Value::Uint32(u32::from_be_bytes(arr4(b, 0))),
            DataType::Uint64 => Value::Uint64(u64::from_be_bytes(arr8(b, 0))),
            DataType::Int32 => Value::Int32(i32::from_be_bytes(arr4(b, 0))),
            DataType::Double => Value::Double(f64::from_be_bytes(arr8(b, 0))),
            DataType::Vector3d => Value::Vector3d(std::array::from_fn(|i| f64::from_be_bytes(arr8(b, 8 * i)))),
            DataType::Vector6d => Value::Vector6d(std::array::from_fn(|i| f64::from_be_bytes(arr8(b, 8 * i)))),
            DataType::Vector6Int32 => Value::Vector6Int32(std::array::from_fn(|i| i32::from_be_bytes(arr4(b, 4 * i)))),
            DataType::Vector6Uint32 => {
                Value::Vector6Uint32(std::array::from_fn(|i| u32::from_be_bytes(arr4(b, 4 * i))))
            }
        })
    }
}

/// Four bytes from `b[at..]`; `b` has been length-checked by the caller (missing bytes
/// would read as zero rather than panic).
fn arr4(b: &[u8], at: usize) -> [u8; 4] {
    std::array::from_fn(|i| b.get(at + i).copied().unwrap_or(0))
}

/// Eight bytes from `b[at..]`, as [`arr4`].
fn arr8(b: &[u8], at: usize) -> [u8; 8] {
    std::array::from_fn(|i| b.get(at + i).copied().unwrap_or(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_sizes_match_the_reference() {
        let sizes = [1, 1, 4, 8, 4, 8, 24, 48, 24, 24];
        for (ty, size) in DataType::ALL.into_iter().zip(sizes) {
            assert_eq!(DataType::from_name(ty.name()), Some(ty));
            assert_eq!(ty.size(), size, "{ty}");
            let mut out = Vec::new();
            ty.zero().encode(&mut out);
            assert_eq!(out.len(), size);
            assert_eq!(Value::decode(ty, &out), Some(ty.zero()));
            assert_eq!(Value::decode(ty, &out[..size - 1]), None);
        }
        assert_eq!(DataType::from_name("double"), None);
    }
}
