//! A contact sheet of one frame: RGB, normals and the three mask levels side by side.

use std::path::Path;

use image::{Rgb, RgbImage};

use super::{DataError, Dataset, Frame};

/// A stable, distinct colour per label (0 = black).
pub fn label_color(label: u32) -> [u8; 3] {
    if label == 0 {
        return [0, 0, 0];
    }
    let h = (label as f32 * 0.618_034).fract();
    let (r, g, b) = hsv(h, 0.65, 0.95);
    [r, g, b]
}

fn hsv(h: f32, s: f32, v: f32) -> (u8, u8, u8) {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match i as i32 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    ((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}

/// RGB | normals | coarse | mid | fine, one frame wide each.
pub fn contact_sheet(data: &Dataset, frame: &Frame) -> Result<RgbImage, DataError> {
    let images = data.load_images(frame)?;
    let (w, h) = (frame.camera.intrinsics.w, frame.camera.intrinsics.h);
    let mut sheet = RgbImage::new(5 * w, h);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let n = images.normal[i];
            let normal = if n == glam::Vec3::ZERO {
                [0; 3]
            } else {
                ((n + 1.0) * 127.5).to_array().map(|c| c as u8)
            };
            let tiles = [
                images.rgb[i],
                normal,
                label_color(images.masks[0][i] as u32),
                label_color(images.masks[1][i] as u32),
                label_color(images.masks[2][i] as u32),
            ];
            for (k, c) in tiles.iter().enumerate() {
                sheet.put_pixel(k as u32 * w + x, y, Rgb(*c));
            }
        }
    }
    Ok(sheet)
}

pub fn write_contact_sheet(data: &Dataset, frame: &Frame, out: &Path) -> Result<(), DataError> {
    let sheet = contact_sheet(data, frame)?;
    let tmp = out.with_extension("partial.png");
    sheet
        .save(&tmp)
        .map_err(|e| DataError::new(out, "--out", e.to_string()))?;
    std::fs::rename(&tmp, out).map_err(|e| DataError::new(out, "--out", e.to_string()))
}
