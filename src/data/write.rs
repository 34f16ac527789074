//! Writing a dataset atomically: everything goes into a hidden sibling folder that is renamed
//! onto the target only once complete, so a failure never leaves a half-written dataset.

use std::path::{Path, PathBuf};

use glam::Vec3;
use image::{ImageBuffer, Luma, Rgb};

use super::{DataError, TransformsJson};

#[derive(Debug)]
pub struct DatasetWriter {
    target: PathBuf,
    staging: tempfile::TempDir,
}

impl DatasetWriter {
    /// Refuses a non-empty `target` unless `overwrite`.
    pub fn create(target: &Path, overwrite: bool) -> Result<Self, DataError> {
        let occupied = target.exists()
            && (!target.is_dir()
                || std::fs::read_dir(target)
                    .map(|mut d| d.next().is_some())
                    .unwrap_or(true));
        if occupied && !overwrite {
            return Err(DataError::new(
                target,
                "--out",
                "exists and is not empty (pass --overwrite to replace it)",
            ));
        }
        let name = target
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("dataset");
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent)
            .map_err(|e| DataError::new(&parent, "--out", e.to_string()))?;
        let staging = tempfile::Builder::new()
            .prefix(&format!(".{name}.partial-"))
            .tempdir_in(&parent)
            .map_err(|e| {
                DataError::new(
                    &parent,
                    "--out",
                    format!("cannot create a staging folder: {e}"),
                )
            })?;
        Ok(Self {
            target: target.to_path_buf(),
            staging,
        })
    }

    fn path(&self, rel: &str) -> Result<PathBuf, DataError> {
        let path = self.staging.path().join(rel);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| DataError::new(dir, rel, e.to_string()))?;
        }
        Ok(path)
    }

    fn save<P, C>(&self, rel: &str, image: ImageBuffer<P, C>) -> Result<(), DataError>
    where
        P: image::PixelWithColorType,
        [P::Subpixel]: image::EncodableLayout,
        C: std::ops::Deref<Target = [P::Subpixel]>,
    {
        let path = self.path(rel)?;
        image
            .save(&path)
            .map_err(|e| DataError::new(&path, rel, e.to_string()))
    }

    pub fn write_rgb(&self, rel: &str, w: u32, h: u32, rgb: &[[u8; 3]]) -> Result<(), DataError> {
        let raw: Vec<u8> = rgb.iter().flatten().copied().collect();
        self.save::<Rgb<u8>, _>(rel, image_from(rel, w, h, raw)?)
    }

    /// Camera-frame unit normals as 16-bit RGB (n + 1) / 2; zero vectors stay all-zero (unknown).
    pub fn write_normals(
        &self,
        rel: &str,
        w: u32,
        h: u32,
        normals: &[Vec3],
    ) -> Result<(), DataError> {
        let raw: Vec<u16> = normals
            .iter()
            .flat_map(|n| {
                if *n == Vec3::ZERO {
                    [0; 3]
                } else {
                    n.to_array().map(|c| {
                        (((c + 1.0) * 0.5).clamp(0.0, 1.0) * 65535.0)
                            .round()
                            .max(1.0) as u16
                    })
                }
            })
            .collect();
        self.save::<Rgb<u16>, _>(rel, image_from(rel, w, h, raw)?)
    }

    /// A 16-bit grayscale image: labels, ids, or depth in millimetres.
    pub fn write_u16(&self, rel: &str, w: u32, h: u32, values: &[u16]) -> Result<(), DataError> {
        self.save::<Luma<u16>, _>(rel, image_from(rel, w, h, values.to_vec())?)
    }

    pub fn write_transforms(&self, transforms: &TransformsJson) -> Result<(), DataError> {
        let path = self.path("transforms.json")?;
        let text = serde_json::to_string_pretty(transforms)
            .map_err(|e| DataError::new(&path, "transforms", e.to_string()))?;
        std::fs::write(&path, text).map_err(|e| DataError::new(&path, "transforms", e.to_string()))
    }

    /// Moves the finished dataset onto the target (replacing an old one when overwriting).
    pub fn finish(self) -> Result<PathBuf, DataError> {
        let staged = self.staging.keep();
        let fail = |e: std::io::Error| DataError::new(&self.target, "--out", e.to_string());
        if self.target.exists() {
            let trash = staged.with_extension("old");
            std::fs::rename(&self.target, &trash).map_err(fail)?;
            std::fs::rename(&staged, &self.target).map_err(fail)?;
            let _ = std::fs::remove_dir_all(&trash);
        } else {
            std::fs::rename(&staged, &self.target).map_err(fail)?;
        }
        Ok(self.target)
    }
}

fn image_from<P: image::Pixel>(
    rel: &str,
    w: u32,
    h: u32,
    raw: Vec<P::Subpixel>,
) -> Result<ImageBuffer<P, Vec<P::Subpixel>>, DataError> {
    ImageBuffer::from_raw(w, h, raw)
        .ok_or_else(|| DataError::new(rel, "pixels", format!("buffer does not match {w} x {h}")))
}
