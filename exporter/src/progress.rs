//! Progress of the long commands (calibration, verification, rendering) on
//! stderr.
//!
//! On a terminal the line is redrawn in place (`\r`); otherwise (a CI log, a
//! pipe) a line is printed at each quarter, so logs stay short but show
//! that the work goes on. Stdout is left to the command's results.
//! [`Progress::with_eta`] adds the rate and the time left (`augment`), and
//! prints a line at each tenth when not on a terminal.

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
    eta: bool,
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
            eta: false,
        }
    }

    /// Adds the rate and the estimated time left to the line
    /// (`…, 3.2 motions/s, ETA 1m05s`), from the items done since the
    /// start, and prints at each tenth instead of each quarter off a
    /// terminal.
    pub fn with_eta(mut self) -> Self {
        self.eta = true;
        self
    }

    /// Lines printed off a terminal: 4 (quarters) or 10 (with an ETA).
    fn steps(&self) -> usize {
        if self.eta {
            10
        } else {
            4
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
        let mut line = format!(
            "{} [{}{}] {}/{} {}",
            self.label,
            "#".repeat(filled),
            " ".repeat(WIDTH - filled),
            self.done,
            self.total,
            self.unit
        );
        if self.eta {
            line.push_str(&eta_text(
                self.done,
                self.total,
                self.started.elapsed().as_secs_f64(),
                self.unit,
            ));
        }
        line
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
            && self.done * self.steps() >= self.next_quarter * self.total
        {
            let _ = writeln!(err, "{}", self.line());
            self.next_quarter = self.done * self.steps() / self.total + 1;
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

/// `, 3.2 motions/s, ETA 1m05s` after `done` of `total` in `seconds`
/// (nothing before the first item).
fn eta_text(done: usize, total: usize, seconds: f64, unit: &str) -> String {
    if done == 0 || seconds <= 0.0 {
        return String::new();
    }
    let rate = done as f64 / seconds;
    let left = (total.saturating_sub(done) as f64 / rate).round() as u64;
    let eta = match left {
        s if s >= 3600 => format!("{}h{:02}m", s / 3600, s % 3600 / 60),
        s if s >= 60 => format!("{}m{:02}s", s / 60, s % 60),
        s => format!("{s}s"),
    };
    format!(", {rate:.1} {unit}/s, ETA {eta}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_from_the_rate_so_far() {
        assert_eq!(eta_text(0, 10, 1.0, "motions"), "");
        assert_eq!(eta_text(2, 10, 1.0, "motions"), ", 2.0 motions/s, ETA 4s");
        assert_eq!(eta_text(1, 101, 1.0, "m"), ", 1.0 m/s, ETA 1m40s");
        assert_eq!(eta_text(1, 7201, 1.0, "m"), ", 1.0 m/s, ETA 2h00m");
        let p = Progress::quiet("augmenting", 4, "motions").with_eta();
        assert!(p.line().ends_with("0/4 motions"), "{}", p.line());
    }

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
