//! The arguments of `hrc setup`, in one place for both binaries: the launcher parses
//! them (it does the installing), the engine declares them for `--help`, completions and
//! the man pages.

use std::path::PathBuf;

/// Arguments of `hrc setup`.
#[derive(Debug, clap::Args)]
pub struct SetupArgs {
    /// Install into DIR instead of the data directory; then set HRC_NATIVE_DIR=DIR.
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
}
