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
