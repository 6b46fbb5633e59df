//! Progress bars shared by all subcommands; `--quiet` hides them.

use indicatif::{ProgressBar, ProgressStyle};
use std::sync::atomic::{AtomicBool, Ordering};

static QUIET: AtomicBool = AtomicBool::new(false);

/// Hides every progress bar created from now on.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// A bar of `len` steps labelled `what`, hidden under `--quiet`.
pub fn bar(len: u64, what: &str) -> ProgressBar {
    if QUIET.load(Ordering::Relaxed) {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:>12} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// Shows the pipeline's progress as bars (one per running task) and prints its lines.
#[derive(Default)]
pub struct CliReporter {
    bars: std::sync::Mutex<std::collections::HashMap<String, ProgressBar>>,
}

impl vinecs_pipeline::Reporter for CliReporter {
    fn say(&self, line: &str) {
        let bars = self.bars.lock().unwrap_or_else(|e| e.into_inner());
        // A hidden bar (`--quiet`, or no terminal) drops what it is asked to print.
        match bars.values().find(|b| !b.is_hidden()) {
            Some(b) => b.suspend(|| println!("{line}")),
            None => println!("{line}"),
        }
    }
    fn progress(&self, task: &str, done: usize, total: usize) {
        let mut bars = self.bars.lock().unwrap_or_else(|e| e.into_inner());
        let b = bars
            .entry(task.to_string())
            .or_insert_with(|| bar(total as u64, task));
        b.set_length(total as u64);
        b.set_position(done as u64);
    }
    fn finish(&self, task: &str) {
        let mut bars = self.bars.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(b) = bars.remove(task) {
            b.finish_and_clear();
        }
    }
}
