//! Rust code generation.
//!
//! For each LCM struct `pkg.foo_bar_t` the output has, in module `pkg`, a plain struct
//! `FooBar` (fixed arrays as arrays, variable arrays as `Vec`, nested structs inline),
//! its constants as associated consts, a `Default` impl, and an impl of the runtime's
//! `Message` trait (`encode_body`, `decode_body`, `encoded_body_size`, `FINGERPRINT`,
//! `MIN_BODY_SIZE`). Variable-length arrays keep their LCM length member: `encode`
//! fails with a typed error when it disagrees with the `Vec`'s length, and `decode`
//! checks every length against the bytes left before it allocates.
//!
//! With `Options::fill` the output also has `fill_random`, used by property tests; with
//! `Options::json`, an impl of the JSON runtime's `ToJson` (the struct's JSON Schema and a
//! writer of the JSON form that schema describes).

use std::fmt::Write as _;

use crate::ast::{Dim, Primitive, Schema, Struct, TypeRef};
use crate::fingerprint::fingerprint;

/// Where the generated code finds its runtime and itself.
#[derive(Debug, Clone)]
pub struct Options {
    /// Path of the runtime module (`Reader`, `Writer`, `Message`, errors).
    pub runtime: String,
    /// Path of the module the generated file is included into.
    pub root: String,
    /// Emit `fill_random` constructors behind `#[cfg(feature = "<this>")]`, if set.
    pub fill_feature: Option<String>,
    /// Path of the JSON runtime module (`ToJson` and its value writers); if set, every
    /// struct implements `ToJson`: its JSON Schema ([`crate::json_schema`]) and
    /// `write_json`.
    pub json: Option<String>,
}

/// The Rust name of an LCM struct: `ur10e_state_t` → `Ur10eState`.
pub fn rust_type_name(lcm_name: &str) -> String {
    let mut parts: Vec<&str> = lcm_name.split('_').filter(|p| !p.is_empty()).collect();
    if parts.len() > 1 && parts.last() == Some(&"t") {
        parts.pop();
    }
    parts
        .iter()
        .map(|p| {
            let mut c = p.chars();
            match c.next() {
                Some(f) => f.to_ascii_uppercase().to_string() + c.as_str(),
                None => String::new(),
            }
        })
        .collect()
}

/// The Rust module of an LCM package (`a.b` → `a_b`; no package → `root`).
pub fn rust_module_name(package: &str) -> String {
    if package.is_empty() { "root".to_owned() } else { package.replace('.', "_") }
}

const KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for", "if", "impl", "in",
    "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "self", "Self", "static", "struct", "super",
    "trait", "true", "type", "unsafe", "use", "where", "while", "async", "await", "dyn", "abstract", "become", "box",
    "do", "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen",
];

fn field_ident(name: &str) -> String {
    if KEYWORDS.contains(&name) { format!("r#{name}") } else { name.to_owned() }
}

fn prim_rust(p: Primitive) -> &'static str {
    match p {
        Primitive::Int8 => "i8",
        Primitive::Int16 => "i16",
        Primitive::Int32 => "i32",
        Primitive::Int64 => "i64",
        Primitive::Byte => "u8",
        Primitive::Float => "f32",
        Primitive::Double => "f64",
        Primitive::String => "String",
        Primitive::Boolean => "bool",
    }
}

fn prim_zero(p: Primitive) -> &'static str {
    match p {
        Primitive::Float => "0.0f32",
        Primitive::Double => "0.0f64",
        Primitive::String => "String::new()",
        Primitive::Boolean => "false",
        Primitive::Byte => "0u8",
        _ => "0",
    }
}

/// Reader/Writer/FillRng method name for a primitive.
fn prim_method(p: Primitive) -> &'static str {
    match p {
        Primitive::Int8 => "i8",
        Primitive::Int16 => "i16",
        Primitive::Int32 => "i32",
        Primitive::Int64 => "i64",
        Primitive::Byte => "u8",
        Primitive::Float => "f32",
        Primitive::Double => "f64",
        Primitive::String => "string",
        Primitive::Boolean => "bool",
    }
}

struct Gen<'a> {
    schema: &'a Schema,
    opts: &'a Options,
}

impl Gen<'_> {
    fn struct_path(&self, full_name: &str) -> String {
        let s = self.schema.get(full_name).expect("schema references are resolved");
        format!("{}::{}::{}", self.opts.root, rust_module_name(&s.package), rust_type_name(&s.name))
    }

    fn elem_type(&self, ty: &TypeRef) -> String {
        match ty {
            TypeRef::Primitive(p) => prim_rust(*p).to_owned(),
            TypeRef::Struct(n) => self.struct_path(n),
        }
    }

    fn rust_type(&self, ty: &TypeRef, dims: &[Dim]) -> String {
        match dims.split_first() {
            None => self.elem_type(ty),
            Some((Dim::Const { size, .. }, rest)) => format!("[{}; {size}]", self.rust_type(ty, rest)),
            Some((Dim::Var(_), rest)) => format!("Vec<{}>", self.rust_type(ty, rest)),
        }
    }

    /// Minimum encoded size of one element of `ty` as a const expression.
    fn elem_min(&self, ty: &TypeRef) -> String {
        match ty {
            TypeRef::Primitive(p) => p.min_size().to_string(),
            TypeRef::Struct(n) => format!("<{} as {}::Message>::MIN_BODY_SIZE", self.struct_path(n), self.opts.runtime),
        }
    }

    /// Minimum encoded size of a value with these dims, as a runtime expression over the
    /// already-decoded length locals (negative lengths count as 0; they fail later).
    fn min_size_runtime(&self, ty: &TypeRef, dims: &[Dim]) -> String {
        let mut factors = vec![format!("({})", self.elem_min(ty))];
        for d in dims {
            match d {
                Dim::Const { size, .. } => factors.push(format!("{size}usize")),
                Dim::Var(n) => factors.push(format!("usize::try_from(f_{n}).unwrap_or(0)")),
            }
        }
        format!("{}::mul_sizes(&[{}])", self.opts.runtime, factors.join(", "))
    }

    fn is_copy_prim(ty: &TypeRef) -> Option<Primitive> {
        match ty {
            TypeRef::Primitive(p) if *p != Primitive::String => Some(*p),
            _ => None,
        }
    }

    fn encode(&self, out: &mut String, field: &str, expr: &str, ty: &TypeRef, dims: &[Dim], depth: usize) {
        let ind = "        ".to_owned() + &"    ".repeat(depth);
        match dims.split_first() {
            None => match ty {
                TypeRef::Primitive(Primitive::String) => {
                    let _ = writeln!(out, "{ind}w.string(\"{field}\", {expr})?;");
                }
                TypeRef::Primitive(p) => {
                    let _ = writeln!(out, "{ind}w.{}(*{expr});", prim_method(*p));
                }
                TypeRef::Struct(_) => {
                    let _ = writeln!(out, "{ind}{}::Message::encode_body({expr}, w)?;", self.opts.runtime);
                }
            },
            Some((d, rest)) => {
                if let Dim::Var(len) = d {
                    let _ = writeln!(
                        out,
                        "{ind}w.check_len(\"{field}\", \"{len}\", i64::from(self.{}), {expr}.len())?;",
                        field_ident(len)
                    );
                }
                let var = format!("x{depth}");
                let _ = writeln!(out, "{ind}for {var} in {expr}.iter() {{");
                self.encode(out, field, &var, ty, rest, depth + 1);
                let _ = writeln!(out, "{ind}}}");
            }
        }
    }

    fn decode(&self, field: &str, ty: &TypeRef, dims: &[Dim]) -> String {
        let rt = &self.opts.runtime;
        match dims.split_first() {
            None => match ty {
                TypeRef::Primitive(Primitive::String) => format!("r.string(\"{field}\")?"),
                TypeRef::Primitive(p) => format!("r.{}()?", prim_method(*p)),
                TypeRef::Struct(n) => format!("<{} as {rt}::Message>::decode_body(r)?", self.struct_path(n)),
            },
            Some((Dim::Const { size, .. }, rest)) => {
                if let Some(p) = Self::is_copy_prim(ty).filter(|_| rest.iter().all(|d| matches!(d, Dim::Const { .. })))
                {
                    // Copy elements: start from zeros and fill in place.
                    let mut zero = prim_zero(p).to_owned();
                    for d in dims.iter().rev() {
                        if let Dim::Const { size, .. } = d {
                            zero = format!("[{zero}; {size}]");
                        }
                    }
                    let mut body = format!("*a{} = r.{}()?;", dims.len(), prim_method(p));
                    for k in (0..dims.len()).rev() {
                        body = format!("for a{} in a{k}.iter_mut() {{ {body} }}", k + 1);
                    }
                    format!("{{ let mut a0 = {zero}; {body} a0 }}")
                } else {
                    let inner = self.decode(field, ty, rest);
                    let min = self.min_size_runtime(ty, rest);
                    format!(
                        "{{ let n = r.check_count(\"{field}\", {size}, {min})?; let mut v = Vec::with_capacity(n); \
                         for _ in 0..n {{ v.push({inner}); }} {rt}::into_array::<_, {size}>(v)? }}"
                    )
                }
            }
            Some((Dim::Var(len), rest)) => {
                let inner = self.decode(field, ty, rest);
                let min = self.min_size_runtime(ty, rest);
                format!(
                    "{{ let n = r.length(\"{field}\", i64::from(f_{len}), {min})?; let mut v = Vec::with_capacity(n); \
                     for _ in 0..n {{ v.push({inner}); }} v }}"
                )
            }
        }
    }

    fn size(&self, expr: &str, ty: &TypeRef, dims: &[Dim], depth: usize) -> String {
        let rt = &self.opts.runtime;
        match dims.split_first() {
            None => match ty {
                TypeRef::Primitive(Primitive::String) => format!("(5 + {expr}.len())"),
                TypeRef::Primitive(p) => p.min_size().to_string(),
                TypeRef::Struct(_) => format!("{rt}::Message::encoded_body_size({expr})"),
            },
            Some((_, rest)) => {
                if Self::is_copy_prim(ty).is_some() && rest.iter().all(|d| matches!(d, Dim::Const { .. })) {
                    let per: usize = rest
                        .iter()
                        .map(|d| match d {
                            Dim::Const { size, .. } => *size,
                            Dim::Var(_) => 1,
                        })
                        .product::<usize>()
                        * match ty {
                            TypeRef::Primitive(p) => p.min_size(),
                            TypeRef::Struct(_) => 0,
                        };
                    format!("({expr}.len() * {per})")
                } else {
                    let var = format!("x{depth}");
                    format!("{expr}.iter().map(|{var}| {}).sum::<usize>()", self.size(&var, ty, rest, depth + 1))
                }
            }
        }
    }

    /// Statements that append the JSON of `expr` (a reference) to `out`.
    fn json_value(&self, out: &mut String, json: &str, expr: &str, ty: &TypeRef, dims: &[Dim], depth: usize) {
        let ind = "        ".to_owned() + &"    ".repeat(depth);
        match dims.split_first() {
            None => {
                let call = match ty {
                    TypeRef::Primitive(Primitive::String) => format!("{json}::string(out, {expr})"),
                    TypeRef::Primitive(Primitive::Boolean) => format!("{json}::boolean(out, *{expr})"),
                    TypeRef::Primitive(Primitive::Float) => format!("{json}::float(out, *{expr})"),
                    TypeRef::Primitive(Primitive::Double) => format!("{json}::double(out, *{expr})"),
                    TypeRef::Primitive(_) => format!("{json}::integer(out, i64::from(*{expr}))"),
                    TypeRef::Struct(_) => format!("{json}::ToJson::write_json({expr}, out)"),
                };
                let _ = writeln!(out, "{ind}{call};");
            }
            Some((_, rest)) => {
                let (i, x) = (format!("i{depth}"), format!("x{depth}"));
                let _ = writeln!(out, "{ind}out.push('[');");
                let _ = writeln!(out, "{ind}for ({i}, {x}) in {expr}.iter().enumerate() {{");
                let _ = writeln!(out, "{ind}    if {i} > 0 {{ out.push(','); }}");
                self.json_value(out, json, &x, ty, rest, depth + 1);
                let _ = writeln!(out, "{ind}}}");
                let _ = writeln!(out, "{ind}out.push(']');");
            }
        }
    }

    fn fill(&self, ty: &TypeRef, dims: &[Dim], is_len: bool) -> String {
        match dims.split_first() {
            None => match ty {
                TypeRef::Primitive(p) if is_len => format!("rng.small_len::<{}>()", prim_rust(*p)),
                TypeRef::Primitive(p) => format!("rng.{}()", prim_method(*p)),
                TypeRef::Struct(n) => format!("{}::fill_random(rng)", self.struct_path(n)),
            },
            Some((Dim::Const { .. }, rest)) => {
                format!("core::array::from_fn(|_| {})", self.fill(ty, rest, false))
            }
            Some((Dim::Var(len), rest)) => format!(
                "(0..usize::try_from(f_{len}).unwrap_or(0)).map(|_| {}).collect::<Vec<_>>()",
                self.fill(ty, rest, false)
            ),
        }
    }

    fn default_expr(&self, ty: &TypeRef, dims: &[Dim]) -> String {
        match dims.split_first() {
            None => match ty {
                TypeRef::Primitive(p) => prim_zero(*p).to_owned(),
                TypeRef::Struct(n) => format!("<{} as Default>::default()", self.struct_path(n)),
            },
            Some((Dim::Const { .. }, rest)) => format!("core::array::from_fn(|_| {})", self.default_expr(ty, rest)),
            Some((Dim::Var(_), _)) => "Vec::new()".to_owned(),
        }
    }

    fn lcm_type_text(&self, ty: &TypeRef, dims: &[Dim]) -> String {
        let mut t = match ty {
            TypeRef::Primitive(p) => p.lcm_name().to_owned(),
            TypeRef::Struct(n) => n.clone(),
        };
        for d in dims {
            match d {
                Dim::Const { token, .. } => {
                    let _ = write!(t, "[{token}]");
                }
                Dim::Var(n) => {
                    let _ = write!(t, "[{n}]");
                }
            }
        }
        t
    }

    fn emit_struct(&self, out: &mut String, s: &Struct) {
        let rt = &self.opts.runtime;
        let name = rust_type_name(&s.name);
        let fp = fingerprint(self.schema, &s.full_name());
        let used_as_len: Vec<&str> = s
            .members
            .iter()
            .flat_map(|m| m.dims.iter())
            .filter_map(|d| match d {
                Dim::Var(n) => Some(n.as_str()),
                Dim::Const { .. } => None,
            })
            .collect();

        write_doc(out, "", &s.doc);
        if !s.doc.is_empty() {
            out.push_str("///\n");
        }
        let _ =
            writeln!(out, "/// LCM type `{}` (fingerprint `{fp:#018x}`), declared at `{}`.", s.full_name(), s.origin);
        out.push_str("#[derive(Debug, Clone, PartialEq)]\n");
        let _ = writeln!(out, "pub struct {name} {{");
        for m in &s.members {
            write_doc(out, "    ", &m.doc);
            if !m.doc.is_empty() {
                out.push_str("    ///\n");
            }
            let _ = writeln!(out, "    /// LCM `{} {}`.", self.lcm_type_text(&m.ty, &m.dims), m.name);
            if used_as_len.contains(&m.name.as_str()) {
                out.push_str("    /// Length of the arrays it sizes; must equal their `len()` when encoding.\n");
            }
            let _ = writeln!(out, "    pub {}: {},", field_ident(&m.name), self.rust_type(&m.ty, &m.dims));
        }
        out.push_str("}\n\n");

        let _ = writeln!(out, "impl {name} {{");
        let _ = writeln!(out, "    /// The LCM type name, `package.name`.");
        let _ = writeln!(out, "    pub const LCM_NAME: &'static str = \"{}\";", s.full_name());
        for c in &s.constants {
            write_doc(out, "    ", &c.doc);
            if c.doc.is_empty() {
                let _ = writeln!(out, "    /// LCM constant `{}`.", c.name);
            }
            let value = crate::parse::check_literal(c.ty, &c.value).unwrap_or_else(|_| c.value.clone());
            let _ = writeln!(out, "    pub const {}: {} = {value};", c.name, prim_rust(c.ty));
        }
        if let Some(feature) = &self.opts.fill_feature {
            let _ = writeln!(out, "    /// A random, consistently sized instance (property tests and interop checks).");
            let _ = writeln!(out, "    #[cfg(feature = \"{feature}\")]");
            let _ = writeln!(out, "    pub fn fill_random(rng: &mut {rt}::FillRng) -> Self {{");
            out.push_str("        rng.enter();\n");
            for m in &s.members {
                let is_len = used_as_len.contains(&m.name.as_str());
                let _ = writeln!(out, "        let f_{} = {};", m.name, self.fill(&m.ty, &m.dims, is_len));
            }
            out.push_str("        rng.leave();\n        Self {");
            for m in &s.members {
                let _ = write!(out, " {}: f_{},", field_ident(&m.name), m.name);
            }
            out.push_str(" }\n    }\n");
        }
        out.push_str("}\n\n");

        let _ = writeln!(out, "impl Default for {name} {{");
        out.push_str("    fn default() -> Self {\n        Self {\n");
        for m in &s.members {
            let _ = writeln!(out, "            {}: {},", field_ident(&m.name), self.default_expr(&m.ty, &m.dims));
        }
        out.push_str("        }\n    }\n}\n\n");

        if let Some(json) = &self.opts.json {
            let schema = crate::json_schema::json_schema(self.schema, &s.full_name());
            let _ = writeln!(out, "impl {json}::ToJson for {name} {{");
            let _ = writeln!(out, "    const JSON_SCHEMA: &'static str = {schema:?};");
            out.push_str("    fn write_json(&self, out: &mut String) {\n");
            for (i, m) in s.members.iter().enumerate() {
                let key = format!("{}{}:", if i == 0 { "{" } else { "," }, crate::json_schema::quote(&m.name));
                let _ = writeln!(out, "        out.push_str({key:?});");
                self.json_value(out, json, &format!("(&self.{})", field_ident(&m.name)), &m.ty, &m.dims, 0);
            }
            if s.members.is_empty() {
                out.push_str("        out.push('{');\n");
            }
            out.push_str("        out.push('}');\n    }\n}\n\n");
        }

        let _ = writeln!(out, "impl {rt}::Message for {name} {{");
        let _ = writeln!(out, "    const FINGERPRINT: u64 = {fp:#018x};");
        let _ = writeln!(out, "    const TYPE_NAME: &'static str = \"{}\";", s.full_name());
        let mins: Vec<String> = s
            .members
            .iter()
            .map(|m| {
                if m.dims.iter().any(|d| matches!(d, Dim::Var(_))) {
                    // May be empty; also keeps recursive types from referring to themselves.
                    return "0".to_owned();
                }
                let mut f = vec![format!("({})", self.elem_min(&m.ty))];
                for d in &m.dims {
                    match d {
                        Dim::Const { size, .. } => f.push(format!("{size}")),
                        Dim::Var(_) => f.push("0".into()),
                    }
                }
                f.join(" * ")
            })
            .collect();
        let _ = writeln!(
            out,
            "    const MIN_BODY_SIZE: usize = 0{};",
            mins.iter().map(|m| format!(" + {m}")).collect::<String>()
        );

        out.push_str("    fn encoded_body_size(&self) -> usize {\n        0");
        for m in &s.members {
            let _ = write!(
                out,
                "\n            + {}",
                self.size(&format!("(&self.{})", field_ident(&m.name)), &m.ty, &m.dims, 0)
            );
        }
        out.push_str("\n    }\n\n");

        let _ =
            writeln!(out, "    fn encode_body(&self, w: &mut {rt}::Writer<'_>) -> Result<(), {rt}::EncodeError> {{");
        for m in &s.members {
            let expr = format!("(&self.{})", field_ident(&m.name));
            self.encode(out, &m.name, &expr, &m.ty, &m.dims, 0);
        }
        out.push_str("        let _ = &w;\n        Ok(())\n    }\n\n");

        let _ = writeln!(out, "    fn decode_body(r: &mut {rt}::Reader<'_>) -> Result<Self, {rt}::DecodeError> {{");
        for m in &s.members {
            let _ = writeln!(out, "        let f_{} = {};", m.name, self.decode(&m.name, &m.ty, &m.dims));
        }
        out.push_str("        let _ = &r;\n        Ok(Self {");
        for m in &s.members {
            let _ = write!(out, " {}: f_{},", field_ident(&m.name), m.name);
        }
        out.push_str(" })\n    }\n}\n\n");
    }
}

fn write_doc(out: &mut String, indent: &str, doc: &str) {
    for line in doc.lines() {
        let _ = writeln!(out, "{indent}/// {}", line.replace("*/", "* /"));
    }
}

/// Emits Rust source for every struct of the schema, grouped in one module per package.
pub fn emit_rust(schema: &Schema, opts: &Options) -> String {
    let g = Gen { schema, opts };
    let mut out = String::from("// @generated by hrc-lcmgen from .lcm files; do not edit.\n\n");
    let mut packages: Vec<&str> = Vec::new();
    for s in &schema.structs {
        if !packages.contains(&s.package.as_str()) {
            packages.push(&s.package);
        }
    }
    for pkg in packages {
        let module = rust_module_name(pkg);
        let _ = writeln!(out, "/// Types of LCM package `{pkg}`.");
        let _ = writeln!(out, "pub mod {module} {{");
        let mut body = String::new();
        let mut all = String::new();
        for s in schema.structs.iter().filter(|s| s.package == pkg) {
            g.emit_struct(&mut body, s);
            let _ = writeln!(
                all,
                "    ({:?}, <{} as {}::Message>::FINGERPRINT),",
                s.full_name(),
                rust_type_name(&s.name),
                opts.runtime
            );
        }
        out.push_str(&body);
        let _ = writeln!(out, "/// Every type of this package: (LCM name, fingerprint).");
        let _ = writeln!(out, "pub const ALL_TYPES: &[(&str, u64)] = &[\n{all}];");
        out.push_str("}\n\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert_eq!(rust_type_name("ur10e_state_t"), "Ur10eState");
        assert_eq!(rust_type_name("sample_t"), "Sample");
        assert_eq!(rust_type_name("t"), "T");
        assert_eq!(rust_type_name("pose"), "Pose");
        assert_eq!(field_ident("type"), "r#type");
        assert_eq!(rust_module_name("a.b"), "a_b");
    }
}
