//! `hrc`: the launcher. It links neither MuJoCo nor LCM, so that it always starts: it
//! finds a directory that holds the two libraries (`hrc_native::runtime`), checks that
//! they load, and runs the engine beside it (`hrc-engine`, the command line itself) with
//! that directory on the loader path, in place of itself (same process id, signals and
//! exit code). A binary that linked the libraries would stop in the dynamic loader
//! before it could say what is missing; this one says it in a paragraph instead.
//!
//! `hrc setup [--dir DIR]` is the launcher's own: it writes the copies of the libraries
//! and LCM tools that this binary carries (the ones the build provisioned) into the
//! user's data directory or DIR; its arguments (`setup_args`) are declared once for both
//! binaries. Everything else is the engine's.

use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use hrc_native::runtime::{self, Found, NATIVE_DIR_ENV};

include!(concat!(env!("OUT_DIR"), "/native_payload.rs"));

/// The engine's file name, beside the launcher.
const ENGINE: &str = "hrc-engine";

mod setup_args;

/// `hrc setup`, as the engine's command line declares it.
#[derive(Debug, clap::Parser)]
#[command(
    name = "hrc setup",
    about = "Install the MuJoCo 3.17.0 and LCM 1.5.3 copies built into this hrc, so that it runs without a build \
             tree (no network needed)"
)]
struct Setup {
    #[command(flatten)]
    args: setup_args::SetupArgs,
}

fn main() -> ExitCode {
    let mut argv = std::env::args_os();
    let arg0 = argv.next().unwrap_or_else(|| "hrc".into());
    let args: Vec<OsString> = argv.collect();
    let exe = match std::env::current_exe() {
        Ok(exe) => exe,
        Err(e) => return fail(&format!("cannot tell where this hrc is ({e})")),
    };
    if args.first().is_some_and(|a| a == "setup") {
        return setup(&exe, &args[1..]);
    }
    let places = runtime::candidates(&exe, std::env::var_os(NATIVE_DIR_ENV).map(PathBuf::from));
    let lcm_lib = Path::new(hrc_native::LCM_PREFIX).join("lib");
    let build_tree = (Path::new(hrc_native::MUJOCO_LIB_DIR), lcm_lib.as_path());
    match runtime::locate(&places, build_tree, runtime::data_install_dir()) {
        Ok(found) => run_engine(&exe, arg0, &args, &found, build_tree),
        Err(not_found) => fail(&not_found.to_string()),
    }
}

fn fail(paragraph: &str) -> ExitCode {
    eprintln!("error: {paragraph}");
    ExitCode::from(1)
}

/// Loads the two libraries once, so that a library that is there but cannot be loaded
/// (GLib missing, a C library too old) is reported here in words.
fn check_loadable(mujoco: &Path, lcm: &Path) -> Result<(), String> {
    for lib in [mujoco, lcm] {
        // SAFETY: both libraries are plain C libraries whose initialisers only set up
        // their own state; the process image is replaced right after.
        if let Err(e) = unsafe { libloading::Library::new(lib) } {
            return Err(format!(
                "{} is there but cannot be loaded: {e}. LCM needs GLib 2 (Debian: libglib2.0-0); MuJoCo \
                 3.17.0 needs glibc 2.27 or newer on x86_64.",
                lib.display()
            ));
        }
    }
    Ok(())
}

fn run_engine(exe: &Path, arg0: OsString, args: &[OsString], found: &Found, build_tree: (&Path, &Path)) -> ExitCode {
    let engine = exe.with_file_name(ENGINE);
    if !engine.is_file() {
        return fail(&format!(
            "{} is missing: hrc runs it once it found the native libraries. Install both with \
             `cargo install --path .` (or build both with `cargo build`).",
            engine.display()
        ));
    }
    let mut cmd = Command::new(&engine);
    cmd.arg0(arg0).args(args);
    let (mujoco, lcm) = match found {
        Found::Installed(dir) => {
            let lib = dir.join("lib");
            let mut path = lib.clone().into_os_string();
            if let Some(old) = std::env::var_os("LD_LIBRARY_PATH").filter(|p| !p.is_empty()) {
                path.push(":");
                path.push(old);
            }
            cmd.env("LD_LIBRARY_PATH", path).env(NATIVE_DIR_ENV, dir);
            (lib.join(runtime::MUJOCO_SO), lib.join(runtime::LCM_SO))
        }
        // The engine's rpath points into the build tree.
        Found::BuildTree => (build_tree.0.join(runtime::MUJOCO_SO), build_tree.1.join(runtime::LCM_SO)),
    };
    if let Err(paragraph) = check_loadable(&mujoco, &lcm) {
        return fail(&paragraph);
    }
    let e = cmd.exec();
    fail(&format!("cannot run {}: {e}", engine.display()))
}

fn setup(exe: &Path, args: &[OsString]) -> ExitCode {
    use clap::Parser;
    // Help and usage errors exit as clap's do in the engine (0 and 2).
    let dir = Setup::parse_from(std::iter::once(OsString::from("hrc setup")).chain(args.iter().cloned())).args.dir;
    let named = dir.is_some();
    let Some(dir) = dir.or_else(runtime::data_install_dir) else {
        return fail(&runtime::InstallError::NoDataDir.to_string());
    };
    if let Err(e) = runtime::install(&dir, NATIVE_FILES) {
        let cause = std::error::Error::source(&e).map(|s| format!(": {s}")).unwrap_or_default();
        return fail(&format!("{e}{cause}"));
    }
    let lib = dir.join("lib");
    if let Err(paragraph) = check_loadable(&lib.join(runtime::MUJOCO_SO), &lib.join(runtime::LCM_SO)) {
        return fail(&paragraph);
    }
    let bytes: usize = NATIVE_FILES.iter().map(|f| f.bytes.len()).sum();
    println!(
        "installed MuJoCo 3.17.0 and LCM 1.5.3 into {} ({} files, {:.1} MB)",
        dir.display(),
        NATIVE_FILES.len(),
        bytes as f64 / 1e6
    );
    let found_there = runtime::candidates(exe, None).iter().any(|p| p.dir.as_deref() == Some(dir.as_path()));
    if named && !found_there {
        println!("hrc looks there only when told: export {NATIVE_DIR_ENV}={}", dir.display());
    }
    ExitCode::SUCCESS
}
