//! One progress bar on stderr for long runs (hidden when stderr is not a terminal).

use indicatif::{ProgressBar, ProgressStyle};

/// A bar whose stage name, length and position follow a `(stage, done, total)` callback.
#[derive(Debug)]
pub struct StageBar {
    bar: ProgressBar,
    stage: String,
}

impl StageBar {
    pub fn new() -> Self {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{msg:<24} [{bar:40}] {pos}/{len} ({elapsed})")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        Self {
            bar,
            stage: String::new(),
        }
    }

    /// Moves the bar to `done` of `total` in `stage`.
    pub fn update(&mut self, stage: &str, done: usize, total: usize) {
        if stage != self.stage {
            self.stage = stage.to_owned();
            self.bar.set_message(self.stage.clone());
            self.bar.reset_elapsed();
        }
        self.bar.set_length(total as u64);
        self.bar.set_position(done as u64);
    }

    /// Writes a line to stderr above the bar.
    pub fn note(&self, line: &str) {
        self.bar.suspend(|| eprintln!("{line}"));
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
