//! Point colours: SemanticKITTI class colours, or a distinct colour per thing instance.

use super::error::{RenderError, Result};
use kitti::{raw_to_train, train_rgb, unpack_label};

/// Colour of points without a label, with an unknown raw id, or ignored (training id 0).
pub const UNLABELED: [u8; 3] = [150, 150, 150];
/// Colour of stuff points when colouring by instance.
pub const STUFF: [u8; 3] = [180, 180, 180];

/// What decides a point's colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorBy {
    /// The SemanticKITTI colour of the point's training class.
    Class,
    /// One colour per (raw id, instance) pair; stuff light grey.
    Instance,
}

impl std::str::FromStr for ColorBy {
    type Err = RenderError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "class" => Ok(ColorBy::Class),
            "instance" => Ok(ColorBy::Instance),
            _ => Err(RenderError::invalid("colouring", format!("unknown colouring '{s}': expected class or instance"))),
        }
    }
}

/// Colour of a training id (SemanticKITTI palette), grey for 0.
pub fn class_color(train_id: u8) -> [u8; 3] {
    if train_id == 0 {
        UNLABELED
    } else {
        train_rgb(train_id)
    }
}

/// A saturated colour for a thing instance, spread around the hue circle by the golden ratio.
pub fn instance_color(label: u32) -> [u8; 3] {
    let h = sim::splitmix64(label as u64);
    let hue = ((h % 1000) as f64 / 1000.0 + (label >> 16) as f64 * 0.618_034).fract();
    let (s, v) = (0.8, 0.55 + 0.4 * ((h >> 12) % 100) as f64 / 100.0);
    hsv(hue, s, v)
}

fn hsv(h: f64, s: f64, v: f64) -> [u8; 3] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i as i64 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
}

/// The colour of every point: `labels` may be absent (all grey).
pub fn point_colors(n: usize, labels: Option<&[u32]>, by: ColorBy) -> Vec<[u8; 3]> {
    let Some(labels) = labels else {
        return vec![UNLABELED; n];
    };
    labels
        .iter()
        .map(|&l| {
            let (raw, inst) = unpack_label(l);
            let train = raw_to_train(raw).unwrap_or(0);
            match by {
                ColorBy::Class => class_color(train),
                ColorBy::Instance if train == 0 => UNLABELED,
                ColorBy::Instance if inst == 0 => STUFF,
                ColorBy::Instance => instance_color(l),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use kitti::pack_label;

    #[test]
    fn colours_follow_the_palette_and_instances_differ() {
        let labels = [pack_label(10, 1), pack_label(10, 2), 40, 0, 7];
        let c = point_colors(5, Some(&labels), ColorBy::Class);
        assert_eq!(c[0], [100, 150, 245]);
        assert_eq!(c[0], c[1]);
        assert_eq!(c[2], [255, 0, 255]);
        assert_eq!(c[3], UNLABELED);
        assert_eq!(c[4], UNLABELED, "unknown raw id 7");
        let i = point_colors(5, Some(&labels), ColorBy::Instance);
        assert_ne!(i[0], i[1]);
        assert_eq!(i[2], STUFF);
        assert_eq!(point_colors(2, None, ColorBy::Class), vec![UNLABELED; 2]);
        assert!("x".parse::<ColorBy>().is_err());
    }
}
