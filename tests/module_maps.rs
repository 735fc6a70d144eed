//! Every crate's module map stays true: the leading `//!` doc of each `crates/*/src/lib.rs`
//! and of `src/main.rs` and `src/launcher.rs` names every module the file declares
//! (`mod x;`, `pub mod x;`, `pub(crate) mod x;`, …) as code: `` `x` ``, `` [`x`] `` or a
//! path `` `x::…` `` — a word that only happens to occur in the prose does not count.
//! Inline modules (`mod tests { … }`) are not part of the map.

use std::path::{Path, PathBuf};

/// The crate roots whose doc is a module map, relative to the workspace root.
fn crate_roots(root: &Path) -> Vec<PathBuf> {
    let crates = root.join("crates");
    let mut roots: Vec<PathBuf> = std::fs::read_dir(&crates)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", crates.display()))
        .map(|entry| entry.expect("a directory entry of crates/").path().join("src").join("lib.rs"))
        .filter(|lib| lib.is_file())
        .collect();
    roots.sort();
    roots.push(root.join("src").join("main.rs"));
    roots.push(root.join("src").join("launcher.rs"));
    roots
}

/// The leading `//!` block (blank lines before it skipped), without the `//!` markers.
fn crate_doc(source: &str) -> String {
    source
        .lines()
        .skip_while(|line| line.trim().is_empty())
        .map_while(|line| line.trim_start().strip_prefix("//!"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The module named by a `mod name;` declaration line, whatever its visibility; `None`
/// for any other line, an inline `mod name { … }` included.
fn declared_module(line: &str) -> Option<&str> {
    let mut rest = line.trim_start();
    if let Some(after) = rest.strip_prefix("pub") {
        rest = after.trim_start();
        if let Some(after) = rest.strip_prefix('(') {
            rest = after.split_once(')')?.1.trim_start();
        }
    }
    let rest = rest.strip_prefix("mod")?;
    if !rest.starts_with(char::is_whitespace) {
        return None;
    }
    let rest = rest.trim_start();
    let end = rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(rest.len());
    let (name, tail) = rest.split_at(end);
    (!name.is_empty() && tail.trim_start().starts_with(';')).then_some(name)
}

/// Whether `text` names the module `word` as code: `` `word` `` or the start of a path
/// `` `word::…` `` (an intra-doc link `` [`word`] `` is the first form).
fn contains_word(text: &str, word: &str) -> bool {
    text.match_indices(word).any(|(at, _)| {
        let before = text[..at].chars().next_back();
        let rest = &text[at + word.len()..];
        before == Some('`') && (rest.starts_with('`') || rest.starts_with("::"))
    })
}

#[test]
fn declaration_parsing() {
    assert_eq!(declared_module("mod chain;"), Some("chain"));
    assert_eq!(declared_module("pub mod auth;"), Some("auth"));
    assert_eq!(declared_module("pub(crate) mod wire ;"), Some("wire"));
    assert_eq!(declared_module("    pub(in crate::x) mod y;"), Some("y"));
    assert_eq!(declared_module("mod tests {"), None);
    assert_eq!(declared_module("pub mod channels {"), None);
    assert_eq!(declared_module("// mod old;"), None);
    assert_eq!(declared_module("model;"), None);
    assert!(contains_word("- [`log`]: event logs", "log"));
    assert!(contains_word("`auth::Guard` drops", "auth"));
    assert!(!contains_word("the logging setup", "log"));
    assert!(!contains_word("hrc_bus::logs", "log"));
    assert!(!contains_word("the state machine decides", "machine"));
    assert!(!contains_word("`machines`", "machine"));
    assert_eq!(crate_doc("\n//! One.\n//!\n//! Two.\n\nmod a;\n//! not the crate doc"), " One.\n\n Two.");
}

#[test]
fn every_crate_doc_names_every_module() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let roots = crate_roots(root);
    assert!(roots.len() > 2, "found only {roots:?}: is CARGO_MANIFEST_DIR the workspace root?");
    let mut failures = Vec::new();
    for path in &roots {
        let source = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        let shown = path.strip_prefix(root).unwrap_or(path).display().to_string();
        let doc = crate_doc(&source);
        if doc.trim().is_empty() {
            failures.push(format!("{shown}: no leading `//!` crate doc"));
            continue;
        }
        let missing: Vec<&str> =
            source.lines().filter_map(declared_module).filter(|name| !contains_word(&doc, name)).collect();
        if !missing.is_empty() {
            failures.push(format!("{shown}: the crate doc does not name {}", missing.join(", ")));
        }
    }
    assert!(
        failures.is_empty(),
        "module maps out of date (add a line per module to the leading `//!` doc):\n  {}",
        failures.join("\n  ")
    );
}
