//! Opening and validating a dataset. `Dataset::open` checks the JSON (intrinsics, rigid finite
//! poses, paths that stay inside the folder, files that exist); `load_images` checks each image
//! (size against w/h, bit depth).

use std::path::{Component, Path, PathBuf};

use glam::{Mat3, Mat4, Vec3};
use image::{ColorType, DynamicImage};

use super::{DataError, GtObject, Split, TransformsJson};
use crate::base::camera::{Camera, Intrinsics};
use crate::base::is_box;

#[derive(Debug, Clone)]
pub struct Frame {
    pub index: usize,
    pub split: Split,
    pub camera: Camera,
    pub rgb: PathBuf,
    pub normal: PathBuf,
    /// coarse, mid, fine.
    pub masks: [PathBuf; 3],
    pub depth: Option<PathBuf>,
    pub instance: Option<PathBuf>,
}

#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub workspace_min: Vec3,
    pub workspace_max: Vec3,
    pub gt_objects: Vec<GtObject>,
    pub frames: Vec<Frame>,
    pub meta: TransformsJson,
    /// FNV-1a (64 bits, hex) of transforms.json as read: what a run records of the dataset it
    /// was fitted on, so that a later stage given another dataset refuses it.
    pub fingerprint: String,
}

/// FNV-1a, 64 bits, as 16 hex digits: enough to tell two datasets' transforms.json apart (not
/// a defence against forgery).
pub fn fingerprint(bytes: &[u8]) -> String {
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("{hash:016x}")
}

/// One frame's pixels, row-major from the top-left.
#[derive(Debug, Clone)]
pub struct FrameImages {
    pub rgb: Vec<[u8; 3]>,
    /// Camera-frame normals; zero where unknown.
    pub normal: Vec<Vec3>,
    /// coarse, mid, fine labels, 0 = unlabelled.
    pub masks: [Vec<u16>; 3],
    /// Planar depth in metres, 0 = no surface.
    pub depth: Option<Vec<f32>>,
    pub instance: Option<Vec<u16>>,
}

impl Dataset {
    pub fn open(dir: &Path) -> Result<Self, DataError> {
        let json_path = dir.join("transforms.json");
        let text = crate::input::read_to_string(&json_path)
            .map_err(|e| DataError::new(&json_path, "(file)", format!("cannot read: {e}")))?;
        let meta: TransformsJson = serde_json::from_str(&text).map_err(|e| {
            DataError::new(
                &json_path,
                format!("line {} column {}", e.line(), e.column()),
                e.to_string(),
            )
        })?;
        let root = dir
            .canonicalize()
            .map_err(|e| DataError::new(dir, "(folder)", e.to_string()))?;
        let bad = |field: String, message: String| DataError::new(&json_path, field, message);

        let ws_min = Vec3::from(meta.ingrid.workspace_min);
        let ws_max = Vec3::from(meta.ingrid.workspace_max);
        if !is_box(ws_min, ws_max) {
            return Err(bad(
                "ingrid.workspace_min/workspace_max".into(),
                "need finite min < max on every axis".into(),
            ));
        }
        if meta.frames.is_empty() {
            return Err(bad("frames".into(), "no frames".into()));
        }
        let undistort = "the cameras are pinholes: undistort the images first (nerfstudio's \
                         ns-process-data or COLMAP's image_undistorter write PINHOLE datasets)";
        if let Some(model) = meta.camera_model.as_deref()
            && !super::format::PINHOLE_MODELS.contains(&model)
        {
            return Err(bad(
                "camera_model".into(),
                format!("`{model}` is not supported; {undistort}"),
            ));
        }
        let distorted = std::iter::once(("".to_string(), &meta.intrinsics)).chain(
            meta.frames
                .iter()
                .enumerate()
                .map(|(i, f)| (format!("frames[{i}]."), &f.intrinsics)),
        );
        for (prefix, intrinsics) in distorted {
            if let Some((key, value)) = intrinsics.distortion() {
                return Err(bad(
                    format!("{prefix}{key}"),
                    format!("{value}: lens distortion is not modelled; {undistort}"),
                ));
            }
        }
        let mut frames = Vec::with_capacity(meta.frames.len());
        for (i, f) in meta.frames.iter().enumerate() {
            let field = |name: &str| format!("frames[{i}].{name}");
            let pick = |own: Option<f32>, top: Option<f32>, name: &str| {
                own.or(top)
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .ok_or_else(|| {
                        bad(
                            field(name),
                            "missing or not a positive number (here or at the top level)".into(),
                        )
                    })
            };
            let pick_u = |own: Option<u32>, top: Option<u32>, name: &str| {
                own.or(top).filter(|v| *v > 0).ok_or_else(|| {
                    bad(
                        field(name),
                        "missing or zero (here or at the top level)".into(),
                    )
                })
            };
            let (own, top) = (&f.intrinsics, &meta.intrinsics);
            let intrinsics = Intrinsics {
                fl_x: pick(own.fl_x, top.fl_x, "fl_x")?,
                fl_y: pick(own.fl_y.or(own.fl_x), top.fl_y.or(top.fl_x), "fl_y")?,
                cx: pick(own.cx, top.cx, "cx")?,
                cy: pick(own.cy, top.cy, "cy")?,
                w: pick_u(own.w, top.w, "w")?,
                h: pick_u(own.h, top.h, "h")?,
            };
            let world_from_camera =
                rigid_pose(&f.transform_matrix).map_err(|m| bad(field("transform_matrix"), m))?;
            let resolve =
                |name: &str, rel: &str| resolve_inside(&root, rel).map_err(|m| bad(field(name), m));
            let [coarse, mid, fine] = f
                .mask_paths
                .levels()
                .map(|(level, rel)| (level, rel.to_string()));
            frames.push(Frame {
                index: i,
                split: f.split,
                camera: Camera {
                    intrinsics,
                    world_from_camera,
                },
                rgb: resolve("file_path", &f.file_path)?,
                normal: resolve("normal_path", &f.normal_path)?,
                masks: [
                    resolve(&format!("mask_paths.{}", coarse.0), &coarse.1)?,
                    resolve(&format!("mask_paths.{}", mid.0), &mid.1)?,
                    resolve(&format!("mask_paths.{}", fine.0), &fine.1)?,
                ],
                depth: f
                    .depth_file_path
                    .as_deref()
                    .map(|p| resolve("depth_file_path", p))
                    .transpose()?,
                instance: f
                    .instance_path
                    .as_deref()
                    .map(|p| resolve("instance_path", p))
                    .transpose()?,
            });
        }
        Ok(Self {
            root,
            workspace_min: ws_min,
            workspace_max: ws_max,
            gt_objects: meta.ingrid.gt_objects.clone(),
            frames,
            meta,
            fingerprint: fingerprint(text.as_bytes()),
        })
    }

    pub fn frames_in(&self, split: Split) -> impl Iterator<Item = &Frame> {
        self.frames.iter().filter(move |f| f.split == split)
    }

    /// Loads and checks one mask level of `frame` (0 coarse, 1 mid, 2 fine): 0 = unlabelled.
    pub fn load_mask(&self, frame: &Frame, level: usize) -> Result<Vec<u16>, DataError> {
        gray16(frame, &frame.masks[level], MASK_FIELDS[level])
    }

    /// The ground-truth object ids of `frame`, when it has them (evaluation only).
    pub fn load_instance(&self, frame: &Frame) -> Result<Option<Vec<u16>>, DataError> {
        frame
            .instance
            .as_deref()
            .map(|p| gray16(frame, p, "instance_path"))
            .transpose()
    }

    /// The ground-truth planar depth of `frame` in metres (0 = no surface), when it has it.
    pub fn load_depth(&self, frame: &Frame) -> Result<Option<Vec<f32>>, DataError> {
        frame
            .depth
            .as_deref()
            .map(|p| {
                gray16(frame, p, "depth_file_path")
                    .map(|mm| mm.iter().map(|&d| d as f32 * 1e-3).collect())
            })
            .transpose()
    }

    /// Loads and checks every image of `frame`.
    pub fn load_images(&self, frame: &Frame) -> Result<FrameImages, DataError> {
        let (w, h) = (frame.camera.intrinsics.w, frame.camera.intrinsics.h);
        let rgb = open_image(&frame.rgb, w, h)?
            .to_rgb8()
            .pixels()
            .map(|p| p.0)
            .collect();
        let normal = read_normals(&frame.normal, w, h, "normal_path")?;
        let masks = [
            self.load_mask(frame, 0)?,
            self.load_mask(frame, 1)?,
            self.load_mask(frame, 2)?,
        ];
        let depth = self.load_depth(frame)?;
        let instance = self.load_instance(frame)?;
        Ok(FrameImages {
            rgb,
            normal,
            masks,
            depth,
            instance,
        })
    }
}

/// A normal image (8- or 16-bit RGB, (n + 1) / 2 per channel) as unit vectors; all-zero
/// pixels are unknown (zero vectors). `field` names it in errors.
pub(crate) fn read_normals(
    path: &Path,
    w: u32,
    h: u32,
    field: &str,
) -> Result<Vec<Vec3>, DataError> {
    let img = open_image(path, w, h)?;
    match img.color() {
        ColorType::Rgb8 | ColorType::Rgba8 | ColorType::Rgb16 | ColorType::Rgba16 => Ok(img
            .to_rgb16()
            .pixels()
            .map(|p| {
                if p.0 == [0; 3] {
                    Vec3::ZERO
                } else {
                    (Vec3::new(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32) / 65535.0 * 2.0 - 1.0)
                        .normalize_or_zero()
                }
            })
            .collect()),
        other => Err(wrong_depth(path, field, "8- or 16-bit RGB", other)),
    }
}

/// A 16-bit grayscale image of `frame`'s size (`field` names it in errors).
fn gray16(frame: &Frame, path: &Path, field: &str) -> Result<Vec<u16>, DataError> {
    let (w, h) = (frame.camera.intrinsics.w, frame.camera.intrinsics.h);
    match open_image(path, w, h)? {
        DynamicImage::ImageLuma16(img) => Ok(img.into_raw()),
        other => Err(wrong_depth(path, field, "16-bit grayscale", other.color())),
    }
}

/// The transforms.json field of each mask level, for errors.
const MASK_FIELDS: [&str; 3] = ["mask_paths.coarse", "mask_paths.mid", "mask_paths.fine"];

fn wrong_depth(path: &Path, field: &str, expected: &str, found: ColorType) -> DataError {
    DataError::new(
        path,
        field,
        format!("wrong pixel format: expected {expected}, found {found:?}"),
    )
}

/// The image at `path`, refused unless it is `w` x `h` (the size its camera gives).
pub(crate) fn open_image(path: &Path, w: u32, h: u32) -> Result<DynamicImage, DataError> {
    let img = image::open(path)
        .map_err(|e| DataError::new(path, "(image)", format!("cannot decode: {e}")))?;
    if (img.width(), img.height()) != (w, h) {
        return Err(DataError::new(
            path,
            "w/h",
            format!(
                "image is {} x {}, transforms.json says {w} x {h}",
                img.width(),
                img.height()
            ),
        ));
    }
    Ok(img)
}

/// A relative path inside `root` that exists; `..` that leaves the folder, absolute paths and
/// symlinks that point outside are refused.
fn resolve_inside(root: &Path, rel: &str) -> Result<PathBuf, String> {
    let p = Path::new(rel);
    if p.is_absolute()
        || p.components()
            .any(|c| matches!(c, Component::Prefix(_) | Component::RootDir))
    {
        return Err(format!(
            "`{rel}` is absolute; paths are relative to the dataset folder"
        ));
    }
    let full = root.join(p);
    let real = full.canonicalize().map_err(|e| format!("`{rel}`: {e}"))?;
    if !real.starts_with(root) {
        return Err(format!("`{rel}` leaves the dataset folder"));
    }
    Ok(real)
}

/// A finite rigid camera-to-world matrix (rows as in nerfstudio) as a glam matrix.
pub fn rigid_pose(rows: &[[f32; 4]; 4]) -> Result<Mat4, String> {
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err("non-finite entry".into());
    }
    if rows[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(format!("last row is {:?}, expected [0, 0, 0, 1]", rows[3]));
    }
    let m = Mat4::from_cols_array_2d(rows).transpose();
    let r = Mat3::from_mat4(m);
    let err = (r.transpose() * r - Mat3::IDENTITY)
        .to_cols_array()
        .iter()
        .fold(0.0f32, |a, v| a.max(v.abs()));
    if err > 1e-3 || r.determinant() < 0.0 {
        return Err(format!(
            "rotation is not orthonormal with det +1 (|R^T R - I| = {err:.2e}, det = {:.4})",
            r.determinant()
        ));
    }
    Ok(m)
}

/// The nerfstudio row layout of a camera-to-world matrix.
pub fn pose_rows(m: &Mat4) -> [[f32; 4]; 4] {
    m.transpose().to_cols_array_2d()
}

#[cfg(test)]
mod tests {
    use super::*;

    const IDENTITY: [[f32; 4]; 4] = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];

    #[test]
    fn rigid_pose_refuses_non_finite_scaled_and_mirrored_matrices() {
        assert!(rigid_pose(&IDENTITY).is_ok());
        let mut m = IDENTITY;
        m[1][3] = f32::NAN;
        assert!(rigid_pose(&m).unwrap_err().contains("non-finite"));
        let mut m = IDENTITY;
        m[2][2] = 1.01;
        assert!(rigid_pose(&m).unwrap_err().contains("orthonormal"));
        let mut m = IDENTITY;
        m[0][0] = -1.0;
        assert!(rigid_pose(&m).unwrap_err().contains("det"));
    }

    #[test]
    fn pose_rows_round_trip_in_nerfstudio_layout() {
        let mut rows = IDENTITY;
        rows[0][3] = 0.25; // translation x sits in the last column of the first row
        let m = rigid_pose(&rows).unwrap();
        assert_eq!(m.w_axis.x, 0.25);
        assert_eq!(pose_rows(&m), rows);
    }
}
