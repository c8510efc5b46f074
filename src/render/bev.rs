//! The bird's-eye view: points seen from above around the sensor (forward up, left to the left), higher
//! points drawn over lower ones, with range rings, a scale bar and a legend of the classes present.

use super::colors::{class_color, point_colors, ColorBy, STUFF, UNLABELED};
use super::error::{RenderError, Result};
use super::image::Image;
use kitti::{raw_to_train, unpack_label, Scan, CLASS_NAMES, NUM_TRAIN_IDS};

/// Size and content of the picture.
#[derive(Clone, Debug, PartialEq)]
pub struct BevOptions {
    /// Metres shown on each side of the sensor.
    pub half_extent: f32,
    /// Width and height of the map in pixels.
    pub pixels: usize,
    /// Whether to add the legend panel on the right.
    pub legend: bool,
    /// First line of the legend (the scan's name, say).
    pub title: String,
}

impl Default for BevOptions {
    /// 50 m around the sensor at 0.1 m per pixel, with a legend.
    fn default() -> Self {
        BevOptions { half_extent: 50.0, pixels: 1000, legend: true, title: String::new() }
    }
}

const WHITE: [u8; 3] = [255, 255, 255];
const INK: [u8; 3] = [30, 30, 30];
const RING: [u8; 3] = [238, 238, 238];
const LEGEND_WIDTH: usize = 270;

/// Renders the scan; `labels` (one per point) may be absent, then every point is grey.
pub fn render_bev(scan: &Scan, labels: Option<&[u32]>, by: ColorBy, opts: &BevOptions) -> Result<Image> {
    if let Some(l) = labels {
        if l.len() != scan.len() {
            return Err(RenderError::invalid(
                "render_bev",
                format!("{} labels for a scan of {} points", l.len(), scan.len()),
            ));
        }
    }
    let usable = opts.half_extent.is_finite() && opts.half_extent > 0.0 && (64..=8192).contains(&opts.pixels);
    if !usable {
        return Err(RenderError::invalid(
            "render_bev",
            format!(
                "bird's-eye view needs a positive extent and 64 to 8192 pixels, got {} m and {} px",
                opts.half_extent, opts.pixels
            ),
        ));
    }
    let n = opts.pixels;
    let width = n + if opts.legend { LEGEND_WIDTH } else { 0 };
    let mut img = Image::new(width, n, WHITE);
    let px_per_m = n as f32 / (2.0 * opts.half_extent);
    let to_px = |x: f32, y: f32| -> Option<(usize, usize)> {
        let col = (opts.half_extent - y) * px_per_m;
        let row = (opts.half_extent - x) * px_per_m;
        (col >= 0.0 && row >= 0.0 && (col as usize) < n && (row as usize) < n).then_some((col as usize, row as usize))
    };
    // range rings every 10 m
    let c = n as f32 / 2.0;
    for y in 0..n {
        for x in 0..n {
            let r = ((x as f32 + 0.5 - c).hypot(y as f32 + 0.5 - c)) / px_per_m;
            let m = r % 10.0;
            if r > 1.0 && (m < 0.5 / px_per_m || m > 10.0 - 0.5 / px_per_m) {
                img.set(x, y, RING);
            }
        }
    }
    let colors = point_colors(scan.len(), labels, by);
    let mut order: Vec<usize> = (0..scan.len()).collect();
    order.sort_by(|&a, &b| scan.xyz[a][2].total_cmp(&scan.xyz[b][2]));
    for i in order {
        let p = scan.xyz[i];
        if let Some((x, y)) = to_px(p[0], p[1]) {
            img.set(x, y, colors[i]);
        }
    }
    // the sensor: a small arrow pointing forward
    let ci = n / 2;
    for k in 0..8 {
        img.fill_rect(ci - k / 2, ci - 6 + k, k + 1, 1, INK);
    }
    scale_bar(&mut img, px_per_m);
    if opts.legend {
        legend(&mut img, n, scan, labels, by, &opts.title);
    }
    Ok(img)
}

fn scale_bar(img: &mut Image, px_per_m: f32) {
    let len = (10.0 * px_per_m).round() as usize;
    let (x, y) = (20, img.height - 30);
    img.fill_rect(x, y, len, 4, INK);
    img.fill_rect(x, y - 6, 2, 10, INK);
    img.fill_rect(x + len - 2, y - 6, 2, 10, INK);
    img.text("10 m", x + len / 2 - 24, y - 22, 2, INK);
}

fn legend(img: &mut Image, x0: usize, scan: &Scan, labels: Option<&[u32]>, by: ColorBy, title: &str) {
    img.fill_rect(x0, 0, 2, img.height, [200, 200, 200]);
    let x = x0 + 14;
    let mut y = 14;
    let line = |img: &mut Image, text: &str, swatch: Option<[u8; 3]>, y: &mut usize| {
        if let Some(c) = swatch {
            img.fill_rect(x, *y, 14, 14, c);
            img.text(text, x + 22, *y, 2, INK);
        } else {
            img.text(text, x, *y, 2, INK);
        }
        *y += 22;
    };
    if !title.is_empty() {
        let t: String = title.chars().take(20).collect();
        line(img, &t, None, &mut y);
    }
    line(img, &format!("{} points", scan.len()), None, &mut y);
    line(img, "forward: up", None, &mut y);
    line(img, "rings: 10 m", None, &mut y);
    y += 10;
    let Some(labels) = labels else {
        line(img, "no labels", Some(UNLABELED), &mut y);
        return;
    };
    let mut points = [0u64; NUM_TRAIN_IDS];
    let mut things: Vec<u32> = Vec::new();
    for &l in labels {
        let t = raw_to_train(unpack_label(l).0).unwrap_or(0);
        points[t as usize] += 1;
        if l >> 16 != 0 {
            things.push(l);
        }
    }
    things.sort_unstable();
    things.dedup();
    match by {
        ColorBy::Class => {
            line(img, "by class:", None, &mut y);
            let total = labels.len().max(1) as f64;
            for t in (1..NUM_TRAIN_IDS).chain([0]) {
                if points[t] > 0 {
                    let pct = 100.0 * points[t] as f64 / total;
                    line(img, &format!("{:<13}{pct:4.1}%", CLASS_NAMES[t]), Some(class_color(t as u8)), &mut y);
                }
            }
        }
        ColorBy::Instance => {
            line(img, "by instance:", None, &mut y);
            let mut per_class = [0usize; NUM_TRAIN_IDS];
            for &l in &things {
                per_class[raw_to_train(unpack_label(l).0).unwrap_or(0) as usize] += 1;
            }
            for t in 1..NUM_TRAIN_IDS {
                if per_class[t] > 0 {
                    line(
                        img,
                        &format!("{:<13}{:>3}", CLASS_NAMES[t], per_class[t]),
                        Some(class_color(t as u8)),
                        &mut y,
                    );
                }
            }
            line(img, "stuff", Some(STUFF), &mut y);
            if points[0] > 0 {
                line(img, "unlabeled", Some(UNLABELED), &mut y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kitti::pack_label;

    #[test]
    fn points_land_where_they_should() {
        let scan = Scan { xyz: vec![[10.0, 0.0, -1.7], [0.0, 20.0, 0.0], [10.0, 0.0, 1.0]], remission: vec![0.0; 3] };
        let labels = [40, 50, pack_label(10, 1)];
        let opts = BevOptions { legend: false, ..BevOptions::default() };
        let img = render_bev(&scan, Some(&labels), ColorBy::Class, &opts).unwrap();
        assert_eq!((img.width, img.height), (1000, 1000));
        // 10 m forward: row 400; the car (higher) is drawn over the road
        assert_eq!(img.get(500, 400), [100, 150, 245]);
        // 20 m to the left: column 300
        assert_eq!(img.get(300, 500), [255, 200, 0]);
        assert!(render_bev(&scan, Some(&labels[..2]), ColorBy::Class, &opts).is_err());
        let with_legend = render_bev(&scan, Some(&labels), ColorBy::Instance, &BevOptions::default()).unwrap();
        assert_eq!(with_legend.width, 1000 + LEGEND_WIDTH);
    }
}
