//! Progress over a list of scans (validation, inference): a bar on a terminal, else a line now and then
//! with the rate and the time left, so that a log or a pipe shows a long validation moving, as the
//! training loop's lines do.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Seconds after which a line is printed even when fewer than a tenth of the scans were done since the
/// last one (a slow scan at a time).
pub const LINE_EVERY_S: u64 = 30;

/// The progress of `total` scans.
pub struct ScanProgress {
    label: &'static str,
    total: u64,
    done: u64,
    started: Instant,
    last_line: Option<(u64, Instant)>,
    bar: Option<ProgressBar>,
    lines: bool,
}

impl ScanProgress {
    /// Progress labelled `label` (`validating`, `infer`); nothing at all when not `enabled`.
    pub fn new(label: &'static str, total: usize, enabled: bool) -> ScanProgress {
        let terminal = std::io::stderr().is_terminal();
        let bar = (enabled && terminal).then(|| {
            let bar = ProgressBar::new(total as u64);
            let template = format!("{label} [{{bar:28}}] {{pos}}/{{len}} scans  {{per_sec}}  ETA {{eta}}");
            if let Ok(style) = ProgressStyle::with_template(&template) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar
        });
        let (started, lines) = (Instant::now(), enabled && !terminal);
        ScanProgress { label, total: total as u64, done: 0, started, last_line: None, bar, lines }
    }

    /// One more scan done.
    pub fn inc(&mut self) {
        self.done += 1;
        if let Some(b) = &self.bar {
            b.inc(1);
        }
        if self.lines {
            if let Some(line) = self.line_due(Instant::now()) {
                println!("{line}");
            }
        }
    }

    /// The line to print at `now`, if one is due: after the first scan, every tenth of the scans, every
    /// [`LINE_EVERY_S`] seconds and after the last.
    fn line_due(&mut self, now: Instant) -> Option<String> {
        let every = (self.total / 10).max(1);
        let due = match self.last_line {
            None => true,
            Some((at, when)) => {
                self.done == self.total
                    || self.done - at >= every
                    || now.duration_since(when) >= Duration::from_secs(LINE_EVERY_S)
            }
        };
        if !due {
            return None;
        }
        self.last_line = Some((self.done, now));
        let elapsed = now.duration_since(self.started).as_secs_f64().max(1e-9);
        let rate = self.done as f64 / elapsed;
        let left = self.total.saturating_sub(self.done) as f64 / rate.max(1e-9);
        Some(format!("{}: {}/{} scans, {rate:.2} scans/s, ETA {left:.0} s", self.label, self.done, self.total))
    }

    /// The end: the bar goes.
    pub fn finish(self) {
        if let Some(b) = self.bar {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_come_after_the_first_scan_every_tenth_and_after_the_last() {
        let mut p = ScanProgress { lines: false, ..ScanProgress::new("validating", 25, false) };
        let t0 = p.started;
        let mut printed = Vec::new();
        for i in 1..=25u64 {
            p.done = i;
            if let Some(l) = p.line_due(t0 + Duration::from_secs(i)) {
                printed.push((i, l));
            }
        }
        let at: Vec<u64> = printed.iter().map(|(i, _)| *i).collect();
        assert_eq!(at, vec![1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25]);
        let (_, first) = &printed[0];
        assert!(first.starts_with("validating: 1/25 scans, 1.00 scans/s, ETA 24 s"), "{first}");
    }

    #[test]
    fn a_slow_scan_still_gets_a_line_every_half_minute() {
        let mut p = ScanProgress { lines: false, ..ScanProgress::new("infer", 1000, false) };
        let t0 = p.started;
        p.done = 1;
        assert!(p.line_due(t0).is_some());
        p.done = 2;
        assert!(p.line_due(t0 + Duration::from_secs(5)).is_none());
        p.done = 3;
        let l = p.line_due(t0 + Duration::from_secs(LINE_EVERY_S + 1)).unwrap();
        assert!(l.starts_with("infer: 3/1000 scans") && l.contains("ETA"), "{l}");
    }
}
