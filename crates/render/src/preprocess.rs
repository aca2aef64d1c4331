//! Images and the thesis's preprocessing (figure 3.4): crop above the horizon, resize to
//! the model's 66x200.

use std::path::Path;

use crate::camera::CameraConfig;
use crate::error::{RenderError, Result};

/// A tightly packed RGB image, top row first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The PNG encoding.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        let img = image::RgbImage::from_raw(self.width, self.height, self.rgb.clone()).ok_or_else(
            || RenderError::Image("buffer size does not match the dimensions".into()),
        )?;
        let mut out = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
            .map_err(|e| RenderError::Image(e.to_string()))?;
        Ok(out)
    }

    /// Decodes a PNG file (converted to RGB).
    pub fn load_png(path: &Path) -> Result<Self> {
        let img = image::open(path)
            .map_err(|e| RenderError::Image(format!("{}: {e}", path.display())))?
            .to_rgb8();
        Ok(Self {
            width: img.width(),
            height: img.height(),
            rgb: img.into_raw(),
        })
    }

    /// The pixel at column `x`, row `y`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Mean absolute difference per channel value (0-255) against an image of the same size.
    pub fn mean_abs_diff(&self, other: &Image) -> Option<f64> {
        if (self.width, self.height) != (other.width, other.height) {
            return None;
        }
        let sum: u64 = self
            .rgb
            .iter()
            .zip(&other.rgb)
            .map(|(a, b)| u64::from(a.abs_diff(*b)))
            .sum();
        Some(sum as f64 / self.rgb.len().max(1) as f64)
    }
}

/// Keeps the rows at and below the horizon.
pub fn crop_below_horizon(frame: &Image, cam: &CameraConfig) -> Image {
    let top = cam.horizon_row().min(frame.height.saturating_sub(1));
    let start = (top * frame.width * 3) as usize;
    Image {
        width: frame.width,
        height: frame.height - top,
        rgb: frame.rgb[start..].to_vec(),
    }
}

/// Resizes with a triangle (bilinear, widened when shrinking) filter.
pub fn resize(img: &Image, width: u32, height: u32) -> Image {
    let src = image::RgbImage::from_raw(img.width, img.height, img.rgb.clone())
        .expect("consistent image");
    let out = image::imageops::resize(&src, width, height, image::imageops::FilterType::Triangle);
    Image {
        width,
        height,
        rgb: out.into_raw(),
    }
}

/// The thesis's pipeline on a full frame: crop above the horizon, resize to the model input.
pub fn preprocess(frame: &Image, cam: &CameraConfig) -> Image {
    resize(
        &crop_below_horizon(frame, cam),
        cam.input_width,
        cam.input_height,
    )
}

/// Averages `k x k` blocks (the direct path's anti-aliasing).
pub fn box_downsample(img: &Image, k: u32) -> Image {
    if k <= 1 {
        return img.clone();
    }
    let (w, h) = (img.width / k, img.height / k);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    let area = k * k;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 3];
            for dy in 0..k {
                let row = ((y * k + dy) * img.width + x * k) as usize * 3;
                for px in img.rgb[row..row + k as usize * 3].chunks_exact(3) {
                    for (a, v) in acc.iter_mut().zip(px) {
                        *a += u32::from(*v);
                    }
                }
            }
            for a in acc {
                rgb.push(((a + area / 2) / area) as u8);
            }
        }
    }
    Image {
        width: w,
        height: h,
        rgb,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_downsample_averages_blocks() {
        let img = Image {
            width: 2,
            height: 2,
            rgb: vec![0, 0, 0, 100, 100, 100, 200, 200, 200, 101, 101, 101],
        };
        let d = box_downsample(&img, 2);
        assert_eq!((d.width, d.height), (1, 1));
        assert_eq!(d.rgb, vec![100, 100, 100]);
    }

    #[test]
    fn crop_keeps_rows_from_the_horizon_down() {
        let cam = CameraConfig::default();
        let frame = Image {
            width: 800,
            height: 600,
            rgb: (0..600u32)
                .flat_map(|y| std::iter::repeat_n((y % 256) as u8, 800 * 3))
                .collect(),
        };
        let c = crop_below_horizon(&frame, &cam);
        assert_eq!(c.height, 600 - cam.horizon_row());
        assert_eq!(c.pixel(0, 0)[0], (cam.horizon_row() % 256) as u8);
        let p = preprocess(&frame, &cam);
        assert_eq!((p.width, p.height), (200, 66));
    }
}
