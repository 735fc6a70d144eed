//! What the libraries report (through `tracing`) on standard error: `-q` fewer, `-v`
//! more, `RUST_LOG` (an `EnvFilter` directive such as `hrc_bridge=debug`) for the rest.
//! On a terminal a line is the message alone, with `warning:`/`error:` before what is
//! not information; otherwise (a log file, a service journal, a pipe) each line carries
//! its UTC time, level and source, so that lines from several nodes can be merged.

use std::io::IsTerminal;

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::registry::LookupSpan;

/// The level that `-v` and `-q` select: info by default.
fn level(verbose: u8, quiet: u8) -> &'static str {
    match i16::from(verbose) - i16::from(quiet) {
        ..=-2 => "error",
        -1 => "warn",
        0 => "info",
        1 => "debug",
        _ => "trace",
    }
}

/// The terminal's form: the message, and the level only when it is not information.
struct Terminal;

impl<S, N> FormatEvent<S, N> for Terminal
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(&self, ctx: &FmtContext<'_, S, N>, mut w: Writer<'_>, event: &Event<'_>) -> std::fmt::Result {
        match *event.metadata().level() {
            Level::ERROR => write!(w, "error: ")?,
            Level::WARN => write!(w, "warning: ")?,
            _ => {}
        }
        ctx.format_fields(w.by_ref(), event)?;
        writeln!(w)
    }
}

/// Sets up the subscriber for the process. `RUST_LOG`, when set, replaces the level of
/// `-v`/`-q`; a `RUST_LOG` that is not a filter is an error that names it.
pub fn init(verbose: u8, quiet: u8) -> anyhow::Result<()> {
    let filter = match std::env::var("RUST_LOG") {
        Ok(directives) if !directives.is_empty() => EnvFilter::try_new(&directives)
            .map_err(|e| anyhow::anyhow!("RUST_LOG={directives:?} is not a log filter: {e}"))?,
        _ => EnvFilter::new(level(verbose, quiet)),
    };
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(false);
    let set = if std::io::stderr().is_terminal() {
        builder.event_format(Terminal).try_init()
    } else {
        builder.with_target(true).try_init()
    };
    set.map_err(|e| anyhow::anyhow!("cannot set up logging: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verbose_and_quiet_count_against_each_other() {
        assert_eq!(level(0, 0), "info");
        assert_eq!(level(0, 1), "warn");
        assert_eq!(level(0, 5), "error");
        assert_eq!(level(1, 0), "debug");
        assert_eq!(level(3, 0), "trace");
        assert_eq!(level(1, 1), "info");
    }

    /// A writer into a shared buffer.
    #[derive(Clone, Default)]
    struct Buffer(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

    impl std::io::Write for Buffer {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().expect("lock").extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn on_a_terminal_a_line_is_the_message_with_warning_or_error_before_it() {
        let buffer = Buffer::default();
        let writer = buffer.clone();
        let subscriber = tracing_subscriber::fmt()
            .event_format(Terminal)
            .with_writer(move || writer.clone())
            .with_max_level(Level::INFO)
            .finish();
        tracing::subscriber::with_default(subscriber, || {
            tracing::info!("sim robot: the bridge's speedj program started");
            tracing::warn!("voice: refused a request: {}", "bad signature");
            tracing::error!("voice: cannot publish the request");
            tracing::debug!("not shown at info");
        });
        let text = String::from_utf8(buffer.0.lock().expect("lock").clone()).expect("utf-8");
        assert_eq!(
            text,
            "sim robot: the bridge's speedj program started\nwarning: voice: refused a request: bad signature\nerror: \
             voice: cannot publish the request\n"
        );
    }
}
