//! Generates the message types from `lcm-types/*.lcm` (and the conformance schemas in
//! `lcm-types/conformance/`) with this project's own LCM compiler.

use std::path::{Path, PathBuf};

fn lcm_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    files
}

fn generate(dir: &Path, root: &str, out: &Path) {
    println!("cargo::rerun-if-changed={}", dir.display());
    let files = lcm_files(dir);
    for f in &files {
        println!("cargo::rerun-if-changed={}", f.display());
    }
    let schema = match hrc_lcmgen::compile_files(&files) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let opts = hrc_lcmgen::emit::Options {
        runtime: "crate::codec".into(),
        root: root.into(),
        fill_feature: Some("fill".into()),
        json: Some("crate::json".into()),
    };
    std::fs::write(out, hrc_lcmgen::emit::emit_rust(&schema, &opts))
        .unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
}

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let types = manifest.join("../../lcm-types");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo"));
    generate(&types, "crate::generated", &out.join("hrc_types.rs"));
    generate(&types.join("conformance"), "crate::conformance", &out.join("conformance_types.rs"));
}
