//! Progress of the long commands (calibration, verification, rendering) on
//! stderr.
//!
//! On a terminal the line is redrawn in place (`\r`); otherwise (a CI log, a
//! pipe) a line is printed at each quarter, so logs stay short but show
//! that the work goes on. Stdout is left to the command's results.

use std::io::{IsTerminal, Write};
use std::time::Instant;

/// One counted task: `label [#####     ] done/total unit`.
#[derive(Debug)]
pub struct Progress {
    label: String,
    unit: &'static str,
    total: usize,
    done: usize,
    started: Instant,
    tty: bool,
    quiet: bool,
    next_quarter: usize,
}

const WIDTH: usize = 30;

impl Progress {
    /// Starts counting `total` items of `unit` (e.g. `"cases"`).
    pub fn new(label: &str, total: usize, unit: &'static str) -> Self {
        Self {
            label: label.to_owned(),
            unit,
            total,
            done: 0,
            started: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            quiet: false,
            next_quarter: 1,
        }
    }

    /// A progress that prints nothing (for library callers and tests).
    pub fn quiet(label: &str, total: usize, unit: &'static str) -> Self {
        Self {
            quiet: true,
            ..Self::new(label, total, unit)
        }
    }

    /// The bar text for `done` of `total`.
    pub fn line(&self) -> String {
        let filled = self.done.min(self.total) * WIDTH / self.total.max(1);
        format!(
            "{} [{}{}] {}/{} {}",
            self.label,
            "#".repeat(filled),
            " ".repeat(WIDTH - filled),
            self.done,
            self.total,
            self.unit
        )
    }

    /// Records that `done` items are finished.
    pub fn set(&mut self, done: usize, total: usize) {
        self.done = done;
        self.total = total;
        if self.quiet {
            return;
        }
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r{}", self.line());
            let _ = err.flush();
        } else if self.total > 0
            && self.done < self.total
            && self.done * 4 >= self.next_quarter * self.total
        {
            let _ = writeln!(err, "{}", self.line());
            self.next_quarter = self.done * 4 / self.total + 1;
        }
    }

    /// Advances by one item.
    pub fn tick(&mut self) {
        self.set(self.done + 1, self.total);
    }

    /// Ends the line with the elapsed time; returns the seconds.
    pub fn finish(self) -> f64 {
        let s = self.started.elapsed().as_secs_f64();
        if !self.quiet {
            let mut err = std::io::stderr().lock();
            let lead = if self.tty { "\r" } else { "" };
            let _ = writeln!(err, "{lead}{} ({s:.1} s)", self.line());
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bar_fills_with_progress() {
        let mut p = Progress::quiet("calibrating", 4, "cases");
        assert_eq!(
            p.line(),
            format!("calibrating [{}] 0/4 cases", " ".repeat(WIDTH))
        );
        p.tick();
        p.tick();
        assert!(p
            .line()
            .starts_with(&format!("calibrating [{}", "#".repeat(WIDTH / 2))));
        assert!(p.line().ends_with("2/4 cases"));
        p.set(9, 4);
        assert!(p.line().contains(&"#".repeat(WIDTH)));
    }
}
