//! The text channel: `hrc say "…"` (one request) and `hrc shell` (interactive, with
//! history). Both send the same operator requests as the voice endpoint and print the
//! decision layer's reply; the shell also prints what the robot says on its own.

use std::time::Duration;

use anyhow::bail;
use hrc_comms::sinks::is_robot_initiated;
use hrc_comms::{Ask, BusGateway};
use hrc_msgs::hrc;

use crate::bus::Global;

#[derive(Debug, clap::Args)]
pub struct SayArgs {
    /// What to say, e.g. "start the job", "do task 2", "yes", "why".
    #[arg(required = true, num_args = 1.., value_name = "WORDS")]
    words: Vec<String>,
    /// How long to wait for the reply, s.
    #[arg(long, default_value_t = 8.0)]
    timeout: f64,
}

#[derive(Debug, clap::Args)]
pub struct ShellArgs {
    /// How long to wait for each reply, s.
    #[arg(long, default_value_t = 8.0)]
    timeout: f64,
    /// History file (default: $XDG_STATE_HOME/hrc/shell_history or ~/.local/state/…;
    /// "none" keeps history in memory only).
    #[arg(long, value_name = "FILE")]
    history: Option<String>,
}

fn timeout(s: f64) -> anyhow::Result<Duration> {
    if !(s.is_finite() && s > 0.0 && s <= 600.0) {
        bail!("--timeout must be in (0, 600] seconds, got {s}");
    }
    Ok(Duration::from_secs_f64(s))
}

fn print_reply(u: &hrc::RobotUtterance) {
    if u.expects_answer {
        println!("robot asks: {}", u.text);
    } else {
        println!("robot: {}", u.text);
    }
}

/// A gateway for the text channel: its requests signed with the cell key, if any.
fn gateway(global: &Global) -> anyhow::Result<(BusGateway, String)> {
    let bus = global.open(None)?;
    let signer = std::sync::Arc::new(hrc_bus::auth::Signer::new(hrc_node::random_id(), bus.key.clone()));
    Ok((BusGateway::new(&bus.lcm, signer)?, bus.url))
}

pub fn say(global: &Global, args: &SayArgs) -> anyhow::Result<()> {
    let wait = timeout(args.timeout)?;
    let (gateway, url) = gateway(global)?;
    let text = args.words.join(" ");
    match gateway.ask_blocking(&Ask::from_text("shell", &text), wait)? {
        Some(u) => {
            print_reply(&u);
            Ok(())
        }
        None => {
            eprintln!(
                "no reply within {:.1} s: is `hrc up` (or `hrc voice`) running on the same bus ({url}) with the same key?",
                args.timeout
            );
            std::process::exit(3);
        }
    }
}

fn history_path(arg: Option<&str>) -> Option<std::path::PathBuf> {
    match arg {
        Some("none") => None,
        Some(p) => Some(p.into()),
        None => {
            let base = std::env::var_os("XDG_STATE_HOME")
                .map(std::path::PathBuf::from)
                .or_else(|| std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".local/state")))?;
            Some(base.join("hrc/shell_history"))
        }
    }
}

pub fn shell(global: &Global, args: &ShellArgs) -> anyhow::Result<()> {
    use rustyline::error::ReadlineError;
    let wait = timeout(args.timeout)?;
    let (gateway, _) = gateway(global)?;
    let mut editor = rustyline::DefaultEditor::new()?;
    let history = history_path(args.history.as_deref());
    if let Some(h) = &history {
        // A missing history file is the normal first run.
        let _ = editor.load_history(h);
    }
    // What the robot says by itself, printed above the prompt.
    let announcements = gateway.listen();
    let printer = editor.create_external_printer().ok();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let printer_thread = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            use rustyline::ExternalPrinter;
            let mut printer = printer;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok(u) = announcements.recv_timeout(Duration::from_millis(100))
                    && is_robot_initiated(&u)
                {
                    let tag = if u.expects_answer { "robot asks" } else { "robot says" };
                    let line = format!("{tag}: {}\n", u.text);
                    match printer.as_mut() {
                        Some(p) => {
                            let _ = p.print(line);
                        }
                        None => print!("{line}"),
                    }
                }
            }
        })
    };
    eprintln!("hrc shell: type what you would say (help, start the job, yes, stop, …); exit or Ctrl-D ends");
    loop {
        match editor.readline("operator> ") {
            Ok(line) => {
                let line = line.trim();
                if line.is_empty() {
                    continue;
                }
                if line == "exit" || line == "quit" {
                    break;
                }
                let _ = editor.add_history_entry(line);
                match gateway.ask_blocking(&Ask::from_text("shell", line), wait)? {
                    Some(u) => print_reply(&u),
                    None => {
                        println!("(no reply within {:.1} s: is the decision node running on this bus?)", args.timeout)
                    }
                }
            }
            Err(ReadlineError::Interrupted | ReadlineError::Eof) => break,
            Err(e) => return Err(e.into()),
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = printer_thread.join();
    if let Some(h) = &history {
        if let Some(dir) = h.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        if let Err(e) = editor.save_history(h) {
            eprintln!("hrc shell: history not saved to {}: {e}", h.display());
        }
    }
    Ok(())
}
