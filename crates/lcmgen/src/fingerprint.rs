//! Type fingerprints, computed exactly as `lcm-gen` computes them.
//!
//! ```text
//! hash_update(v, c)        = ((v << 8) ^ (v >> 55)) + c      (i64, wrapping, arithmetic shift)
//! hash_string_update(v, s) = hash_update(v, len(s)), then hash_update(v, byte) per byte (as i8)
//! base_hash(T)             = from 0x12345678, per member: name; type name if primitive;
//!                            ndims (always, also 0); per dim: mode (0 const, 1 var) and size token
//! fingerprint(T, parents)  = 0 if T in parents, else
//!                            rotl1(base_hash(T) + Σ fingerprint(S, parents + T) over struct members S)
//! ```
//! The struct's own name, its package and its constants are not hashed.

use crate::ast::{Dim, Schema, Struct, TypeRef};

fn hash_update(v: i64, c: i8) -> i64 {
    (v.wrapping_shl(8) ^ (v >> 55)).wrapping_add(i64::from(c))
}

fn hash_string_update(mut v: i64, s: &str) -> i64 {
    // lcm-gen feeds the length and the bytes through a signed char.
    v = hash_update(v, s.len() as i8);
    for b in s.bytes() {
        v = hash_update(v, b as i8);
    }
    v
}

/// The hash of one struct's own members, before nested types are added.
pub fn base_hash(s: &Struct) -> u64 {
    let mut v: i64 = 0x1234_5678;
    for m in &s.members {
        v = hash_string_update(v, &m.name);
        if let TypeRef::Primitive(p) = m.ty {
            v = hash_string_update(v, p.lcm_name());
        }
        v = hash_update(v, m.dims.len() as i8);
        for d in &m.dims {
            match d {
                Dim::Const { token, .. } => {
                    v = hash_update(v, 0);
                    v = hash_string_update(v, token);
                }
                Dim::Var(name) => {
                    v = hash_update(v, 1);
                    v = hash_string_update(v, name);
                }
            }
        }
    }
    v as u64
}

/// The fingerprint that starts every encoded message of type `full_name`.
///
/// # Panics
/// Never for a [`Schema`], whose references were resolved when it was built; an
/// unknown name contributes 0.
pub fn fingerprint(schema: &Schema, full_name: &str) -> u64 {
    fingerprint_rec(schema, full_name, &mut Vec::new())
}

fn fingerprint_rec(schema: &Schema, name: &str, parents: &mut Vec<String>) -> u64 {
    if parents.iter().any(|p| p == name) {
        return 0;
    }
    let Some(s) = schema.get(name) else { return 0 };
    let mut h = base_hash(s);
    parents.push(name.to_owned());
    for m in &s.members {
        if let TypeRef::Struct(inner) = &m.ty {
            h = h.wrapping_add(fingerprint_rec(schema, inner, parents));
        }
    }
    parents.pop();
    h.rotate_left(1)
}

/// Fingerprints of every struct in the schema, in schema order.
pub fn fingerprints(schema: &Schema) -> Vec<(String, u64)> {
    schema.structs.iter().map(|s| (s.full_name(), fingerprint(schema, &s.full_name()))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse_file;

    /// The reference schema and fingerprints recorded from lcm-gen 1.3.1 and 1.5.3.
    #[test]
    fn matches_lcm_gen_reference_vector() {
        let src = "package feas;\nstruct inner_t { int16_t id; float gain; byte flags; }\n\
                   struct sample_t { int64_t utime; double position[6]; int32_t n; double v[n];\n\
                   string name; boolean enabled; inner_t inner; }\n";
        let schema = Schema::new(parse_file("feas.lcm", src).unwrap_or_else(|e| panic!("{e}")))
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(fingerprint(&schema, "feas.sample_t"), 0x04df1bcb3c81a404);
        assert_eq!(fingerprint(&schema, "feas.inner_t"), 0x8ba34221e4a1732f);
        // inner_t has no nested types, so its fingerprint is its rotated base hash.
        assert_eq!(base_hash(schema.get("feas.inner_t").unwrap_or_else(|| unreachable!())), 0xc5d1a110f250b997);
    }
}
