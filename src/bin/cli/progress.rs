//! Progress of long commands and the log. On a terminal: a bar with the rate and the time left
//! (indicatif), the latest figures beside it. Elsewhere (a log file, CI, a pipe): a plain line
//! every so often, as a log wants. Nothing with `--quiet`. Messages of the libraries (wgpu's
//! warnings, the driver's) go through `tracing` to stderr, filtered by `RUST_LOG`.

use std::cell::Cell;
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

static QUIET: AtomicBool = AtomicBool::new(false);

/// `--quiet` anywhere on the command line (the demo's own steps inherit it).
pub fn set_quiet(quiet: bool) {
    if quiet {
        QUIET.store(true, Ordering::Relaxed);
    }
}

fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// A line about the work in progress on stderr, unless quiet.
pub fn note(line: &str) {
    if !quiet() {
        eprintln!("{line}");
    }
}

/// Logs to stderr, filtered by `RUST_LOG` (`RUST_LOG=wgpu=warn` shows wgpu's warnings);
/// without it, errors only, so lavapipe's routine notices stay out of the output.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error"));
    // a second call (a test harness, the demo's own steps) keeps the first subscriber
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}

/// The progress of one long piece of work of `total` units.
pub struct Progress {
    bar: Option<ProgressBar>,
    /// Where there is no bar: print a line whenever the count passes a multiple of this (and
    /// at the last unit), however the work is reported in chunks.
    lines_every: Option<u64>,
    total: u64,
    /// The count at the last line printed.
    printed: Cell<u64>,
}

impl Progress {
    /// `what` names the work ("fit", "render"), `unit` its units ("steps", "views").
    pub fn new(what: &str, total: u64, unit: &str, lines_every: u64) -> Self {
        if quiet() {
            return Self {
                bar: None,
                lines_every: None,
                total,
                printed: Cell::new(0),
            };
        }
        if !std::io::stderr().is_terminal() {
            return Self {
                bar: None,
                lines_every: Some(lines_every.max(1)),
                total,
                printed: Cell::new(0),
            };
        }
        let bar = ProgressBar::new(total);
        let template = format!(
            "{what} [{{bar:30}}] {{pos}}/{{len}} {unit}, {{per_sec}}, {{eta}} left {{msg}}"
        );
        bar.set_style(
            ProgressStyle::with_template(&template)
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.enable_steady_tick(Duration::from_millis(500));
        Self {
            bar: Some(bar),
            lines_every: None,
            total,
            printed: Cell::new(0),
        }
    }

    /// `done` units so far; `figures` the latest figures beside the bar, `line` what is
    /// printed instead where there is no bar.
    pub fn set(&self, done: u64, figures: &str, line: impl FnOnce() -> String) {
        if let Some(bar) = &self.bar {
            bar.set_position(done);
            bar.set_message(figures.to_string());
        } else if let Some(every) = self.lines_every
            && (done / every > self.printed.get() / every || done == self.total)
        {
            self.printed.set(done);
            eprintln!("{}", line());
        }
    }

    /// `done` units so far, the last with a result `line` that stays (above the bar).
    pub fn done_with(&self, done: u64, line: &str) {
        self.println(line);
        if let Some(bar) = &self.bar {
            bar.set_position(done);
        }
    }

    /// A line that stays (above the bar), unless quiet.
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.println(line),
            None => note(line),
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
