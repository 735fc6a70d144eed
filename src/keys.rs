//! `hrc key new FILE` (the cell key) and `hrc signer new DIR` (a local Alexa-style
//! signer for a scripted operator in its own process).

use std::path::PathBuf;

use anyhow::Context;
use hrc_bus::auth::CellKey;
use hrc_comms::signer::LocalSigner;

#[derive(Debug, clap::Subcommand)]
pub enum KeyCommand {
    /// Write a new random cell key to FILE (readable by its owner only; never
    /// overwritten). Copy it to every host of the cell and give it to every command with
    /// --key FILE or HRC_KEY_FILE.
    New {
        /// The key file to write.
        file: PathBuf,
    },
}

#[derive(Debug, clap::Subcommand)]
pub enum SignerCommand {
    /// Make a throw-away root CA and a signing certificate in DIR: `hrc operator --signer
    /// DIR` signs with it, `hrc voice --local-signer DIR` trusts it (and nothing else).
    New {
        /// The directory to write (created if missing).
        dir: PathBuf,
        /// The skill id the requests carry.
        #[arg(long, default_value = "amzn1.ask.skill.hrc-local-operator")]
        skill_id: String,
    },
}

pub fn run_key(cmd: &KeyCommand) -> anyhow::Result<()> {
    match cmd {
        KeyCommand::New { file } => {
            let key = CellKey::write_new(file)?;
            println!("cell key {} written to {}", key.fingerprint(), file.display());
            Ok(())
        }
    }
}

pub fn run_signer(cmd: &SignerCommand) -> anyhow::Result<()> {
    match cmd {
        SignerCommand::New { dir, skill_id } => {
            let s = LocalSigner::generate(dir, skill_id)
                .with_context(|| format!("making a signer in {}", dir.display()))?;
            println!("local signer for skill {} in {}", s.skill_id(), dir.display());
            Ok(())
        }
    }
}
