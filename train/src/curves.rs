//! The loss and score curves of a run as an SVG picture (`curves.svg` in the run folder): the training
//! loss terms per step (a moving average over the noisy per-scan values) and the validation scores.

use crate::metrics::{Record, ValidRecord};
use std::fmt::Write;

/// File name of the picture in the run folder.
pub(crate) const CURVES_FILE: &str = "curves.svg";

const W: f64 = 760.0;
const PANEL_H: f64 = 250.0;
const LEFT: f64 = 60.0;
const RIGHT: f64 = 150.0;

/// Centred moving average over `window` values (shorter at the ends).
pub(crate) fn moving_average(v: &[f64], window: usize) -> Vec<f64> {
    let h = window / 2;
    (0..v.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(h), (i + h + 1).min(v.len()));
            v[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

struct Panel<'a> {
    top: f64,
    title: &'a str,
    x_max: f64,
    y_max: f64,
}

impl Panel<'_> {
    fn x(&self, v: f64) -> f64 {
        LEFT + v / self.x_max.max(1.0) * (W - LEFT - RIGHT)
    }

    fn y(&self, v: f64) -> f64 {
        self.top + PANEL_H - 30.0 - (v / self.y_max).clamp(0.0, 1.05) * (PANEL_H - 60.0)
    }

    fn frame(&self, s: &mut String) {
        let (x0, x1) = (self.x(0.0), self.x(self.x_max));
        let (y0, y1) = (self.y(0.0), self.y(self.y_max));
        let _ = writeln!(
            s,
            r#"<text x="{LEFT}" y="{}" font-size="14" font-weight="bold">{}</text>"#,
            self.top + 18.0,
            self.title
        );
        let _ = writeln!(
            s,
            r##"<rect x="{x0}" y="{y1}" width="{}" height="{}" fill="none" stroke="#888"/>"##,
            x1 - x0,
            y0 - y1
        );
        for k in 0..=4 {
            let v = self.y_max * k as f64 / 4.0;
            let y = self.y(v);
            let _ = writeln!(
                s,
                r##"<line x1="{x0}" y1="{y}" x2="{x1}" y2="{y}" stroke="#eee"/><text x="{}" y="{}" font-size="10" text-anchor="end">{}</text>"##,
                x0 - 4.0,
                y + 3.0,
                fmt_num(v)
            );
        }
        for k in 0..=4 {
            let v = self.x_max * k as f64 / 4.0;
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}" font-size="10" text-anchor="middle">{}</text>"#,
                self.x(v),
                y0 + 14.0,
                v.round()
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" font-size="10" text-anchor="middle">step</text>"#,
            (x0 + x1) / 2.0,
            y0 + 26.0
        );
    }

    fn line(&self, s: &mut String, pts: &[(f64, f64)], colour: &str, width: f64, opacity: f64) {
        if pts.is_empty() {
            return;
        }
        let path: Vec<String> = pts.iter().map(|&(x, y)| format!("{:.1},{:.1}", self.x(x), self.y(y))).collect();
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="{width}" stroke-opacity="{opacity}"/>"#,
            path.join(" ")
        );
    }

    fn legend(&self, s: &mut String, row: usize, colour: &str, text: &str) {
        let (x, y) = (W - RIGHT + 12.0, self.top + 44.0 + 16.0 * row as f64);
        let _ = writeln!(
            s,
            r#"<rect x="{x}" y="{}" width="12" height="4" fill="{colour}"/><text x="{}" y="{}" font-size="11">{text}</text>"#,
            y - 4.0,
            x + 16.0,
            y
        );
    }
}

fn fmt_num(v: f64) -> String {
    if v >= 10.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

type Score = (&'static str, &'static str, fn(&ValidRecord) -> f64);

/// One line with dots per score over the validations, the last value in the legend.
fn score_panel(s: &mut String, q: &Panel, valid: &[&ValidRecord], scores: &[Score]) {
    q.frame(s);
    for (row, (name, colour, f)) in scores.iter().enumerate() {
        let pts: Vec<(f64, f64)> = valid.iter().map(|v| (v.step as f64, f(v))).collect();
        q.line(s, &pts, colour, 1.6, 1.0);
        for &(x, y) in &pts {
            let _ = writeln!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{colour}"/>"#, q.x(x), q.y(y));
        }
        let last = pts.last().map(|p| format!(" {}", fmt_value(p.1))).unwrap_or_default();
        q.legend(s, row, colour, &format!("{name}{last}"));
    }
}

fn fmt_value(v: f64) -> String {
    if v >= 2.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

/// The SVG text of the curves of `records`.
pub(crate) fn render_svg(records: &[Record]) -> String {
    let train: Vec<_> = records.iter().filter_map(|r| if let Record::Train(t) = r { Some(t) } else { None }).collect();
    let valid: Vec<_> = records.iter().filter_map(|r| if let Record::Valid(v) = r { Some(v) } else { None }).collect();
    let x_max = records.iter().map(|r| r.step()).max().unwrap_or(1) as f64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{}" font-family="sans-serif">"#,
        4.0 * PANEL_H
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let window = (train.len() / 25).clamp(1, 51);
    let steps: Vec<f64> = train.iter().map(|t| t.step as f64).collect();
    type Term = (&'static str, &'static str, fn(&crate::metrics::StepRecord) -> f64);
    let terms: [Term; 5] = [
        ("total loss", "#000000", |t| t.loss),
        ("cross-entropy", "#1f77b4", |t| t.cross_entropy),
        ("Lovász", "#2ca02c", |t| t.lovasz),
        ("impurity", "#d62728", |t| t.impurity),
        ("fragmentation", "#9467bd", |t| t.fragmentation),
    ];
    let y_max = train
        .iter()
        .map(|t| t.loss.max(t.cross_entropy).max(t.lovasz))
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max);
    let p = Panel { top: 0.0, title: &format!("training loss (moving average over {window} steps)"), x_max, y_max };
    p.frame(&mut s);
    let raw: Vec<(f64, f64)> = train.iter().map(|t| (t.step as f64, t.loss)).collect();
    p.line(&mut s, &raw, "#000000", 0.6, 0.2);
    for (row, (name, colour, f)) in terms.iter().enumerate() {
        let v: Vec<f64> = train.iter().map(|t| f(t)).collect();
        let avg = moving_average(&v, window);
        p.line(&mut s, &steps.iter().copied().zip(avg).collect::<Vec<_>>(), colour, 1.6, 1.0);
        p.legend(&mut s, row, colour, name);
    }
    let q = Panel { top: PANEL_H, title: "validation", x_max, y_max: 1.0 };
    let scores: [Score; 4] = [
        ("PQ", "#000000", |v| v.pq),
        ("PQ-dagger", "#ff7f0e", |v| v.pq_dagger),
        ("RQ things", "#d62728", |v| v.rq_th),
        ("mIoU", "#1f77b4", |v| v.miou),
    ];
    score_panel(&mut s, &q, &valid, &scores);
    let q = Panel { top: 2.0 * PANEL_H, title: "instance branch: without / with post-processing", x_max, y_max: 1.0 };
    let scores: [Score; 5] = [
        ("RQ things", "#d62728", |v| v.rq_th),
        ("+ post", "#ff9896", |v| v.post_rq_th),
        ("car RQ", "#1f77b4", |v| v.car_rq),
        ("+ post", "#aec7e8", |v| v.post_car_rq),
        ("PQ + post", "#7f7f7f", |v| v.post_pq),
    ];
    score_panel(&mut s, &q, &valid, &scores);
    let y_max = valid.iter().map(|v| v.clusters_per_scan.max(v.objects_per_scan)).fold(1.0f64, f64::max);
    let q = Panel { top: 3.0 * PANEL_H, title: "per validation scan: instance ids used, objects", x_max, y_max };
    let scores: [Score; 2] =
        [("ids on things", "#9467bd", |v| v.clusters_per_scan), ("gt objects", "#2ca02c", |v| v.objects_per_scan)];
    score_panel(&mut s, &q, &valid, &scores);
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::StepRecord;

    #[test]
    fn moving_average_and_svg() {
        assert_eq!(moving_average(&[1.0, 2.0, 3.0, 4.0], 3), vec![1.5, 2.0, 3.0, 3.5]);
        let mut recs: Vec<Record> = (1..=20)
            .map(|s| {
                Record::Train(StepRecord {
                    step: s,
                    sequence: 0,
                    frame: 0,
                    loss: 3.0 / s as f64,
                    cross_entropy: 2.0,
                    lovasz: 0.5,
                    impurity: 0.1,
                    fragmentation: 0.9,
                    lr: 0.01,
                    points: 1,
                    objects: 1,
                    clipped: 0,
                    seconds: 0.1,
                })
            })
            .collect();
        recs.push(Record::Valid(ValidRecord {
            step: 20,
            scans: 2,
            pq: 0.25,
            pq_dagger: 0.3,
            pq_th: 0.1,
            rq_th: 0.2,
            pq_st: 0.3,
            sq: 0.6,
            rq: 0.4,
            miou: 0.5,
            seconds: 1.0,
            car_rq: 0.125,
            thing_tp: 3,
            thing_fp: 1,
            thing_fn: 2,
            clusters_per_scan: 4.5,
            objects_per_scan: 6.0,
            post_pq: 0.375,
            post_pq_th: 0.2,
            post_rq_th: 0.4,
            post_car_rq: 0.625,
            post_thing_tp: 4,
            post_thing_fp: 1,
            post_thing_fn: 1,
        }));
        let svg = render_svg(&recs);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 1 + 5 + 4 + 5 + 2);
        assert!(svg.contains("PQ 0.250") && svg.contains("mIoU 0.500"));
        assert!(svg.contains("car RQ 0.125") && svg.contains("PQ + post 0.375"));
        assert!(svg.contains("ids on things 4.5") && svg.contains("gt objects 6.0"));
    }
}
