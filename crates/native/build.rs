//! Puts the native libraries this workspace links against into the target directory.
//!
//! MuJoCo 3.17.0 and LCM 1.5.3 come from their official PyPI wheels, fetched with
//! `python3 -m pip download` (the registry's ordinary client; no URL appears here),
//! checked against a pinned sha256 and unpacked under `<target>/native/`. The build
//! script then emits that directory as a native search path, which cargo also puts on
//! the loader path of `cargo run`, `cargo test` and `cargo bench`. Binaries run
//! directly find the libraries through an `$ORIGIN`-relative rpath set by the root
//! `build.rs`, which reads the directories from the `DEP_HRCNATIVE_*` metadata.
//!
//! Overrides (for offline builds or an existing install):
//! - `MUJOCO_DYNAMIC_LINK_DIR`: a directory holding `libmujoco.so.3.17.0` (mujoco-rs reads it too);
//! - `HRC_LCM_PREFIX`: an LCM 1.5.3 install prefix (`lib/liblcm.so.1.5.3`, `bin/lcm-gen`, `share/java/lcm.jar`);
//! - `HRC_WHEEL_DIR`: a directory that already holds the two wheel files (no network needed);
//! - `HRC_PYTHON`: the Python interpreter used to run pip and unpack (default `python3`).

use std::env;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, exit};

struct Wheel {
    /// What the user reads in messages.
    label: &'static str,
    /// The pip requirement, version pinned.
    requirement: &'static str,
    /// The wheel's file name for CPython 3.11 on manylinux x86_64 (the one pip picks
    /// for the platform flags below, whatever the local interpreter's version is).
    file: &'static str,
    sha256: &'static str,
    /// Directory name under `<target>/native/`.
    dir: &'static str,
}

const MUJOCO: Wheel = Wheel {
    label: "MuJoCo 3.17.0",
    requirement: "mujoco==3.17.0",
    file: "mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl",
    sha256: "d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874",
    dir: "mujoco-3.17.0",
};

const LCM: Wheel = Wheel {
    label: "LCM 1.5.3",
    requirement: "lcm==1.5.3",
    file: "lcm-1.5.3-cp311-cp311-manylinux_2_28_x86_64.whl",
    sha256: "1d4eb1e1a3fe20242a7149d6d56192f652d25701feae18d9774b4f69f10ef445",
    dir: "lcm-1.5.3",
};

const MUJOCO_SO: &str = "libmujoco.so.3.17.0";
const LCM_SO: &str = "liblcm.so.1.5.3";

/// Unpacks selected members of a wheel after checking its sha256. Arguments:
/// wheel, expected sha256, destination, then member prefixes to extract.
/// Executable bits recorded in the archive are restored.
const UNPACK_PY: &str = r#"
import hashlib, os, sys, zipfile
whl, want, dest, prefixes = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
h = hashlib.sha256()
with open(whl, "rb") as f:
    for block in iter(lambda: f.read(1 << 20), b""):
        h.update(block)
got = h.hexdigest()
if got != want:
    sys.stderr.write("sha256 mismatch for %s: expected %s, got %s\n" % (whl, want, got))
    sys.exit(3)
with zipfile.ZipFile(whl) as z:
    for info in z.infolist():
        if info.is_dir() or not any(info.filename.startswith(p) for p in prefixes):
            continue
        path = z.extract(info, dest)
        mode = (info.external_attr >> 16) & 0o777
        if mode:
            os.chmod(path, mode)
"#;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    for var in ["MUJOCO_DYNAMIC_LINK_DIR", "HRC_LCM_PREFIX", "HRC_WHEEL_DIR", "HRC_PYTHON"] {
        println!("cargo::rerun-if-env-changed={var}");
    }
    let out_dir = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    // OUT_DIR = <target>[/<triple>]/<profile>/build/<pkg>-<hash>/out
    let target_root = out_dir
        .ancestors()
        .nth(4)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| fail("cannot locate the target directory from OUT_DIR", &out_dir.display().to_string()));
    let native = target_root.join("native");

    let mujoco_lib = match env::var_os("MUJOCO_DYNAMIC_LINK_DIR") {
        Some(dir) => {
            let dir = PathBuf::from(dir);
            require_file(&dir.join(MUJOCO_SO), MUJOCO.label, "MUJOCO_DYNAMIC_LINK_DIR");
            dir
        }
        None => {
            let root = provision(&native, &MUJOCO, &["mujoco/libmujoco.so"]);
            let lib = root.join("lib");
            if !lib.join(MUJOCO_SO).exists() {
                fs::create_dir_all(&lib).unwrap_or_else(|e| fail("cannot create", &format!("{}: {e}", lib.display())));
                fs::rename(root.join("mujoco").join(MUJOCO_SO), lib.join(MUJOCO_SO))
                    .unwrap_or_else(|e| fail("cannot move libmujoco into place", &e.to_string()));
            }
            symlink_fresh(MUJOCO_SO, &lib.join("libmujoco.so"));
            lib
        }
    };

    let lcm_prefix = match env::var_os("HRC_LCM_PREFIX") {
        Some(prefix) => {
            let prefix = PathBuf::from(prefix);
            require_file(&prefix.join("lib").join(LCM_SO), LCM.label, "HRC_LCM_PREFIX");
            prefix
        }
        None => provision(&native, &LCM, &["bin/", "lib/", "share/java/", "lcm/", "include/"]),
    };
    let lcm_lib = lcm_prefix.join("lib");

    // Cargo puts search paths under the profile's output directory on the loader path
    // of `cargo run`, `cargo test` and `cargo bench` (not paths elsewhere), so the
    // libraries are linked into OUT_DIR under both their link and their SONAME names.
    for (dir, names) in [(&mujoco_lib, &["libmujoco.so", MUJOCO_SO][..]), (&lcm_lib, &["liblcm.so", "liblcm.so.1"][..])]
    {
        for name in names {
            let target = dir.join(if name.starts_with("libmujoco") { MUJOCO_SO } else { LCM_SO });
            let link = out_dir.join(name);
            let _ = fs::remove_file(&link);
            std::os::unix::fs::symlink(&target, &link)
                .unwrap_or_else(|e| fail("cannot link", &format!("{}: {e}", link.display())));
        }
    }
    println!("cargo::rustc-link-search=native={}", out_dir.display());
    // Read by dependents' build scripts as DEP_HRCNATIVE_*.
    println!("cargo::metadata=MUJOCO_LIB={}", mujoco_lib.display());
    println!("cargo::metadata=LCM_PREFIX={}", lcm_prefix.display());
    println!("cargo::metadata=TARGET_ROOT={}", target_root.display());
    // Compiled into the crate so tools (lcm-gen, lcm-spy, the Python peer) are found.
    println!("cargo::rustc-env=HRC_NATIVE_MUJOCO_LIB={}", mujoco_lib.display());
    println!("cargo::rustc-env=HRC_NATIVE_LCM_PREFIX={}", lcm_prefix.display());
    println!("cargo::rustc-env=HRC_NATIVE_TARGET_ROOT={}", target_root.display());
}

/// Returns `<native>/<wheel.dir>`, fetching and unpacking the wheel first when needed.
fn provision(native: &Path, wheel: &Wheel, members: &[&str]) -> PathBuf {
    let root = native.join(wheel.dir);
    let stamp = root.join(".sha256");
    if fs::read_to_string(&stamp).is_ok_and(|s| s.trim() == wheel.sha256) {
        return root;
    }
    fs::create_dir_all(native).unwrap_or_else(|e| fail("cannot create", &format!("{}: {e}", native.display())));
    let wheel_path = locate_wheel(native, wheel);

    // Unpack into a private directory and rename it into place, so that two build
    // scripts running at once never see a half-written tree.
    let tmp = native.join(format!(".{}-{}", wheel.dir, std::process::id()));
    let _ = fs::remove_dir_all(&tmp);
    let mut cmd = Command::new(python());
    cmd.arg("-c").arg(UNPACK_PY).arg(&wheel_path).arg(wheel.sha256).arg(&tmp).args(members);
    run(cmd, wheel, "unpacking");
    fs::write(tmp.join(".sha256"), wheel.sha256).unwrap_or_else(|e| fail("cannot write stamp", &e.to_string()));
    let _ = fs::remove_dir_all(&root);
    if fs::rename(&tmp, &root).is_err() {
        // Another build script won the race; its tree carries the same stamp.
        let _ = fs::remove_dir_all(&tmp);
    }
    root
}

/// Finds the wheel in `HRC_WHEEL_DIR` or the download cache, or downloads it with pip.
fn locate_wheel(native: &Path, wheel: &Wheel) -> PathBuf {
    if let Some(dir) = env::var_os("HRC_WHEEL_DIR") {
        let path = PathBuf::from(dir).join(wheel.file);
        require_file(&path, wheel.label, "HRC_WHEEL_DIR");
        return path;
    }
    let cache = native.join("wheels");
    let path = cache.join(wheel.file);
    if path.exists() {
        return path;
    }
    let mut cmd = Command::new(python());
    cmd.args(["-m", "pip", "download", "--no-deps", "--only-binary=:all:", "--disable-pip-version-check"])
        .args(["--platform", "manylinux_2_28_x86_64", "--python-version", "3.11", "--implementation", "cp"])
        .args(["--abi", "cp311", "--dest"])
        .arg(&cache)
        .arg(wheel.requirement);
    run(cmd, wheel, "downloading");
    if !path.exists() {
        fail_paragraph(wheel, &format!("pip finished but {} is not in {}", wheel.file, cache.display()));
    }
    path
}

fn python() -> String {
    env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".to_owned())
}

fn run(mut cmd: Command, wheel: &Wheel, what: &str) {
    match cmd.output() {
        Ok(out) if out.status.success() => {}
        Ok(out) => fail_paragraph(
            wheel,
            &format!("{what} failed ({}):\n{}", out.status, String::from_utf8_lossy(&out.stderr).trim_end()),
        ),
        Err(e) => fail_paragraph(wheel, &format!("{what}: cannot start `{}`: {e}", python())),
    }
}

fn require_file(path: &Path, label: &str, var: &str) {
    if !path.is_file() {
        eprintln!(
            "\nerror: {var} is set, but {} does not exist.\n\
             This workspace needs exactly {label}. Point {var} at an install of that version, \
             or unset it to let the build fetch the official PyPI wheel into the target directory.\n",
            path.display()
        );
        exit(1);
    }
}

fn fail_paragraph(wheel: &Wheel, detail: &str) -> ! {
    eprintln!(
        "\nerror: could not provision {label}.\n\
         The build fetches the official PyPI wheel `{req}` with `python3 -m pip download` and checks \
         its sha256 ({sha}). Make `python3 -m pip` work and reach the package index (pip's own \
         settings such as PIP_INDEX_URL are honoured), or download `{file}` yourself and set \
         HRC_WHEEL_DIR to its directory, or point {var} at an existing {label} install. \
         HRC_PYTHON selects another interpreter.\n\ndetail: {detail}\n",
        label = wheel.label,
        req = wheel.requirement,
        sha = wheel.sha256,
        file = wheel.file,
        var = if wheel.dir.starts_with("mujoco") {
            "MUJOCO_DYNAMIC_LINK_DIR (its lib directory)"
        } else {
            "HRC_LCM_PREFIX"
        },
    );
    exit(1);
}

fn symlink_fresh(target: &str, link: &Path) {
    let _ = fs::remove_file(link);
    if let Err(e) = std::os::unix::fs::symlink(target, link)
        && !link.exists()
    {
        fail("cannot create symlink", &format!("{}: {e}", link.display()));
    }
}

fn fail(what: &str, detail: &str) -> ! {
    eprintln!("\nerror: hrc-native: {what}: {detail}\n");
    exit(1);
}
