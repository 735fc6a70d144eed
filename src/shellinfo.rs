//! `hrc completions SHELL` and `hrc man`: the conventions of an installed command-line
//! tool, generated from the same argument definitions that parse the command line, so
//! they cannot drift from it.

use std::path::PathBuf;

use anyhow::Context;
use clap::CommandFactory;
use clap_complete::Generator;

/// Arguments of `hrc completions`.
#[derive(Debug, clap::Args)]
pub struct CompletionsArgs {
    /// The shell: bash, zsh, fish, elvish or powershell.
    #[arg(value_enum)]
    shell: clap_complete::Shell,
}

/// Arguments of `hrc man`.
#[derive(Debug, clap::Args)]
pub struct ManArgs {
    /// Write hrc.1 and one page per subcommand (hrc-up.1, …) into DIR instead of printing
    /// hrc(1) on standard output.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// A reader that stopped reading (`hrc man | head`) is not an error.
fn written(r: std::io::Result<()>, what: &str) -> anyhow::Result<()> {
    match r {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.with_context(|| format!("writing {what}")),
    }
}

/// Prints the completion script for `args.shell` on standard output.
pub fn completions(args: &CompletionsArgs) -> anyhow::Result<()> {
    let mut cmd = crate::Cli::command();
    cmd.set_bin_name("hrc");
    cmd.build();
    written(args.shell.try_generate(&cmd, &mut std::io::stdout().lock()), "the completion script")
}

/// Prints hrc(1), or writes every page into `args.out`.
pub fn man(args: &ManArgs) -> anyhow::Result<()> {
    let cmd = crate::Cli::command();
    match &args.out {
        None => written(clap_mangen::Man::new(cmd).render(&mut std::io::stdout().lock()), "the man page"),
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot make {}", dir.display()))?;
            clap_mangen::generate_to(cmd, dir).with_context(|| format!("writing man pages into {}", dir.display()))
        }
    }
}

pub use crate::setup_args::SetupArgs;

/// `hrc setup` reached the engine (run directly, not through `hrc`): the launcher
/// beside it does the installing, so it is run in this process's place.
pub fn setup(args: &SetupArgs) -> anyhow::Result<()> {
    use std::os::unix::process::CommandExt;
    let exe = std::env::current_exe().context("cannot tell where this binary is")?;
    let launcher = exe.with_file_name("hrc");
    if !launcher.is_file() {
        anyhow::bail!(
            "hrc setup is done by the launcher `hrc`, and {} is missing (build it with `cargo build --bin hrc`)",
            launcher.display()
        );
    }
    let mut cmd = std::process::Command::new(&launcher);
    cmd.arg("setup");
    if let Some(dir) = &args.dir {
        cmd.arg("--dir").arg(dir);
    }
    Err(anyhow::Error::new(cmd.exec()).context(format!("cannot run {}", launcher.display())))
}
