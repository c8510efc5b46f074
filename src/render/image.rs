//! An RGB raster and its PNG encoding, written atomically.

use super::error::{RenderError, Result};
use kitti::write_atomic;
use std::path::Path;

/// An 8-bit RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` pixels.
    pub rgb: Vec<[u8; 3]>,
}

impl Image {
    /// An image filled with `color`.
    pub fn new(width: usize, height: usize, color: [u8; 3]) -> Image {
        Image { width, height, rgb: vec![color; width * height] }
    }

    /// Sets a pixel; outside the image nothing happens.
    pub fn set(&mut self, x: usize, y: usize, color: [u8; 3]) {
        if x < self.width && y < self.height {
            self.rgb[y * self.width + x] = color;
        }
    }

    /// The pixel at (x, y).
    #[cfg(test)]
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        self.rgb[y * self.width + x]
    }

    /// Fills the rectangle with corner (x, y) and size (w, h), clipped to the image.
    pub fn fill_rect(&mut self, x: usize, y: usize, w: usize, h: usize, color: [u8; 3]) {
        for yy in y..(y + h).min(self.height) {
            for xx in x..(x + w).min(self.width) {
                self.rgb[yy * self.width + xx] = color;
            }
        }
    }

    /// Draws `text` in `color` with its top-left corner at (x, y).
    pub fn text(&mut self, text: &str, x: usize, y: usize, scale: usize, color: [u8; 3]) {
        super::font::draw_text(text, x, y, scale, |px, py| self.set(px, py, color));
    }

    /// The image as PNG bytes; errors name `path`, the file they are for.
    pub fn encode_png(&self, path: &Path) -> Result<Vec<u8>> {
        let png = |what| move |source| RenderError::Png { path: path.to_path_buf(), what, source };
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(png("header"))?;
            let flat: Vec<u8> = self.rgb.iter().flatten().copied().collect();
            w.write_image_data(&flat).map_err(png("data"))?;
            w.finish().map_err(png("end"))?;
        }
        Ok(out)
    }
}

/// Writes `img` as a PNG file (temporary file, then rename).
pub fn write_png(path: impl AsRef<Path>, img: &Image) -> Result<()> {
    let path = path.as_ref();
    let bytes = img.encode_png(path)?;
    Ok(write_atomic(path, &bytes)?)
}
