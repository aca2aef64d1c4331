//! One way to put a plotters drawing into a file: PNG or SVG by the extension, written
//! atomically. A macro because the drawing code is generic over the backend.

use std::path::Path;

use crate::error::{ReportError, Result};
use crate::fsutil::write_atomic;

/// A drawing error naming the file.
pub(crate) fn draw_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Encodes an RGB buffer of `size` as PNG into `out`.
pub(crate) fn write_png(out: &Path, size: (u32, u32), rgb: Vec<u8>) -> Result<()> {
    let img = image::RgbImage::from_raw(size.0, size.1, rgb)
        .ok_or_else(|| draw_err(out, "image buffer has the wrong size"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| draw_err(out, e))?;
    write_atomic(out, &png)
}

/// `write_canvas!(out, (w, h), |root| draw(&root, ...))`: runs the drawing on a bitmap
/// (`.png`) or SVG (`.svg`) drawing area named `root` and writes `out` atomically; any
/// other extension is [`ReportError::Format`].
macro_rules! write_canvas {
    ($out:expr, $size:expr, |$root:ident| $body:expr) => {{
        use plotters::prelude::{BitMapBackend, IntoDrawingArea, SVGBackend};
        let out: &std::path::Path = $out;
        let size: (u32, u32) = $size;
        let ext = out
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "png" => {
                let mut buf = vec![0u8; (size.0 * size.1 * 3) as usize];
                {
                    let $root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
                    $body.map_err(|e| crate::canvas::draw_err(out, e))?;
                    $root
                        .present()
                        .map_err(|e| crate::canvas::draw_err(out, e))?;
                }
                crate::canvas::write_png(out, size, buf)
            }
            "svg" => {
                let mut s = String::new();
                {
                    let $root = SVGBackend::with_string(&mut s, size).into_drawing_area();
                    $body.map_err(|e| crate::canvas::draw_err(out, e))?;
                    $root
                        .present()
                        .map_err(|e| crate::canvas::draw_err(out, e))?;
                }
                crate::fsutil::write_atomic(out, s.as_bytes())
            }
            _ => Err(crate::error::ReportError::Format {
                path: out.to_path_buf(),
            }),
        }
    }};
}
