//! progress: the one progress display of every long job: the training loop, validation, inference
//! (`panoster infer`), scoring (`panoster eval`), the dataset statistics and the simulator.
//!
//! Where it goes is decided once per job (`Display::detect`): nothing when progress is off (`--quiet`), a
//! bar with the rate and the time left on stderr when stderr is a terminal, else lines on stdout on one
//! schedule (`Schedule`) so that a log or a pipe shows every job moving alike: a line after the first
//! unit of work, one each time the count passes a tenth of the total, one at least every `LINE_EVERY_S`
//! seconds while work goes on (at the next unit after), and one after the last unit. A job of any size
//! therefore prints at most a dozen lines plus one per half minute.
//!
//! Public surface: [`Progress`] alone (`new(label, unit, total, enabled)`, `starting_at`, `inc`,
//! `set_position`, `set_message`, `println`, `finish`, `abandon`); the choice of display and the schedule
//! stay inside, so that every job shows progress the same way.
//!
//! A crate of its own, depending on indicatif only, because its users sit on both sides of the crate
//! picture: `sim` (over `kitti`), `train` and the binary. The one crate below all of them is `kitti`,
//! which is about SemanticKITTI's files and should not carry a terminal library.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Seconds after which a line is printed even when less than a tenth of the work was done since the last
/// one (a slow unit at a time: a paper-sized training step, a large scan).
pub(crate) const LINE_EVERY_S: u64 = 30;

/// The lines a job prints from its count alone: one at each tenth of the total.
pub(crate) const LINES_FROM_COUNT: u64 = 10;

/// Where a job's progress goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Display {
    /// Nowhere (`--quiet`, or a rank other than 0).
    Off,
    /// A bar on stderr, with the rate and the time left.
    Bar,
    /// Lines on stdout, on the [`Schedule`].
    Lines,
}

impl Display {
    /// Off when not `enabled`; else a bar when stderr is a terminal, lines otherwise.
    pub(crate) fn detect(enabled: bool) -> Display {
        match (enabled, std::io::stderr().is_terminal()) {
            (false, _) => Display::Off,
            (true, true) => Display::Bar,
            (true, false) => Display::Lines,
        }
    }
}

/// When a line is due: after the first unit, at each tenth of the total, every [`LINE_EVERY_S`] seconds
/// and after the last unit.
#[derive(Clone, Debug)]
pub(crate) struct Schedule {
    total: u64,
    first: u64,
    started: Instant,
    every: u64,
    last: Option<(u64, Instant)>,
}

impl Schedule {
    /// The schedule of a job of `total` units that starts at unit `first` (a resumed run) at `started`.
    pub(crate) fn new(total: u64, first: u64, started: Instant) -> Schedule {
        Schedule { total, first, started, every: (total / LINES_FROM_COUNT).max(1), last: None }
    }

    /// Whether a line is due with `done` units done at `now`; when it is, it counts as printed.
    pub(crate) fn due(&mut self, done: u64, now: Instant) -> bool {
        let due = match self.last {
            None => done > self.first,
            Some((at, when)) => {
                done > at
                    && (done >= self.total
                        || done / self.every != at / self.every
                        || now.duration_since(when) >= Duration::from_secs(LINE_EVERY_S))
            }
        };
        if due {
            self.last = Some((done, now));
        }
        due
    }

    /// The units per second since the start, and the seconds left at that rate, with `done` units done.
    pub(crate) fn rate_and_left(&self, done: u64, now: Instant) -> (f64, f64) {
        let elapsed = now.duration_since(self.started).as_secs_f64().max(1e-9);
        let rate = done.saturating_sub(self.first) as f64 / elapsed;
        (rate, self.total.saturating_sub(done) as f64 / rate.max(1e-9))
    }
}

/// A time left as a line shows it: seconds up to 100 s, minutes up to 100 min, hours beyond.
pub(crate) fn eta_text(seconds: f64) -> String {
    match seconds {
        s if s < 99.5 => format!("{s:.0} s"),
        s if s < 5970.0 => format!("{:.0} min", s / 60.0),
        s => format!("{:.1} h", s / 3600.0),
    }
}

/// One progress line: `LABEL: DONE/TOTAL UNIT, RATE UNIT/s, ETA T` and `; MESSAGE` when there is one.
pub(crate) fn line_text(
    label: &str,
    unit: &str,
    (done, total): (u64, u64),
    (rate, left): (f64, f64),
    msg: &str,
) -> String {
    let mut l = format!("{label}: {done}/{total} {unit}, {rate:.2} {unit}/s, ETA {}", eta_text(left));
    if !msg.is_empty() {
        l.push_str("; ");
        l.push_str(msg);
    }
    l
}

/// The bar's template for `label` and `unit` (braces in them escaped).
fn bar_template(label: &str, unit: &str) -> String {
    let escape = |s: &str| s.replace('{', "{{").replace('}', "}}");
    format!("{} [{{bar:28}}] {{pos}}/{{len}} {}  {{per_sec}}  ETA {{eta}}  {{msg}}", escape(label), escape(unit))
}

/// The bar's style for `label` and `unit`; indicatif's default bar should the template not parse.
fn bar_style(label: &str, unit: &str) -> ProgressStyle {
    ProgressStyle::with_template(&bar_template(label, unit))
        .map_or_else(|_| ProgressStyle::default_bar(), |s| s.progress_chars("=> "))
}

/// The state of the lines: the schedule, the count and the last message.
struct Lines {
    schedule: Schedule,
    done: u64,
    message: String,
}

/// The progress of one job of `total` units (scans, steps). Shared by reference between the threads of
/// a parallel job: every method takes `&self`.
pub struct Progress {
    label: String,
    unit: &'static str,
    total: u64,
    bar: Option<ProgressBar>,
    lines: Option<Mutex<Lines>>,
}

impl Progress {
    /// The progress of `total` units of `unit` (`scans`, `steps`) labelled `label` (`infer`, `validating`),
    /// shown as `Display::detect` decides; nothing at all when not `enabled`.
    pub fn new(label: &str, unit: &'static str, total: u64, enabled: bool) -> Progress {
        Progress::with_display(Display::detect(enabled), label, unit, total)
    }

    /// [`Progress::new`] with the display chosen by the caller.
    pub(crate) fn with_display(display: Display, label: &str, unit: &'static str, total: u64) -> Progress {
        let bar = (display == Display::Bar).then(|| {
            let bar = ProgressBar::new(total);
            bar.set_style(bar_style(label, unit));
            bar
        });
        let lines = (display == Display::Lines).then(|| {
            Mutex::new(Lines { schedule: Schedule::new(total, 0, Instant::now()), done: 0, message: String::new() })
        });
        Progress { label: label.to_string(), unit, total, bar, lines }
    }

    /// The same job taken up at unit `first` (a resumed run): the rate and the time left count from there.
    pub fn starting_at(mut self, first: u64) -> Progress {
        if let Some(b) = &self.bar {
            b.set_position(first);
            b.reset_eta();
        }
        if let Some(l) = &mut self.lines {
            let l = l.get_mut().unwrap_or_else(|e| e.into_inner());
            l.schedule = Schedule::new(self.total, first, Instant::now());
            l.done = first;
        }
        self
    }

    /// One more unit done.
    pub fn inc(&self) {
        if let Some(b) = &self.bar {
            b.inc(1);
        }
        self.update(|done| done + 1);
    }

    /// `pos` units done.
    pub fn set_position(&self, pos: u64) {
        if let Some(b) = &self.bar {
            b.set_position(pos);
        }
        self.update(|_| pos);
    }

    /// What the bar and the next lines add after the count (a step's losses).
    pub fn set_message(&self, msg: impl Into<String>) {
        let msg = msg.into();
        if let Some(b) = &self.bar {
            b.set_message(msg.clone());
        }
        if let Some(l) = &self.lines {
            l.lock().unwrap_or_else(|e| e.into_inner()).message = msg;
        }
    }

    /// A line of the job's own (a note, scores): above the bar while it is drawn, else on stdout.
    pub fn println(&self, line: impl AsRef<str>) {
        match &self.bar {
            Some(b) => b.println(line.as_ref()),
            None => println!("{}", line.as_ref()),
        }
    }

    /// The job is done: the bar goes.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }

    /// The job stops early: the bar stays where it is.
    pub fn abandon(&self) {
        if let Some(b) = &self.bar {
            b.abandon();
        }
    }

    /// Moves the count of the lines to `to(done)` and prints a line when one is due (under the lock, so
    /// that the lines of a parallel job come out in order).
    fn update(&self, to: impl FnOnce(u64) -> u64) {
        let Some(lines) = &self.lines else { return };
        let mut l = lines.lock().unwrap_or_else(|e| e.into_inner());
        l.done = to(l.done);
        let (done, now) = (l.done, Instant::now());
        if l.schedule.due(done, now) {
            let rate_left = l.schedule.rate_and_left(done, now);
            println!("{}", line_text(&self.label, self.unit, (done, self.total), rate_left, &l.message));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The units after which a job of `total` units starting at `first`, one unit a second, prints a line.
    fn lines_at(total: u64, first: u64) -> Vec<u64> {
        let t0 = Instant::now();
        let mut s = Schedule::new(total, first, t0);
        (first + 1..=total).filter(|&d| s.due(d, t0 + Duration::from_secs(d - first))).collect()
    }

    #[test]
    fn lines_come_after_the_first_unit_at_each_tenth_and_after_the_last() {
        assert_eq!(lines_at(25, 0), vec![1, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 25]);
        assert_eq!(lines_at(2, 0), vec![1, 2]);
        assert_eq!(lines_at(1, 0), vec![1]);
        // A resumed run of 100 steps from step 40: its first step, then the tenths, then the last.
        assert_eq!(lines_at(100, 40), vec![41, 50, 60, 70, 80, 90, 100]);
    }

    #[test]
    fn a_long_job_prints_a_dozen_lines_plus_one_per_half_minute() {
        // 100,000 units in 10 s: the count alone decides, about one line per tenth.
        let t0 = Instant::now();
        let mut s = Schedule::new(100_000, 0, t0);
        let n = (1..=100_000u64).filter(|&d| s.due(d, t0 + Duration::from_micros(d * 100))).count();
        assert_eq!(n, 11, "the first unit and the ten tenths");
        // 1,000 units of 10 s each: a line every 30 s (every third unit) whatever the tenths say.
        let mut s = Schedule::new(1000, 0, t0);
        let at: Vec<u64> = (1..=1000u64).filter(|&d| s.due(d, t0 + Duration::from_secs(10 * d))).collect();
        assert_eq!(&at[..4], &[1, 4, 7, 10]);
        assert!(at.windows(2).all(|w| w[1] - w[0] <= 3), "no gap over 30 s: {at:?}");
        assert!((333..=333 + 12).contains(&at.len()), "{} lines", at.len());
    }

    #[test]
    fn a_unit_without_progress_prints_nothing() {
        let t0 = Instant::now();
        let mut s = Schedule::new(10, 0, t0);
        assert!(!s.due(0, t0), "nothing done yet");
        assert!(s.due(1, t0));
        assert!(!s.due(1, t0 + Duration::from_secs(LINE_EVERY_S + 1)), "the same count again, even after a while");
        assert!(s.due(2, t0 + Duration::from_secs(LINE_EVERY_S + 2)));
    }

    #[test]
    fn lines_show_the_count_the_rate_and_the_time_left() {
        let t0 = Instant::now();
        let s = Schedule::new(25, 0, t0);
        let l = line_text("validating", "scans", (1, 25), s.rate_and_left(1, t0 + Duration::from_secs(1)), "");
        assert_eq!(l, "validating: 1/25 scans, 1.00 scans/s, ETA 24 s");
        let s = Schedule::new(1600, 400, t0);
        let rl = s.rate_and_left(600, t0 + Duration::from_secs(100));
        assert_eq!(rl, (2.0, 500.0), "the rate counts from the first step of a resumed run");
        let l = line_text("training", "steps", (600, 1600), rl, "loss 1.000");
        assert_eq!(l, "training: 600/1600 steps, 2.00 steps/s, ETA 8 min; loss 1.000");
        assert_eq!(
            (eta_text(99.0), eta_text(3600.0), eta_text(36_000.0)),
            ("99 s".into(), "60 min".into(), "10.0 h".into())
        );
    }

    #[test]
    fn every_label_makes_a_bar_template_that_parses() {
        for (label, unit) in
            [("infer", "scans"), ("  validating", "scans"), ("training", "steps"), ("odd {label}", "{x}")]
        {
            assert!(ProgressStyle::with_template(&bar_template(label, unit)).is_ok(), "{label}");
            let p = Progress::with_display(Display::Bar, label, unit, 3);
            p.inc();
            p.finish();
        }
    }

    #[test]
    fn a_parallel_job_counts_every_unit() {
        let p = Progress::with_display(Display::Lines, "test", "scans", 400);
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| (0..100).for_each(|_| p.inc()));
            }
        });
        let l = p.lines.as_ref().unwrap().lock().unwrap();
        assert_eq!(l.done, 400);
        assert_eq!(l.schedule.last.map(|(d, _)| d), Some(400), "the last unit printed its line");
    }
}
