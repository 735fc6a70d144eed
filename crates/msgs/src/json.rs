//! Messages as JSON, for tools outside LCM (an MCAP file for Foxglove, `hrc log export`).
//!
//! Every generated type implements [`ToJson`]: its JSON Schema (draft 2020-12, nested
//! structs inline, written by `hrc-lcmgen` at build time) and a writer of the JSON that
//! schema describes. A struct is an object with its members in declaration order, arrays
//! are arrays, and a `float` or `double` that is not finite is `null` (JSON has neither
//! NaN nor infinity). Numbers are written in Rust's shortest round-trip form, so a
//! reader recovers every finite value bit for bit (a `float` as the same `f32`).
//!
//! ```
//! use hrc_msgs::{ToJson, hrc::MocapFrame};
//! let m = MocapFrame { utime: 5, ..Default::default() };
//! assert!(m.to_json().starts_with("{\"utime\":5,"));
//! assert!(MocapFrame::JSON_SCHEMA.contains("\"title\":\"hrc.mocap_frame_t\""));
//! ```

use std::fmt::Write as _;

/// A type with a JSON form and its JSON Schema. Implemented by the generated structs.
pub trait ToJson {
    /// The JSON Schema of the form [`ToJson::write_json`] writes.
    const JSON_SCHEMA: &'static str;

    /// Appends the JSON form to `out`.
    fn write_json(&self, out: &mut String);

    /// The JSON form in a new string.
    fn to_json(&self) -> String {
        let mut out = String::new();
        self.write_json(&mut out);
        out
    }
}

/// Appends an integer.
pub fn integer(out: &mut String, v: i64) {
    let _ = write!(out, "{v}");
}

/// Appends a boolean.
pub fn boolean(out: &mut String, v: bool) {
    out.push_str(if v { "true" } else { "false" });
}

/// Appends a `double`: its shortest round-trip form, or `null` if not finite.
pub fn double(out: &mut String, v: f64) {
    if v.is_finite() {
        // `Debug` is the shortest round-trip form and always valid JSON for a finite
        // value (`1.0`, `1e-7`, `-0.0`), unlike `Display`, which never uses an exponent.
        let _ = write!(out, "{v:?}");
    } else {
        out.push_str("null");
    }
}

/// Appends a `float`: the shortest form that reads back as the same `f32`, or `null`.
pub fn float(out: &mut String, v: f32) {
    if v.is_finite() {
        let _ = write!(out, "{v:?}");
    } else {
        out.push_str("null");
    }
}

/// Appends a string literal, escaped as JSON requires (the escaping of the schemas'
/// own strings, `hrc_lcmgen::json_schema::write_quoted`).
pub fn string(out: &mut String, s: &str) {
    hrc_lcmgen::json_schema::write_quoted(out, s);
}
