//! Parser for the `.lcm` language (package, struct, const, members, comments).
//!
//! Enums (deprecated in LCM) are rejected with a clear message.

use crate::ast::{Constant, Dim, Member, Primitive, Struct, TypeRef};

/// A syntax or semantic error, with the place it was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseError {
    /// `file:line` (line omitted for schema-wide errors).
    pub location: String,
    /// What is wrong.
    pub message: String,
}

impl ParseError {
    pub(crate) fn semantic(origin: &str, message: String) -> Self {
        ParseError { location: origin.to_owned(), message }
    }
}

impl std::fmt::Display for ParseError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.location, self.message)
    }
}

impl std::error::Error for ParseError {}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Number(String),
    Punct(char),
}

#[derive(Debug, Clone)]
struct Token {
    tok: Tok,
    line: usize,
    /// Comment text that immediately precedes this token.
    doc: String,
}

fn lex(file: &str, text: &str) -> Result<Vec<Token>, ParseError> {
    let bytes = text.as_bytes();
    let mut i = 0;
    let mut line = 1;
    let mut doc = String::new();
    let mut out = Vec::new();
    let err = |line: usize, m: String| ParseError { location: format!("{file}:{line}"), message: m };
    while i < bytes.len() {
        let c = bytes[i];
        if c == b'\n' {
            line += 1;
            i += 1;
        } else if c.is_ascii_whitespace() {
            i += 1;
        } else if text[i..].starts_with("//") {
            let end = text[i..].find('\n').map_or(bytes.len(), |e| i + e);
            push_doc(&mut doc, text[i + 2..end].trim_start_matches('/'));
            i = end;
        } else if text[i..].starts_with("/*") {
            let Some(e) = text[i + 2..].find("*/") else {
                return Err(err(line, "unterminated /* comment".into()));
            };
            let body = &text[i + 2..i + 2 + e];
            for l in body.lines() {
                push_doc(&mut doc, l.trim().trim_start_matches('*'));
            }
            line += body.matches('\n').count();
            i += e + 4;
        } else if c.is_ascii_alphabetic() || c == b'_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_' || bytes[i] == b'.') {
                i += 1;
            }
            out.push(Token { tok: Tok::Ident(text[start..i].to_owned()), line, doc: std::mem::take(&mut doc) });
        } else if c.is_ascii_digit() || ((c == b'-' || c == b'+' || c == b'.') && i + 1 < bytes.len()) {
            let start = i;
            i += 1;
            while i < bytes.len() {
                let b = bytes[i];
                let exp_sign = (b == b'-' || b == b'+')
                    && matches!(bytes[i - 1], b'e' | b'E')
                    && !text[start..i].starts_with("0x");
                if b.is_ascii_alphanumeric() || b == b'.' || exp_sign {
                    i += 1;
                } else {
                    break;
                }
            }
            let s = &text[start..i];
            if !s.bytes().any(|b| b.is_ascii_digit()) {
                return Err(err(line, format!("unexpected character {:?}", c as char)));
            }
            out.push(Token { tok: Tok::Number(s.to_owned()), line, doc: std::mem::take(&mut doc) });
        } else if b"{}[];,=".contains(&c) {
            out.push(Token { tok: Tok::Punct(c as char), line, doc: std::mem::take(&mut doc) });
            i += 1;
        } else {
            let ch = text[i..].chars().next().unwrap_or('?');
            return Err(err(line, format!("unexpected character {ch:?}")));
        }
    }
    Ok(out)
}

fn push_doc(doc: &mut String, line: &str) {
    let line = line.strip_prefix(' ').unwrap_or(line).trim_end();
    if !doc.is_empty() {
        doc.push('\n');
    }
    doc.push_str(line);
}

struct Parser<'a> {
    file: &'a str,
    toks: Vec<Token>,
    pos: usize,
}

impl Parser<'_> {
    fn err(&self, message: impl Into<String>) -> ParseError {
        let line = self.toks.get(self.pos).or(self.toks.last()).map_or(1, |t| t.line);
        ParseError { location: format!("{}:{line}", self.file), message: message.into() }
    }

    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|t| &t.tok)
    }

    fn next(&mut self) -> Result<Token, ParseError> {
        let t = self.toks.get(self.pos).cloned().ok_or_else(|| self.err("unexpected end of file"))?;
        self.pos += 1;
        Ok(t)
    }

    fn ident(&mut self, what: &str) -> Result<Token, ParseError> {
        let t = self.next()?;
        match &t.tok {
            Tok::Ident(_) => Ok(t),
            other => {
                self.pos -= 1;
                Err(self.err(format!("expected {what}, found {}", show(other))))
            }
        }
    }

    fn punct(&mut self, c: char) -> Result<(), ParseError> {
        let t = self.next()?;
        if t.tok == Tok::Punct(c) {
            Ok(())
        } else {
            self.pos -= 1;
            Err(self.err(format!("expected '{c}', found {}", show(&t.tok))))
        }
    }

    fn eat(&mut self, c: char) -> bool {
        if self.peek() == Some(&Tok::Punct(c)) {
            self.pos += 1;
            true
        } else {
            false
        }
    }
}

fn show(t: &Tok) -> String {
    match t {
        Tok::Ident(s) => format!("'{s}'"),
        Tok::Number(s) => format!("number {s}"),
        Tok::Punct(c) => format!("'{c}'"),
    }
}

fn ident_text(t: &Token) -> &str {
    match &t.tok {
        Tok::Ident(s) => s,
        _ => "",
    }
}

fn is_plain_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Parses one `.lcm` file into its structs. `file` is used in error locations.
///
/// Struct references without a package resolve to the file's package, as in `lcm-gen`.
pub fn parse_file(file: &str, text: &str) -> Result<Vec<Struct>, ParseError> {
    let mut p = Parser { file, toks: lex(file, text)?, pos: 0 };
    let mut package = String::new();
    let mut structs = Vec::new();
    while p.peek().is_some() {
        let kw = p.ident("'package' or 'struct'")?;
        match ident_text(&kw) {
            "package" => {
                let name = p.ident("package name")?;
                package = ident_text(&name).to_owned();
                if !package.split('.').all(is_plain_identifier) {
                    return Err(p.err(format!("invalid package name '{package}'")));
                }
                p.punct(';')?;
            }
            "struct" => structs.push(parse_struct(&mut p, &package, kw.doc)?),
            "enum" => return Err(p.err("LCM enums are not supported; use an integer member with constants")),
            other => return Err(p.err(format!("expected 'package' or 'struct', found '{other}'"))),
        }
    }
    Ok(structs)
}

fn parse_struct(p: &mut Parser<'_>, package: &str, doc: String) -> Result<Struct, ParseError> {
    let name_tok = p.ident("struct name")?;
    let name = ident_text(&name_tok).to_owned();
    if !is_plain_identifier(&name) {
        return Err(p.err(format!("invalid struct name '{name}'")));
    }
    let origin = format!("{}:{}", p.file, name_tok.line);
    p.punct('{')?;
    let mut s = Struct { package: package.to_owned(), name, members: Vec::new(), constants: Vec::new(), doc, origin };
    loop {
        if p.eat('}') {
            break;
        }
        let first = p.ident("member type, 'const' or '}'")?;
        if ident_text(&first) == "const" {
            parse_const(p, &mut s, first.doc)?;
            continue;
        }
        let ty_name = ident_text(&first).to_owned();
        let ty = match Primitive::from_name(&ty_name) {
            Some(prim) => TypeRef::Primitive(prim),
            None => {
                if !ty_name.split('.').all(is_plain_identifier) {
                    return Err(p.err(format!("invalid type name '{ty_name}'")));
                }
                if ty_name.contains('.') || package.is_empty() {
                    TypeRef::Struct(ty_name)
                } else {
                    TypeRef::Struct(format!("{package}.{ty_name}"))
                }
            }
        };
        let mut doc = first.doc;
        loop {
            let mname_tok = p.ident("member name")?;
            let mname = ident_text(&mname_tok).to_owned();
            if !is_plain_identifier(&mname) {
                return Err(p.err(format!("invalid member name '{mname}'")));
            }
            if s.members.iter().any(|m| m.name == mname) || s.constants.iter().any(|c| c.name == mname) {
                return Err(p.err(format!("'{mname}' declared twice in {}", s.name)));
            }
            let mut dims = Vec::new();
            while p.eat('[') {
                let t = p.next()?;
                let dim = match &t.tok {
                    Tok::Number(n) => {
                        let size: usize = n.parse().map_err(|_| p.err(format!("invalid array size {n}")))?;
                        Dim::Const { size, token: n.clone() }
                    }
                    Tok::Ident(n) => Dim::Var(n.clone()),
                    other => return Err(p.err(format!("expected array size, found {}", show(other)))),
                };
                dims.push(dim);
                p.punct(']')?;
            }
            s.members.push(Member { name: mname, ty: ty.clone(), dims, doc: std::mem::take(&mut doc) });
            if p.eat(',') {
                continue;
            }
            p.punct(';')?;
            break;
        }
    }
    Ok(s)
}

fn parse_const(p: &mut Parser<'_>, s: &mut Struct, doc: String) -> Result<(), ParseError> {
    let ty_tok = p.ident("constant type")?;
    let ty = Primitive::from_name(ident_text(&ty_tok))
        .filter(|t| !matches!(t, Primitive::String | Primitive::Boolean | Primitive::Byte))
        .ok_or_else(|| p.err(format!("invalid constant type '{}'", ident_text(&ty_tok))))?;
    let mut doc = doc;
    loop {
        let name = ident_text(&p.ident("constant name")?).to_owned();
        if s.members.iter().any(|m| m.name == name) || s.constants.iter().any(|c| c.name == name) {
            return Err(p.err(format!("'{name}' declared twice in {}", s.name)));
        }
        p.punct('=')?;
        let v = p.next()?;
        let Tok::Number(value) = v.tok else {
            return Err(p.err("expected a numeric constant value"));
        };
        check_literal(ty, &value).map_err(|m| p.err(format!("constant {name}: {m}")))?;
        s.constants.push(Constant { name, ty, value, doc: std::mem::take(&mut doc) });
        if p.eat(',') {
            continue;
        }
        p.punct(';')?;
        return Ok(());
    }
}

/// Checks that a literal fits its type; returns the literal normalised for Rust.
pub(crate) fn check_literal(ty: Primitive, value: &str) -> Result<String, String> {
    match ty {
        Primitive::Float | Primitive::Double => {
            let v: f64 = value.parse().map_err(|_| format!("'{value}' is not a number"))?;
            if !v.is_finite() {
                return Err(format!("'{value}' is not finite"));
            }
            Ok(format!("{v:?}"))
        }
        _ => {
            let (neg, digits) = match value.strip_prefix('-') {
                Some(d) => (true, d),
                None => (false, value.strip_prefix('+').unwrap_or(value)),
            };
            let magnitude = match digits.strip_prefix("0x").or_else(|| digits.strip_prefix("0X")) {
                Some(hex) => i128::from_str_radix(hex, 16),
                None => digits.parse::<i128>(),
            }
            .map_err(|_| format!("'{value}' is not an integer"))?;
            let v = if neg { -magnitude } else { magnitude };
            let (lo, hi) = match ty {
                Primitive::Int8 => (i8::MIN as i128, i8::MAX as i128),
                Primitive::Int16 => (i16::MIN as i128, i16::MAX as i128),
                Primitive::Int32 => (i32::MIN as i128, i32::MAX as i128),
                _ => (i64::MIN as i128, i64::MAX as i128),
            };
            if v < lo || v > hi {
                return Err(format!("{value} does not fit {}", ty.lcm_name()));
            }
            Ok(v.to_string())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_members_dims_consts_and_docs() {
        let src = "package feas;\n// The sample.\nstruct sample_t {\n  const int32_t A = 1, B = -0x10;\n  const double G = 9.81;\n  int64_t utime; // not a doc of utime\n  /* the data */\n  double m[2][n];\n  int32_t a, b;\n  inner_t x; other.thing_t y;\n}\n";
        // `n` is not declared before `m`: a schema error, found when the schema is checked.
        let parsed = parse_file("t.lcm", src).unwrap_or_else(|e| panic!("{e}"));
        let err = crate::Schema::new(parsed).unwrap_err();
        assert!(err.message.contains("declared before"), "{err}");
        let src = src.replace("double m[2][n];", "int16_t n; double m[2][n];");
        let s = parse_file("t.lcm", &src).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.len(), 1);
        let s = &s[0];
        assert_eq!(s.full_name(), "feas.sample_t");
        assert_eq!(s.doc, "The sample.");
        assert_eq!(s.constants.len(), 3);
        assert_eq!(s.constants[1].value, "-0x10");
        let names: Vec<_> = s.members.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["utime", "n", "m", "a", "b", "x", "y"]);
        assert_eq!(s.members[2].dims, vec![Dim::Const { size: 2, token: "2".into() }, Dim::Var("n".into())]);
        assert_eq!(s.members[5].ty, TypeRef::Struct("feas.inner_t".into()));
        assert_eq!(s.members[6].ty, TypeRef::Struct("other.thing_t".into()));
    }

    #[test]
    fn rejects_bad_input_with_location() {
        for (src, want) in [
            ("struct a { int32_t x }", "expected ';'"),
            ("struct a { const int8_t X = 300; }", "does not fit"),
            ("struct a { const string X = 1; }", "invalid constant type"),
            ("struct a { int32_t x; int32_t x; }", "declared twice"),
            ("enum e { A=1; }", "enums are not supported"),
            ("struct a { double v[-1]; }", "invalid array size"),
            ("struct a { double v[3]; /* open", "unterminated"),
            ("struct a { double v; } $", "unexpected character"),
        ] {
            let e = parse_file("f.lcm", src).expect_err(src);
            assert!(e.to_string().contains(want), "{src}: {e}");
            assert!(e.location.starts_with("f.lcm:"), "{e}");
        }
    }
}
