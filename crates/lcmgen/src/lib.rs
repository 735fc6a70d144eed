//! An LCM type compiler for Rust.
//!
//! `lcm-gen` (the official generator) has no Rust back end, and the existing Rust
//! generators compute wrong fingerprints for nested structs (see ARCHITECTURE.md). This
//! crate parses `.lcm` files ([`parse`]), computes the same fingerprints as `lcm-gen`
//! ([`fingerprint`]), and emits plain Rust structs with `encode`/`decode` ([`emit`]),
//! optionally with their JSON form and its JSON Schema ([`json_schema`]).
//!
//! The generated code relies on a small runtime (`Reader`, `Writer`, `Message`,
//! `DecodeError`, `EncodeError`) whose path is given to [`emit::Options`]; in this
//! workspace it lives in `hrc-msgs`.
//!
//! Pipeline: [`parse::parse_file`] → [`Schema`] (all structs, resolved) →
//! [`fingerprint::fingerprints`] → [`emit::emit_rust`].
//!
//! The parsed form (structs, members, types, constants) is in [`ast`]; [`Schema::new`]
//! checks names, references, dimensions and by-value recursion.

pub mod ast;
pub mod emit;
pub mod fingerprint;
pub mod json_schema;
pub mod parse;

pub use ast::{Constant, Dim, Member, Primitive, Schema, Struct, TypeRef};
pub use parse::ParseError;

use std::path::Path;

/// Everything that can go wrong when compiling a set of `.lcm` files.
#[derive(Debug)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read.
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A file does not parse or violates an LCM rule.
    Parse(ParseError),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Io { path, source } => write!(f, "{path}: {source}"),
            Error::Parse(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<ParseError> for Error {
    fn from(e: ParseError) -> Self {
        Error::Parse(e)
    }
}

/// Parses every file, resolves cross-file struct references and checks the schema.
pub fn compile_files<P: AsRef<Path>>(paths: &[P]) -> Result<Schema, Error> {
    let mut structs = Vec::new();
    for p in paths {
        let path = p.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        structs.extend(parse::parse_file(&path.display().to_string(), &text)?);
    }
    Ok(Schema::new(structs)?)
}
