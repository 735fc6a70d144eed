//! Root build script of the `hrc` binary package.
//!
//! 1. Gives the binaries an `$ORIGIN`-relative rpath to the native libraries that
//!    `crates/native` put in the target directory, so `target/<profile>/hrc` runs
//!    directly, without `cargo run` and without `LD_LIBRARY_PATH`. Libraries from an
//!    override outside the target directory get an absolute rpath.
//! 2. Embeds `lcm-types/*.lcm`, so that `hrc spy` can run the official `lcm-gen` on
//!    exactly the schemas the Rust types were generated from.
//! 3. Writes the list of native files the launcher (`src/launcher.rs`) carries for
//!    `hrc setup`: the two libraries, the LCM tools the engine runs and lcm-spy's jars,
//!    each `include_bytes!` from where the build provisioned it.

use std::path::{Path, PathBuf};

fn rpath_entry(lib: &Path, target_root: &Path) -> String {
    match lib.strip_prefix(target_root) {
        // Binaries live in <target_root>/<profile>/.
        Ok(rel) => format!("$ORIGIN/../{}", rel.display()),
        Err(_) => lib.display().to_string(),
    }
}

/// `native_payload.rs`: `NATIVE_FILES`, the files of a native directory (see
/// `hrc_native::runtime`) with the bytes of this build's copies.
fn write_native_payload(mujoco_lib: &Path, lcm_prefix: &Path) {
    let files: [(&str, PathBuf, bool); 9] = [
        ("lib/libmujoco.so.3.17.0", mujoco_lib.join("libmujoco.so.3.17.0"), false),
        ("lib/liblcm.so.1.5.3", lcm_prefix.join("lib/liblcm.so.1.5.3"), false),
        ("bin/lcm-gen", lcm_prefix.join("bin/lcm-gen"), true),
        ("bin/lcm-logger", lcm_prefix.join("bin/lcm-logger"), true),
        ("bin/lcm-logplayer", lcm_prefix.join("bin/lcm-logplayer"), true),
        ("share/java/lcm.jar", lcm_prefix.join("share/java/lcm.jar"), false),
        ("share/java/jchart2d-3.2.2.jar", lcm_prefix.join("share/java/jchart2d-3.2.2.jar"), false),
        (
            "share/java/xmlgraphics-commons-1.3.1.jar",
            lcm_prefix.join("share/java/xmlgraphics-commons-1.3.1.jar"),
            false,
        ),
        ("share/java/jide-oss-2.9.7.jar", lcm_prefix.join("share/java/jide-oss-2.9.7.jar"), false),
    ];
    let mut src = String::from(
        "/// The native directory's files, as this build provisioned them.\n\
         pub const NATIVE_FILES: &[hrc_native::runtime::NativeFile] = &[\n",
    );
    for (path, file, executable) in &files {
        println!("cargo::rerun-if-changed={}", file.display());
        src.push_str(&format!(
            "    hrc_native::runtime::NativeFile {{ path: {path:?}, bytes: include_bytes!({:?}), executable: {executable} }},\n",
            file.display().to_string()
        ));
    }
    src.push_str("];\n");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo"));
    std::fs::write(out.join("native_payload.rs"), src).expect("write native_payload.rs");
}

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-changed=lcm-types");
    let var = |k: &str| std::env::var_os(k).map(PathBuf::from);
    if let (Some(mujoco), Some(lcm), Some(root)) =
        (var("DEP_HRCNATIVE_MUJOCO_LIB"), var("DEP_HRCNATIVE_LCM_PREFIX"), var("DEP_HRCNATIVE_TARGET_ROOT"))
    {
        let rpath = [rpath_entry(&mujoco, &root), rpath_entry(&lcm.join("lib"), &root)].join(":");
        println!("cargo::rustc-link-arg-bins=-Wl,-rpath,{rpath}");
        write_native_payload(&mujoco, &lcm);
    }

    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let dir = manifest.join("lcm-types");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("lcm-types/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    let mut src = String::from(
        "/// The project's `.lcm` schemas: (file name, contents).\npub const LCM_SCHEMAS: &[(&str, &str)] = &[\n",
    );
    for f in &files {
        println!("cargo::rerun-if-changed={}", f.display());
        let name = f.file_name().and_then(|n| n.to_str()).expect("UTF-8 file name");
        src.push_str(&format!("    ({name:?}, include_str!({:?})),\n", f.display().to_string()));
    }
    src.push_str("];\n");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo"));
    std::fs::write(out.join("lcm_schemas.rs"), src).expect("write lcm_schemas.rs");
}
