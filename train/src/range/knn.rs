//! RangeNet++'s kNN post-processing: the labels of a range image carried back to every raw point, also
//! to the points that lost their pixel to a closer one. For each point, the pixels of the 5 x 5 window
//! around its own pixel are ranked by `|pixel range - point range|` times `1 - g`, `g` the normalised
//! Gaussian (sigma 1) of the window offset; the centre counts with the point's own range (distance 0).
//! The k = 5 closest vote, pixels farther than the cut-off (1 m) and label 0 do not; the most frequent
//! label wins (the smallest on ties, as `argmax`), 0 when nothing votes. The ranking depends on the ranges
//! only, so it is done once per point ([`knn_voters`]) and both the semantic class and the instance id are
//! voted from it.

use super::projection::RangeImage;
use crate::error::{Result, TrainError};
use rayon::prelude::*;

/// The post-processing's parameters (RangeNet++'s `post.yaml` for SemanticKITTI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct KnnConfig {
    /// Voters per point (5).
    pub(crate) k: usize,
    /// Window side, odd (5).
    pub(crate) window: usize,
    /// Sigma of the Gaussian over window offsets, pixels (1.0).
    pub(crate) sigma: f64,
    /// Weighted range differences above this do not vote, metres (1.0).
    pub(crate) cutoff: f32,
}

impl Default for KnnConfig {
    fn default() -> Self {
        KnnConfig { k: 5, window: 5, sigma: 1.0, cutoff: 1.0 }
    }
}

/// `1 - g` over the window, row-major, `g` the Gaussian normalised to sum 1.
fn inverse_gaussian(window: usize, sigma: f64) -> Vec<f32> {
    let mean = (window as f64 - 1.0) / 2.0;
    let g: Vec<f64> = (0..window * window)
        .map(|i| {
            let (dy, dx) = ((i / window) as f64 - mean, (i % window) as f64 - mean);
            (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    let total: f64 = g.iter().sum();
    g.iter().map(|v| (1.0 - v / total) as f32).collect()
}

/// A point's voters: the pixels of its window in vote order, `NO_VOTER` past the last one.
const NO_VOTER: u32 = u32::MAX;

/// The voting pixels of every point of an image: the ranking depends on the ranges only, so one set of
/// voters serves the semantic class and the instance id.
pub(crate) struct KnnVoters {
    /// `k` slots per point, row-major.
    slots: Vec<u32>,
    /// Voters per point.
    k: usize,
    /// Pixels of the image.
    pixels: usize,
}

/// The voters of every point of `image`: the `k` closest pixels of its window, those within the cut-off.
pub(crate) fn knn_voters(image: &RangeImage, cfg: &KnnConfig) -> Result<KnnVoters> {
    let (h, w) = (image.height, image.width);
    if cfg.window.is_multiple_of(2) || cfg.k == 0 {
        return Err(TrainError::invalid(
            "knn_voters",
            format!("window {} must be odd and k {} positive", cfg.window, cfg.k),
        ));
    }
    let weights = inverse_gaussian(cfg.window, cfg.sigma);
    let ranges = image.pixel_range();
    // No more voters than the window has pixels.
    let k = cfg.k.min(weights.len());
    let (half, side) = ((cfg.window / 2) as isize, cfg.window as isize);
    let centre = weights.len() / 2;
    let mut slots = vec![NO_VOTER; image.pixel_of_point.len() * k];
    slots
        .par_chunks_mut(k)
        .zip(image.pixel_of_point.par_iter().zip(&image.point_range))
        .with_min_len(1024)
        .for_each_init(
            || Vec::with_capacity(k + 1),
            |best: &mut Vec<(f32, u32)>, (out, (&px, &r))| {
                let (v, u) = ((px as usize / w) as isize, (px as usize % w) as isize);
                // The k smallest (weighted distance, pixel), kept sorted: the window is scanned in slot order, so a
                // candidate goes after those of equal distance, where a sort by (distance, slot) puts it.
                best.clear();
                for (slot, &wt) in weights.iter().enumerate() {
                    let (y, x) = (v + slot as isize / side - half, u + slot as isize % side - half);
                    if y < 0 || x < 0 || y >= h as isize || x >= w as isize {
                        continue;
                    }
                    let q = y as usize * w + x as usize;
                    let d = if slot == centre { 0.0 } else { (ranges[q] - r).abs() * wt };
                    let at = best.iter().position(|b| b.0.total_cmp(&d).is_gt()).unwrap_or(best.len());
                    if at < k {
                        best.insert(at, (d, q as u32));
                        best.truncate(k);
                    }
                }
                for (o, &(_, q)) in out.iter_mut().zip(best.iter().filter(|b| b.0 <= cfg.cutoff)) {
                    *o = q;
                }
            },
        );
    Ok(KnnVoters { slots, k, pixels: h * w })
}

impl KnnVoters {
    /// The label of every point from the per-pixel `pixel_labels` (0 = no vote).
    pub(crate) fn labels(&self, pixel_labels: &[u32]) -> Result<Vec<u32>> {
        if pixel_labels.len() != self.pixels {
            return Err(TrainError::invalid(
                "knn_labels",
                format!("{} pixel labels for an image of {} pixels", pixel_labels.len(), self.pixels),
            ));
        }
        Ok(self
            .slots
            .par_chunks(self.k)
            .with_min_len(1024)
            .map_init(Vec::new, |votes: &mut Vec<u32>, voters| {
                votes.clear();
                let labels = voters.iter().take_while(|&&q| q != NO_VOTER).map(|&q| pixel_labels[q as usize]);
                votes.extend(labels.filter(|&l| l != 0));
                majority(votes)
            })
            .collect())
    }
}

/// The label of every point of `image` from the per-pixel `pixel_labels` (0 = no vote).
#[cfg(test)]
pub(crate) fn knn_labels(image: &RangeImage, pixel_labels: &[u32], cfg: &KnnConfig) -> Result<Vec<u32>> {
    knn_voters(image, cfg)?.labels(pixel_labels)
}

/// The most frequent label (smallest on ties), 0 for no votes.
fn majority(votes: &[u32]) -> u32 {
    let mut best = (0usize, 0u32);
    for &l in votes {
        let n = votes.iter().filter(|&&m| m == l).count();
        if n > best.0 || (n == best.0 && l < best.1) {
            best = (n, l);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::range::projection::{project, Projection};

    #[test]
    fn gaussian_weights_match_rangenet() {
        let w = inverse_gaussian(5, 1.0);
        // Normalised 5x5 Gaussian, sigma 1: centre 0.16210, corner 0.00296.
        assert!((w[12] - (1.0 - 0.162_103)).abs() < 1e-5 && (w[0] - (1.0 - 0.002_969)).abs() < 1e-5);
    }

    #[test]
    fn hidden_points_take_the_vote_of_their_window() {
        // A 1 x 8 strip of pixels straight ahead; points at ~10 m except one far wall pixel.
        let proj = Projection::hdl64(4, 64);
        let at = |u: usize, r: f32| {
            let yaw = std::f32::consts::PI * (1.0 - 2.0 * (u as f32 + 0.5) / 64.0);
            // Pitch -10 degrees whatever the range: every point in image row 1.
            let (s, c) = (-10f32).to_radians().sin_cos();
            [r * c * yaw.cos(), r * c * yaw.sin(), r * s]
        };
        let mut pts: Vec<[f32; 3]> = (28..36).map(|u| at(u, 10.0)).collect();
        pts[5] = at(33, 30.0); // pixel 33 shows a far point
        pts.push(at(33, 10.2)); // point 8 lands on pixel 33 too and is closer: it wins the pixel
        pts.push(at(30, 10.5)); // point 9 loses pixel 30 to point 2 (10 m)
        pts.push(at(33, 30.1)); // point 10 loses pixel 33; its range matches no neighbour within 1 m
        let img = project(&pts, &vec![0.0; pts.len()], &proj, "strip").unwrap();
        let row = img.pixel_of_point[0] as usize / 64;
        assert!(img.pixel_of_point.iter().all(|&p| p as usize / 64 == row), "one image row");
        let mut labels = vec![0u32; 4 * 64];
        for u in 28..36 {
            labels[row * 64 + u] = if u < 32 { 9 } else { 1 };
        }
        labels[row * 64 + 30] = 0; // an unlabeled pixel does not vote
        let got = knn_labels(&img, &labels, &KnnConfig::default()).unwrap();
        // Point 9 at pixel 30 (label 0): its voters are 30 (0, ignored) and 28, 29, 31, 32 (9, 9, 9, 1).
        assert_eq!(got[9], 9);
        assert_eq!(got[8], 1, "the winner of pixel 33 takes its own pixel's label");
        // Point 10 (30.1 m) only matches its own centre (label 1): every neighbour is ~20 m away.
        assert_eq!(got[10], 1);
        assert_eq!(got[0], 9);
        assert!(knn_labels(&img, &labels[1..], &KnnConfig::default()).is_err());
    }

    /// The vote as RangeNet++ writes it: sort the whole window by (distance, slot), take k, filter.
    fn by_full_sort(image: &RangeImage, pixel_labels: &[u32], cfg: &KnnConfig) -> Vec<u32> {
        let (h, w) = (image.height as isize, image.width as isize);
        let weights = inverse_gaussian(cfg.window, cfg.sigma);
        let ranges = image.pixel_range();
        let (half, side) = ((cfg.window / 2) as isize, cfg.window as isize);
        let point = |(&px, &r): (&u32, &f32)| {
            let (v, u) = (px as isize / w, px as isize % w);
            let mut cand = Vec::new();
            for (slot, &wt) in weights.iter().enumerate() {
                let (y, x) = (v + slot as isize / side - half, u + slot as isize % side - half);
                if y >= 0 && x >= 0 && y < h && x < w {
                    let q = (y * w + x) as usize;
                    let d = if slot == weights.len() / 2 { 0.0 } else { (ranges[q] - r).abs() * wt };
                    cand.push((d, slot, pixel_labels[q]));
                }
            }
            cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let voters: Vec<u32> =
                cand.iter().take(cfg.k).filter(|c| c.0 <= cfg.cutoff && c.2 != 0).map(|c| c.2).collect();
            majority(&voters)
        };
        image.pixel_of_point.iter().zip(&image.point_range).map(point).collect()
    }

    #[test]
    fn voters_give_the_full_sort_vote() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        // Ranges on a 0.25 m grid (ties in distance), a sparse image (empty pixels), labels with zeros.
        let pts: Vec<[f32; 3]> = (0..3000)
            .map(|_| {
                let (r, yaw, pitch) = (
                    2.0 + rng.random_range(0..40) as f32 * 0.25,
                    rng.random_range(-3.1f32..3.1),
                    rng.random_range(-0.4f32..0.04),
                );
                [r * pitch.cos() * yaw.cos(), r * pitch.cos() * yaw.sin(), r * pitch.sin()]
            })
            .collect();
        let img = project(&pts, &vec![0.0; pts.len()], &Projection::hdl64(16, 128), "random").unwrap();
        let labels: Vec<u32> = (0..16 * 128).map(|_| rng.random_range(0..4)).collect();
        let more_voters_than_pixels = KnnConfig { k: 40, window: 3, sigma: 1.0, cutoff: 1.0 };
        for cfg in
            [KnnConfig::default(), KnnConfig { k: 9, window: 7, sigma: 1.5, cutoff: 2.0 }, more_voters_than_pixels]
        {
            assert_eq!(knn_labels(&img, &labels, &cfg).unwrap(), by_full_sort(&img, &labels, &cfg), "{cfg:?}");
        }
    }

    #[test]
    fn majority_breaks_ties_to_the_smallest() {
        assert_eq!(majority(&[3, 5, 5, 3]), 3);
        assert_eq!(majority(&[7, 2, 7]), 7);
        assert_eq!(majority(&[]), 0);
    }
}
