//! The progress bar of long one-shot work (`indicatif`), drawn on stderr only when a person
//! watches it: stderr a terminal, no `--json`, not under systemd. Log lines written while a
//! bar is drawn go above it (`LogWriter`).

use indicatif::{ProgressBar, ProgressStyle};
use spinrig::progress::Progress;
use std::io::Write;
use std::sync::Mutex;

/// The bar on the terminal now, if any.
static SHOWN: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Where the logs go: stderr, a line at a time, with the bar taken off while it is written.
pub struct LogWriter;

/// One log event, written when the logger is done with it.
pub struct LogLine(Vec<u8>);

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for LogWriter {
    type Writer = LogLine;
    fn make_writer(&'a self) -> LogLine {
        LogLine(Vec::new())
    }
}

impl Write for LogLine {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LogLine {
    fn drop(&mut self) {
        let shown = SHOWN.lock().ok().and_then(|b| b.clone());
        // a log line that cannot be written has nowhere else to go
        let write = || {
            let _ = std::io::stderr().write_all(&self.0);
        };
        match shown {
            Some(bar) => bar.suspend(write),
            None => write(),
        }
    }
}

/// A bar, or nothing when no one watches.
pub struct Bar(Option<ProgressBar>);

impl Bar {
    /// A bar for work labelled `what`, when `json` is off and a person watches stderr.
    pub fn new(what: &str, json: bool) -> Self {
        let watched = !json
            && std::io::IsTerminal::is_terminal(&std::io::stderr())
            && !spinrig::daemon::under_systemd();
        Self(watched.then(|| {
            let bar = ProgressBar::hidden();
            bar.set_prefix(what.to_string());
            bar
        }))
    }
}

impl Progress for Bar {
    fn begin(&self, total: Option<u64>, unit: &'static str) {
        let Some(bar) = &self.0 else {
            return;
        };
        // `ProgressStyle` templates are fixed strings: they do not fail
        let style = match total {
            Some(n) => {
                bar.set_length(n);
                ProgressStyle::with_template(&format!(
                    "{{prefix}} [{{bar:30}}] {{pos}}/{{len}} {unit}, {{elapsed}} (about {{eta}} left)"
                ))
            }
            None => ProgressStyle::with_template(&format!(
                "{{prefix}} {{spinner}} {{pos}} {unit}, {{elapsed}}"
            )),
        };
        if let Ok(style) = style {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        if let Ok(mut shown) = SHOWN.lock() {
            *shown = Some(bar.clone());
        }
    }

    fn advance(&self, done: u64) {
        if let Some(bar) = &self.0 {
            bar.inc(done);
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        if let Some(bar) = &self.0 {
            if let Ok(mut shown) = SHOWN.lock() {
                *shown = None;
            }
            bar.finish_and_clear();
        }
    }
}
