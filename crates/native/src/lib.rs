//! Where the native MuJoCo and LCM installations of this build live.
//!
//! The build script (see its header) fetches both from their official PyPI wheels into
//! `<target>/native/`, unless overridden. This crate only reports the locations (and
//! writes a native directory for `hrc setup`); it is a dependency of every crate that
//! links against one of the libraries, so that the build script runs first and its
//! search paths reach every final link.
//!
//! - [`runtime`]: where an installed `hrc` finds the two libraries when it runs (the
//!   places looked at, [`runtime::candidates`]; what makes a native directory complete;
//!   [`runtime::NotFound`], the paragraph it prints), and how `hrc setup` puts them there
//!   ([`runtime::install`]).

pub mod runtime;

use std::path::{Path, PathBuf};

/// The LCM release the build provisions and links (liblcm has no version call of its
/// own; the build script installs exactly this one).
pub const LCM_VERSION: &str = "1.5.3";

/// Directory that holds `libmujoco.so.3.17.0`, as seen when this crate was built.
pub const MUJOCO_LIB_DIR: &str = env!("HRC_NATIVE_MUJOCO_LIB");

/// LCM 1.5.3 prefix (`bin/`, `lib/`, `share/java/`, and the Python package `lcm/`).
pub const LCM_PREFIX: &str = env!("HRC_NATIVE_LCM_PREFIX");

/// The target directory's root that holds `native/`, as seen at build time.
pub const TARGET_ROOT: &str = env!("HRC_NATIVE_TARGET_ROOT");

/// The LCM tools and files this project uses from the LCM install.
#[derive(Debug, Clone)]
pub struct LcmInstall {
    /// Install prefix.
    pub prefix: PathBuf,
}

impl LcmInstall {
    /// The LCM install this build was made against.
    ///
    /// The native directory in `HRC_NATIVE_DIR` comes first (the launcher sets it for the
    /// engine; see [`runtime`]). When the executable was moved away from the build tree,
    /// the `native/` directory next to its parent directory is tried next (the layout of
    /// `<target>/<profile>/hrc`), then the build's own.
    pub fn locate() -> Result<Self, NativeError> {
        let mut candidates = Vec::new();
        if let Some(dir) = std::env::var_os(runtime::NATIVE_DIR_ENV) {
            candidates.push(PathBuf::from(dir));
        }
        if let Ok(exe) = std::env::current_exe() {
            for up in exe.ancestors().skip(1).take(3) {
                candidates.push(up.join("native").join("lcm-1.5.3"));
            }
        }
        candidates.push(PathBuf::from(LCM_PREFIX));
        for prefix in &candidates {
            if prefix.join("bin").join("lcm-gen").is_file() {
                return Ok(Self { prefix: prefix.clone() });
            }
        }
        Err(NativeError::LcmNotFound { tried: candidates })
    }

    /// `lcm-gen` of LCM 1.5.3.
    pub fn lcm_gen(&self) -> PathBuf {
        self.prefix.join("bin").join("lcm-gen")
    }

    /// `lcm-logger`.
    pub fn lcm_logger(&self) -> PathBuf {
        self.prefix.join("bin").join("lcm-logger")
    }

    /// `lcm-logplayer`.
    pub fn lcm_logplayer(&self) -> PathBuf {
        self.prefix.join("bin").join("lcm-logplayer")
    }

    /// Directory of `lcm.jar` and lcm-spy's chart libraries.
    pub fn java_dir(&self) -> PathBuf {
        self.prefix.join("share").join("java")
    }

    /// The class path lcm-spy needs (without the project's types).
    pub fn spy_classpath(&self) -> Vec<PathBuf> {
        let java = self.java_dir();
        ["lcm.jar", "jchart2d-3.2.2.jar", "xmlgraphics-commons-1.3.1.jar", "jide-oss-2.9.7.jar"]
            .iter()
            .map(|j| java.join(j))
            .collect()
    }

    /// Directory to put on `PYTHONPATH` to import the official `lcm` Python module
    /// (CPython 3.11 build).
    pub fn python_path(&self) -> &Path {
        &self.prefix
    }
}

/// A native installation could not be found at run time.
#[derive(Debug)]
#[non_exhaustive]
pub enum NativeError {
    /// No LCM 1.5.3 install at any of these prefixes.
    LcmNotFound {
        /// Prefixes looked at, in order.
        tried: Vec<PathBuf>,
    },
}

impl std::fmt::Display for NativeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NativeError::LcmNotFound { tried } => {
                write!(f, "LCM 1.5.3 tools not found (looked for bin/lcm-gen under")?;
                for t in tried {
                    write!(f, " {}", t.display())?;
                }
                write!(f, "); run `hrc setup`, or set HRC_NATIVE_DIR to a directory it filled")
            }
        }
    }
}

impl std::error::Error for NativeError {}
