//! Where an installed `hrc` finds MuJoCo and LCM when it runs, and how `hrc setup` puts
//! them there.
//!
//! The `hrc` a user runs is a small launcher that links neither library: it finds a
//! directory that holds them, checks that they load, and then runs the engine
//! (`hrc-engine`, the command line itself) with that directory on the loader path. A
//! binary that linked them directly would fail in the loader, before it could say what
//! is missing; the launcher says it in a paragraph instead ([`NotFound`]).
//!
//! A native directory has the layout of an LCM install prefix, so that the LCM tools are
//! found in it too:
//!
//! ```text
//! lib/libmujoco.so.3.17.0  lib/liblcm.so.1.5.3  lib/liblcm.so.1 -> liblcm.so.1.5.3
//! bin/lcm-gen  bin/lcm-logger  bin/lcm-logplayer
//! share/java/lcm.jar (and lcm-spy's chart libraries)
//! .hrc-native   (the versions it holds; written last)
//! ```
//!
//! Places looked at, in order ([`candidates`]): `HRC_NATIVE_DIR`; `lib/hrc` beside the
//! binary's directory (`<prefix>/bin/hrc` → `<prefix>/lib/hrc`); the user's data directory
//! (`$XDG_DATA_HOME/hrc/…`, by default `~/.local/share/hrc/…`), which `hrc setup` fills;
//! and last the build's own target directory, where the engine finds the libraries
//! through its rpath (`cargo run`, `cargo test`).

use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// The environment variable that names a native directory; the launcher also sets it
/// for the engine, so that the engine's LCM tools come from the same place.
pub const NATIVE_DIR_ENV: &str = "HRC_NATIVE_DIR";

/// MuJoCo's library, by its SONAME.
pub const MUJOCO_SO: &str = "libmujoco.so.3.17.0";

/// LCM's library file (its SONAME, `liblcm.so.1`, is a link to it).
pub const LCM_SO: &str = "liblcm.so.1.5.3";

/// What a complete native directory says in its stamp file.
pub const STAMP: &str = "MuJoCo 3.17.0, LCM 1.5.3\n";

/// The stamp file, written after every other file.
pub const STAMP_FILE: &str = ".hrc-native";

/// The name of the install under the data directory, versioned so that two releases of
/// `hrc` built on different libraries never share one.
pub const INSTALL_NAME: &str = "native-mujoco-3.17.0-lcm-1.5.3";

/// One place the launcher looks, and what it found there.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Place {
    /// What the place is, in words ("HRC_NATIVE_DIR", "beside the binary", …).
    pub what: &'static str,
    /// The directory; `None` when the place is not defined here (a variable not set).
    pub dir: Option<PathBuf>,
}

/// Where the libraries were found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Found {
    /// A native directory (installed, or named by `HRC_NATIVE_DIR`).
    Installed(PathBuf),
    /// The target directory of the build that made this binary: the engine finds the
    /// libraries through its rpath.
    BuildTree,
}

/// The native libraries are nowhere the launcher looks; its `Display` is the paragraph
/// the user reads.
#[derive(Debug, Clone)]
pub struct NotFound {
    /// Each place looked at, with why it did not serve.
    pub looked: Vec<(Place, String)>,
    /// Where `hrc setup` installs by default (`None` without a home directory).
    pub setup_dir: Option<PathBuf>,
}

impl std::fmt::Display for NotFound {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "hrc needs MuJoCo 3.17.0 ({MUJOCO_SO}) and LCM 1.5.3 ({LCM_SO}), and did not find them. It looked:"
        )?;
        for (place, why) in &self.looked {
            match &place.dir {
                Some(d) => writeln!(f, "  - {}: {} ({why})", place.what, d.display())?,
                None => writeln!(f, "  - {}: {why}", place.what)?,
            }
        }
        match &self.setup_dir {
            Some(d) => write!(
                f,
                "Run `hrc setup` to install the copies built into this binary into {} (about 10 MB; no \
                 network needed), or `hrc setup --dir DIR` and set {NATIVE_DIR_ENV}=DIR. LCM also needs \
                 GLib 2 (Debian: libglib2.0-0).",
                d.display()
            ),
            None => write!(
                f,
                "There is no home directory to install into: run `hrc setup --dir DIR` and set \
                 {NATIVE_DIR_ENV}=DIR. LCM also needs GLib 2 (Debian: libglib2.0-0)."
            ),
        }
    }
}

impl std::error::Error for NotFound {}

/// `hrc setup` could not install the libraries.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InstallError {
    /// A file or directory could not be written.
    #[error("cannot write {path}")]
    Write {
        /// What was being written.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// There is no data directory (no home directory) and none was named.
    #[error("there is no home directory to install into; name one with --dir DIR")]
    NoDataDir,
}

/// The user's data directory for `hrc` installs (`$XDG_DATA_HOME/hrc/<INSTALL_NAME>`,
/// by default `~/.local/share/hrc/<INSTALL_NAME>`).
pub fn data_install_dir() -> Option<PathBuf> {
    dirs::data_dir().map(|d| d.join("hrc").join(INSTALL_NAME))
}

/// The places looked at for a binary at `exe`, in order; `native_dir` is the value of
/// `HRC_NATIVE_DIR` if set.
pub fn candidates(exe: &Path, native_dir: Option<PathBuf>) -> Vec<Place> {
    let beside = exe.parent().and_then(Path::parent).map(|prefix| prefix.join("lib").join("hrc"));
    vec![
        Place { what: NATIVE_DIR_ENV, dir: native_dir },
        Place { what: "beside the binary", dir: beside },
        Place { what: "the data directory (hrc setup)", dir: data_install_dir() },
    ]
}

/// Why `dir` is not a complete native directory, or `None` if it is one.
pub fn incomplete(dir: &Path) -> Option<String> {
    if !dir.is_dir() {
        return Some("no such directory".into());
    }
    for file in [MUJOCO_SO, LCM_SO, "liblcm.so.1"] {
        if !dir.join("lib").join(file).is_file() {
            return Some(format!("no lib/{file}"));
        }
    }
    match fs::read_to_string(dir.join(STAMP_FILE)) {
        Ok(s) if s == STAMP => None,
        Ok(s) => Some(format!("it holds {}", s.trim())),
        Err(_) => Some(format!("no {STAMP_FILE} stamp (an install that did not finish?)")),
    }
}

/// The first complete native directory among `places`, else the build tree when the
/// directories the build linked against (`build_tree`: MuJoCo's, LCM's) still hold the
/// libraries.
///
/// A directory named by `HRC_NATIVE_DIR` that is not complete is an error of its own:
/// the user asked for it, so nothing else is tried.
pub fn locate(places: &[Place], build_tree: (&Path, &Path), setup_dir: Option<PathBuf>) -> Result<Found, NotFound> {
    let mut looked = Vec::new();
    for place in places {
        let Some(dir) = &place.dir else {
            looked.push((place.clone(), "not set".into()));
            continue;
        };
        match incomplete(dir) {
            None => return Ok(Found::Installed(dir.clone())),
            Some(why) => {
                looked.push((place.clone(), why));
                if place.what == NATIVE_DIR_ENV {
                    return Err(NotFound { looked, setup_dir });
                }
            }
        }
    }
    let (mujoco_lib, lcm_lib) = build_tree;
    if mujoco_lib.join(MUJOCO_SO).is_file() && lcm_lib.join(LCM_SO).is_file() {
        return Ok(Found::BuildTree);
    }
    let dir = Some(mujoco_lib.to_path_buf());
    looked.push((Place { what: "the build's target directory", dir }, "gone".into()));
    Err(NotFound { looked, setup_dir })
}

/// One file of a native directory: its path inside it, its bytes, and whether it is a
/// program.
#[derive(Debug, Clone, Copy)]
pub struct NativeFile {
    /// Path relative to the native directory (`lib/libmujoco.so.3.17.0`).
    pub path: &'static str,
    /// Contents.
    pub bytes: &'static [u8],
    /// Executable (mode 0755 instead of 0644).
    pub executable: bool,
}

/// Writes `files` into `dir` (made if missing), with `lib/liblcm.so.1` linked to the
/// library and the stamp written last, so that a directory is never taken as complete
/// before it is. Files are written next to their place and renamed into it.
pub fn install(dir: &Path, files: &[NativeFile]) -> Result<(), InstallError> {
    use std::os::unix::fs::PermissionsExt;
    let write_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| InstallError::Write { path, source }
    };
    // A stale stamp must not vouch for what is being replaced.
    match fs::remove_file(dir.join(STAMP_FILE)) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(InstallError::Write { path: dir.join(STAMP_FILE), source: e }),
    }
    for file in files {
        let path = dir.join(file.path);
        let parent = path.parent().unwrap_or(dir);
        fs::create_dir_all(parent).map_err(write_err(parent))?;
        let tmp = path.with_extension(format!("part-{}", std::process::id()));
        fs::write(&tmp, file.bytes).map_err(write_err(&tmp))?;
        let mode = if file.executable { 0o755 } else { 0o644 };
        fs::set_permissions(&tmp, fs::Permissions::from_mode(mode)).map_err(write_err(&tmp))?;
        fs::rename(&tmp, &path).map_err(write_err(&path))?;
    }
    let lib = dir.join("lib");
    fs::create_dir_all(&lib).map_err(write_err(&lib))?;
    let soname = lib.join("liblcm.so.1");
    match fs::remove_file(&soname) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(InstallError::Write { path: soname, source: e }),
    }
    std::os::unix::fs::symlink(LCM_SO, &soname).map_err(write_err(&soname))?;
    fs::write(dir.join(STAMP_FILE), STAMP).map_err(write_err(&dir.join(STAMP_FILE)))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hrc-native-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    const FILES: [NativeFile; 3] = [
        NativeFile { path: "lib/libmujoco.so.3.17.0", bytes: b"m", executable: false },
        NativeFile { path: "lib/liblcm.so.1.5.3", bytes: b"l", executable: false },
        NativeFile { path: "bin/lcm-gen", bytes: b"#!/bin/sh\n", executable: true },
    ];

    #[test]
    fn an_install_is_complete_only_with_its_stamp_and_every_library() {
        let d = tmp("install");
        assert_eq!(incomplete(&d).as_deref(), Some("no such directory"));
        install(&d, &FILES).expect("install");
        assert_eq!(incomplete(&d), None);
        assert_eq!(fs::read_link(d.join("lib/liblcm.so.1")).expect("link"), Path::new(LCM_SO));
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(fs::metadata(d.join("bin/lcm-gen")).expect("gen").permissions().mode() & 0o777, 0o755);
        // Installing again over a complete one works (upgrade in place).
        install(&d, &FILES).expect("again");
        assert_eq!(incomplete(&d), None);
        fs::write(d.join(STAMP_FILE), "MuJoCo 3.1.0, LCM 1.5.0\n").expect("stamp");
        assert_eq!(incomplete(&d).as_deref(), Some("it holds MuJoCo 3.1.0, LCM 1.5.0"));
        fs::remove_file(d.join(STAMP_FILE)).expect("rm");
        assert!(incomplete(&d).expect("no stamp").contains("did not finish"));
        install(&d, &FILES).expect("repair");
        fs::remove_file(d.join("lib").join(MUJOCO_SO)).expect("rm");
        assert_eq!(incomplete(&d), Some(format!("no lib/{MUJOCO_SO}")));
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn the_first_complete_place_wins_and_a_named_directory_is_not_second_guessed() {
        let good = tmp("good");
        install(&good, &FILES).expect("install");
        let missing = tmp("missing");
        let place = |what, dir: &PathBuf| Place { what, dir: Some(dir.clone()) };
        let places = [Place { what: NATIVE_DIR_ENV, dir: None }, place("beside the binary", &good)];
        let none = (missing.as_path(), missing.as_path());
        assert_eq!(locate(&places, none, None).expect("found"), Found::Installed(good.clone()));

        // HRC_NATIVE_DIR set to an empty place: an error, even though a good one follows.
        let places = [place(NATIVE_DIR_ENV, &missing), place("beside the binary", &good)];
        let e = locate(&places, none, None).expect_err("named and missing");
        assert_eq!(e.looked.len(), 1);

        // Nothing anywhere: the paragraph names every place and what to run.
        let places = [Place { what: NATIVE_DIR_ENV, dir: None }, place("the data directory (hrc setup)", &missing)];
        let e = locate(&places, none, Some(missing.clone())).expect_err("nowhere");
        let text = e.to_string();
        assert!(text.starts_with("hrc needs MuJoCo 3.17.0"), "{text}");
        assert!(text.contains("  - HRC_NATIVE_DIR: not set"), "{text}");
        assert!(
            text.contains(&format!("  - the data directory (hrc setup): {} (no such directory)", missing.display()))
        );
        assert!(text.contains("the build's target directory") && text.contains("(gone)"), "{text}");
        assert!(text.contains(&format!(
            "Run `hrc setup` to install the copies built into this binary into {}",
            missing.display()
        )));

        // The build tree serves when its two library directories still hold the libraries.
        let lib = good.join("lib");
        assert_eq!(locate(&places, (lib.as_path(), lib.as_path()), None).expect("tree"), Found::BuildTree);
        let _ = fs::remove_dir_all(&good);
    }
}
