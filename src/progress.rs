//! Progress of long runs (`hrc experiment`, `hrc fidelity`) on standard error: a bar
//! (indicatif) when standard error is a terminal, otherwise a plain line at every tenth
//! of the work, so that a log or a CI job shows progress without control characters.
//! `-q` turns both off.

use std::io::IsTerminal;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How progress is shown.
enum Shown {
    Bar(ProgressBar),
    Lines { next: u64 },
    Off,
}

/// The progress of `total` steps of some work.
pub struct Progress {
    shown: Shown,
    total: u64,
    unit: &'static str,
    started: Instant,
}

impl Progress {
    /// Progress over `total` steps, each one `unit` ("runs", "scenes"); `quiet` (from
    /// `-q`) shows nothing.
    pub fn new(total: u64, unit: &'static str, quiet: bool) -> Progress {
        let shown = if quiet {
            Shown::Off
        } else if std::io::stderr().is_terminal() {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            let style = ProgressStyle::with_template("[{bar:30}] {pos}/{len} {msg} {elapsed_precise}")
                .map(|s| s.progress_chars("#>-"))
                .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            Shown::Bar(bar)
        } else {
            Shown::Lines { next: 0 }
        };
        Progress { shown, total, unit, started: Instant::now() }
    }

    /// `done` steps are done; `what` says what is going on (the bar's message, the end
    /// of a plain line).
    pub fn set(&mut self, done: u64, what: &str) {
        match &mut self.shown {
            Shown::Bar(bar) => {
                bar.set_position(done);
                bar.set_message(what.to_owned());
            }
            Shown::Lines { next } if done >= *next => {
                eprintln!(
                    "  {done:>4}/{} {}, {:.1} s{}{what}",
                    self.total,
                    self.unit,
                    self.started.elapsed().as_secs_f64(),
                    if what.is_empty() { "" } else { ": " }
                );
                *next = done + (self.total / 10).max(1);
            }
            _ => {}
        }
    }

    /// The work is done: the bar is cleared and one line says so.
    pub fn finish(self, what: &str) {
        if let Shown::Bar(bar) = &self.shown {
            bar.finish_and_clear();
        }
        if !matches!(self.shown, Shown::Off) {
            eprintln!(
                "  {}/{} {} done in {:.1} s{}{what}",
                self.total,
                self.total,
                self.unit,
                self.started.elapsed().as_secs_f64(),
                if what.is_empty() { "" } else { ": " }
            );
        }
    }
}
