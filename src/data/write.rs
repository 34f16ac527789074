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

/// The file in every folder the writer creates: `--overwrite` replaces only folders that hold
/// it, so it never deletes a folder the project did not write.
pub const OUTPUT_MARKER: &str = ".ingrid-output";

/// What folders written before the marker existed hold: a dataset's entries, or render-field's
/// frames; `--overwrite` replaces such a folder when it holds nothing else.
const LEGACY_DATASET_ENTRIES: [&str; 6] = [
    "transforms.json",
    "images",
    "depth",
    "normals",
    "masks",
    "instances",
];

impl DatasetWriter {
    /// Refuses a non-empty `target` unless `overwrite`, and with it refuses one the project did
    /// not write (no `OUTPUT_MARKER`, or anything beside a dataset's or render-field's files).
    pub fn create(target: &Path, overwrite: bool) -> Result<Self, DataError> {
        let occupied = target.exists()
            && (!target.is_dir()
                || std::fs::read_dir(target)
                    .map(|mut d| d.next().is_some())
                    .unwrap_or(true));
        if occupied && !overwrite {
            let again = crate::base::Remedy::Overwrite("replace it".into());
            return Err(
                DataError::new(target, "--out", "exists and is not empty").with_remedy(again)
            );
        }
        if occupied {
            written_by_the_project(target)?;
        }
        Self::staged(target)
    }

    /// A folder the project names inside its own run folder (`RUN/visibility/`,
    /// `RUN/report/`): replaced whatever it holds.
    pub fn replace_own(target: &Path) -> Result<Self, DataError> {
        Self::staged(target)
    }

    fn staged(target: &Path) -> Result<Self, DataError> {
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
        let marker = staging.path().join(OUTPUT_MARKER);
        std::fs::write(
            &marker,
            "written by ingrid; --overwrite may replace this folder\n",
        )
        .map_err(|e| DataError::new(&marker, "--out", e.to_string()))?;
        Ok(Self {
            target: target.to_path_buf(),
            staging,
        })
    }

    /// The folder being written (to validate it before `finish`).
    pub fn staged_dir(&self) -> &Path {
        self.staging.path()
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

    /// Any other file of the folder (a plot, a note), as given.
    pub fn write_bytes(&self, rel: &str, bytes: &[u8]) -> Result<(), DataError> {
        let path = self.path(rel)?;
        std::fs::write(&path, bytes).map_err(|e| DataError::new(&path, rel, e.to_string()))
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

/// Ok when `target` is a folder the project wrote: it holds `OUTPUT_MARKER`, or (written
/// before the marker) only a dataset's or render-field's entries.
fn written_by_the_project(target: &Path) -> Result<(), DataError> {
    let refuse = |why: String| {
        Err(DataError::new(
            target,
            "--out",
            format!(
                "{why}; only folders that ingrid wrote are replaced (move it away or choose another --out)"
            ),
        ))
    };
    if !target.is_dir() {
        return refuse("is not a folder".into());
    }
    if target.join(OUTPUT_MARKER).is_file() {
        return Ok(());
    }
    let entries =
        std::fs::read_dir(target).map_err(|e| DataError::new(target, "--out", e.to_string()))?;
    for entry in entries {
        let entry = entry.map_err(|e| DataError::new(target, "--out", e.to_string()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let frame_png = name.starts_with("frame_") && name.ends_with(".png");
        if !LEGACY_DATASET_ENTRIES.contains(&name.as_str()) && !frame_png {
            return refuse(format!("holds `{name}`, which ingrid did not write"));
        }
    }
    Ok(())
}

/// Refuses an output folder that is or holds one of `inputs` (`(flag, path)`): replacing it
/// would delete what the command reads (a folder inside an input, `RUN/renders`, is fine).
pub fn check_not_an_input(out: &Path, inputs: &[(&str, &Path)]) -> Result<(), DataError> {
    let out_abs = resolved(out);
    for (flag, input) in inputs {
        let input_abs = resolved(input);
        if input_abs.starts_with(&out_abs) {
            return Err(DataError::new(
                out,
                "--out",
                format!(
                    "overlaps {flag} {}: the output would replace what the command reads",
                    input.display()
                ),
            ));
        }
    }
    Ok(())
}

/// `p` made absolute with its links resolved, as far as it exists (the rest appended).
fn resolved(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    match (p.parent(), p.file_name()) {
        (Some(parent), Some(name)) if !parent.as_os_str().is_empty() => resolved(parent).join(name),
        _ => std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()),
    }
}
