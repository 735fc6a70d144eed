//! JSON Schemas of LCM structs, for tools that read messages as JSON (an MCAP file's
//! `jsonschema` schemas, which Foxglove uses to list and plot fields).
//!
//! The JSON form these schemas describe is the one the generated `write_json` writes:
//! - a struct is an object with one property per member, all required, no others;
//! - an array, fixed or variable, is a JSON array, one level per dimension (a fixed
//!   dimension also fixes the array's length); the length members of variable arrays
//!   stay, as on the wire;
//! - integers and bytes are integers (bounded by their LCM type, except `int64_t`, whose
//!   range JSON Schema validators cannot all hold), booleans are booleans, strings are
//!   strings;
//! - a `float` or `double` is a number, or `null` when it is not finite (JSON has no NaN
//!   and no infinity).
//!
//! Nested structs are written inline, so a reader that does not resolve references still
//! sees every field. Only a struct that contains itself (through a variable array) needs a
//! reference: `#` for the root, `#/$defs/<package.name>` for another.

use std::fmt::Write as _;

use crate::ast::{Dim, Primitive, Schema, TypeRef};

/// The JSON Schema (draft 2020-12) of the struct `full_name`, as compact JSON text.
///
/// # Panics
/// If `full_name` is not a struct of `schema` (the emitter calls it only for its own).
pub fn json_schema(schema: &Schema, full_name: &str) -> String {
    let mut w = SchemaWriter { schema, root: full_name, stack: Vec::new(), needed: Vec::new() };
    let mut out = String::from("{\"$schema\":\"https://json-schema.org/draft/2020-12/schema\",");
    let body = w.object(full_name);
    // `body` is `{...}`; the root's keywords go into the same object.
    out.push_str(&body[1..body.len() - 1]);
    let mut defs = String::new();
    let mut done: Vec<String> = Vec::new();
    while let Some(name) = w.needed.iter().find(|n| !done.contains(n)).cloned() {
        done.push(name.clone());
        let def = w.object(&name);
        let _ = write!(defs, "{}{}:{def}", if defs.is_empty() { "" } else { "," }, quote(&name));
    }
    if !defs.is_empty() {
        let _ = write!(out, ",\"$defs\":{{{defs}}}");
    }
    out.push('}');
    out
}

struct SchemaWriter<'a> {
    schema: &'a Schema,
    root: &'a str,
    /// The structs being expanded, outermost first.
    stack: Vec<String>,
    /// Structs referred to by `$defs` because they contain themselves.
    needed: Vec<String>,
}

impl SchemaWriter<'_> {
    fn object(&mut self, full_name: &str) -> String {
        let s = self.schema.get(full_name).expect("the struct is in the schema");
        self.stack.push(full_name.to_owned());
        let mut props = String::new();
        let mut required = String::new();
        for (i, m) in s.members.iter().enumerate() {
            let sep = if i == 0 { "" } else { "," };
            let doc = (!m.doc.is_empty()).then_some(m.doc.as_str());
            let value = self.member(&m.ty, &m.dims, doc);
            let _ = write!(props, "{sep}{}:{value}", quote(&m.name));
            let _ = write!(required, "{sep}{}", quote(&m.name));
        }
        self.stack.pop();
        let mut out = format!("{{\"title\":{},", quote(full_name));
        if !s.doc.is_empty() {
            let _ = write!(out, "\"description\":{},", quote(&s.doc));
        }
        let _ = write!(
            out,
            "\"type\":\"object\",\"properties\":{{{props}}},\"required\":[{required}],\"additionalProperties\":false}}"
        );
        out
    }

    /// The schema of a value of `ty` with `dims`, with `doc` as its description.
    fn member(&mut self, ty: &TypeRef, dims: &[Dim], doc: Option<&str>) -> String {
        let described = |body: &str, text: Option<String>| match text {
            Some(t) => format!("{{\"description\":{},{}", quote(&t), &body[1..]),
            None => body.to_owned(),
        };
        match dims.split_first() {
            None => {
                let body = match ty {
                    TypeRef::Primitive(p) => primitive(*p).to_owned(),
                    TypeRef::Struct(n) if n == self.root && self.stack.iter().any(|s| s == n) => {
                        "{\"$ref\":\"#\"}".into()
                    }
                    TypeRef::Struct(n) if self.stack.contains(n) => {
                        if !self.needed.contains(n) {
                            self.needed.push(n.clone());
                        }
                        format!("{{\"$ref\":{}}}", quote(&format!("#/$defs/{n}")))
                    }
                    TypeRef::Struct(n) => self.object(n),
                };
                described(&body, doc.map(str::to_owned))
            }
            Some((d, rest)) => {
                let items = self.member(ty, rest, None);
                match d {
                    Dim::Const { size, .. } => described(
                        &format!("{{\"type\":\"array\",\"items\":{items},\"minItems\":{size},\"maxItems\":{size}}}"),
                        doc.map(str::to_owned),
                    ),
                    Dim::Var(len) => described(
                        &format!("{{\"type\":\"array\",\"items\":{items}}}"),
                        Some(match doc {
                            Some(d) => format!("{d} ({len} elements)"),
                            None => format!("{len} elements"),
                        }),
                    ),
                }
            }
        }
    }
}

fn primitive(p: Primitive) -> &'static str {
    match p {
        Primitive::Int8 => "{\"type\":\"integer\",\"minimum\":-128,\"maximum\":127}",
        Primitive::Int16 => "{\"type\":\"integer\",\"minimum\":-32768,\"maximum\":32767}",
        Primitive::Int32 => "{\"type\":\"integer\",\"minimum\":-2147483648,\"maximum\":2147483647}",
        Primitive::Int64 => "{\"type\":\"integer\"}",
        Primitive::Byte => "{\"type\":\"integer\",\"minimum\":0,\"maximum\":255}",
        Primitive::Float | Primitive::Double => "{\"type\":[\"number\",\"null\"]}",
        Primitive::String => "{\"type\":\"string\"}",
        Primitive::Boolean => "{\"type\":\"boolean\"}",
    }
}

/// `s` as a JSON string literal.
pub fn quote(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    write_quoted(&mut out, s);
    out
}

/// Appends `s` as a JSON string literal to `out`: quotes, backslashes and control
/// characters escaped, everything else as it is (the generated `write_json` uses this
/// too, through the messages' JSON runtime).
pub fn write_quoted(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schema(text: &str) -> Schema {
        Schema::new(crate::parse::parse_file("t.lcm", text).expect("parses")).expect("valid")
    }

    #[test]
    fn members_arrays_and_nested_structs() {
        let s = schema(
            "package p;\n// A pose.\nstruct pose_t { double xyz[3]; }\nstruct s_t {\n  int8_t n;\n  // The poses.\n  pose_t poses[n];\n  string name;\n  byte raw[2];\n}\n",
        );
        let text = json_schema(&s, "p.s_t");
        assert!(text.starts_with("{\"$schema\":\"https://json-schema.org/draft/2020-12/schema\",\"title\":\"p.s_t\""));
        assert!(text.contains("\"n\":{\"type\":\"integer\",\"minimum\":-128,\"maximum\":127}"), "{text}");
        // The nested struct is inline, with its own description; the variable array
        // says what sizes it.
        assert!(
            text.contains("\"poses\":{\"description\":\"The poses. (n elements)\",\"type\":\"array\",\"items\":{\"title\":\"p.pose_t\",\"description\":\"A pose.\""),
            "{text}"
        );
        assert!(
            text.contains(
                "\"xyz\":{\"type\":\"array\",\"items\":{\"type\":[\"number\",\"null\"]},\"minItems\":3,\"maxItems\":3}"
            ),
            "{text}"
        );
        assert!(
            text.contains("\"required\":[\"n\",\"poses\",\"name\",\"raw\"],\"additionalProperties\":false"),
            "{text}"
        );
        assert!(!text.contains("$defs"), "nothing recursive, nothing referenced: {text}");
    }

    #[test]
    fn a_struct_that_contains_itself_is_referenced() {
        let s = schema(
            "package p;\nstruct tree_t { int32_t n; tree_t children[n]; }\nstruct forest_t { int32_t k; tree_t trees[k]; }\n",
        );
        let root = json_schema(&s, "p.tree_t");
        assert!(root.contains("\"items\":{\"$ref\":\"#\"}"), "{root}");
        assert!(!root.contains("$defs"), "{root}");
        let forest = json_schema(&s, "p.forest_t");
        assert!(forest.contains("\"items\":{\"$ref\":\"#/$defs/p.tree_t\"}"), "{forest}");
        assert!(forest.contains(",\"$defs\":{\"p.tree_t\":{\"title\":\"p.tree_t\""), "{forest}");
        // The definition refers to itself through $defs too.
        let defs = &forest[forest.find("\"$defs\"").expect("defs")..];
        assert!(defs.contains("\"$ref\":\"#/$defs/p.tree_t\""), "{defs}");
    }

    #[test]
    fn quoting_escapes_what_json_requires() {
        assert_eq!(quote("a\"b\\c\nd\u{1}é"), "\"a\\\"b\\\\c\\nd\\u0001é\"");
    }
}
