//! `import`: a real capture brought into the dataset format (docs/real-data.md). A nerfstudio
//! capture (`ns-process-data`'s transforms.json, any of its pinhole or OpenCV lenses), SAM's
//! automatic masks per image and normal images in, a dataset folder out: images, masks and
//! normals undistorted onto pinholes, the world levelled with the table plane at z = 0 and
//! scaled to metres, the masks flattened into coarse / mid / fine with the table unlabelled.

pub mod capture;
pub mod export;
pub mod lens;
pub mod sam;
pub mod table;

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};
use rayon::prelude::*;
use serde_json::json;

use self::capture::{CaptureFrame, read_capture};
use self::lens::UndistortMap;
use self::table::{Levelling, Plane, dominant_plane, look_at_point, read_ply_points};
use super::format::{FrameJson, IngridMeta, IntrinsicsJson, MaskPaths, Split, TransformsJson};
use super::read::{open_image, pose_rows};
use super::{DataError, Dataset, DatasetWriter};

/// The axes of the normal images' camera frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NormalFrame {
    /// +X right, +Y up, +Z towards the viewer (nerfstudio's cameras; the dataset's own).
    Opengl,
    /// +X right, +Y down, +Z away from the viewer (OpenCV's cameras).
    Opencv,
}

#[derive(Debug, Clone)]
pub struct ImportSettings {
    /// The nerfstudio capture folder (its transforms.json and images).
    pub capture: PathBuf,
    /// SAM's output: a folder per image, named after the image's file stem.
    pub sam: PathBuf,
    /// A normal image per image, `STEM.png`, encoded (n + 1) / 2.
    pub normals: PathBuf,
    pub normal_frame: NormalFrame,
    /// Metres per capture unit (1 for a metric capture).
    pub scale: f32,
    /// The table plane in capture coordinates (n . p = d), instead of finding it in the
    /// capture's sparse points.
    pub table_plane: Option<Plane>,
    /// Inlier distance of the table plane fit, metres.
    pub plane_tolerance_m: f32,
    /// Workspace edges, metres, centred under where the cameras look, from the table up.
    pub workspace_size: Vec3,
    /// A SAM mask over this fraction of the image is the table (left unlabelled).
    pub table_area: f32,
    /// Every Nth frame becomes an eval frame (0: none; a frame's own `split` wins).
    pub eval_every: usize,
}

impl ImportSettings {
    /// The first setting out of range, named by its flag (`--workspace-size`).
    pub fn check(&self) -> Result<(), DataError> {
        let positive = |v: f32| v.is_finite() && v > 0.0;
        let bad = |flag: &str, message: &str| Err(DataError::new(&self.capture, flag, message));
        if !positive(self.scale) {
            return bad("--scale", "must be a positive number");
        }
        if !self.workspace_size.to_array().into_iter().all(positive) {
            return bad(
                "--workspace-size",
                "must be three positive lengths in metres",
            );
        }
        if !(positive(self.table_area) && self.table_area <= 1.0) {
            return bad("--table-area", "must lie in (0, 1]");
        }
        if !positive(self.plane_tolerance_m) {
            return bad("--plane-tolerance", "must be a positive distance in metres");
        }
        Ok(())
    }
}

/// What an import did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImportSummary {
    pub out: PathBuf,
    pub frames: usize,
    pub camera_model: String,
    /// The largest zoom of a frame's focal lengths that left its undistorted image no
    /// unknown pixel (1: none needed).
    pub focal_scale: f32,
    /// Fraction of the sparse points on the table plane (None when the plane was given).
    pub table_inliers: Option<f32>,
    pub masks_per_frame: f32,
}

/// Imports the capture into `out` (atomically; an existing dataset only with `overwrite`);
/// `progress(done, total)` after each frame (frames are imported in parallel).
pub fn import(
    s: &ImportSettings,
    out: &Path,
    overwrite: bool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<ImportSummary, DataError> {
    s.check()?;
    let inputs = [
        ("--capture", &s.capture),
        ("--sam", &s.sam),
        ("--normals", &s.normals),
    ];
    let inputs = inputs.map(|(flag, path)| (flag, path.as_path()));
    super::write::check_not_an_input(out, &inputs)?;
    let capture = read_capture(&s.capture)?;
    let poses: Vec<Mat4> = capture.frames.iter().map(|f| f.world_from_camera).collect();
    let cameras_at = poses.iter().map(|p| p.w_axis.truncate()).sum::<Vec3>() / poses.len() as f32;
    let (plane, inliers) = match s.table_plane {
        Some(p) => (p, None),
        None => {
            let Some(ply) = &capture.sparse_points else {
                return Err(DataError::new(
                    &capture.json,
                    "ply_file_path",
                    "no sparse points to find the table in: give --table-plane A,B,C,D",
                ));
            };
            let points = read_ply_points(ply)?;
            let tolerance = s.plane_tolerance_m / s.scale;
            let plane = dominant_plane(&points, tolerance, cameras_at).ok_or_else(|| {
                DataError::new(
                    ply,
                    "(points)",
                    format!(
                        "no plane holds a tenth of the {} points within {} m: give \
                         --table-plane A,B,C,D or a larger --plane-tolerance",
                        points.len(),
                        s.plane_tolerance_m
                    ),
                )
            })?;
            let on = points
                .iter()
                .filter(|p| plane.distance(**p).abs() <= tolerance);
            (plane, Some(on.count() as f32 / points.len() as f32))
        }
    };
    // where the cameras look, else (axes all parallel) above their mean position
    let look_at = look_at_point(&poses).unwrap_or(cameras_at);
    let level = Levelling::new(&plane, look_at, s.scale);
    let half = s.workspace_size * 0.5;
    let workspace = (
        Vec3::new(-half.x, -half.y, 0.0),
        Vec3::new(half.x, half.y, s.workspace_size.z),
    );
    let writer = DatasetWriter::create(out, overwrite)?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = capture.frames.len();
    let written: Vec<(FrameJson, f32, usize)> = capture
        .frames
        .par_iter()
        .enumerate()
        .map(|(i, f)| {
            let frame = import_frame(s, &capture, &writer, &level, i, f)?;
            progress(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                total,
            );
            Ok(frame)
        })
        .collect::<Result<_, DataError>>()?;
    let focal_scale = written.iter().map(|w| w.1).fold(1.0, f32::max);
    let masks = written.iter().map(|w| w.2).sum::<usize>() as f32 / written.len() as f32;
    let transforms = TransformsJson {
        camera_model: Some("PINHOLE".into()),
        intrinsics: IntrinsicsJson::default(),
        frames: written.into_iter().map(|w| w.0).collect(),
        ingrid: IngridMeta {
            workspace_min: workspace.0.to_array(),
            workspace_max: workspace.1.to_array(),
            gt_objects: Vec::new(),
            source: Some(json!({
                "generator": "ingrid-gpu import",
                "capture": s.capture,
                "camera_model": capture.camera_model,
                "focal_scale": focal_scale,
                "scale_m_per_unit": s.scale,
                "table_plane": {"normal": plane.normal.to_array(), "d": plane.d},
                "table_plane_given": s.table_plane.is_some(),
                "levelling": {"rotation_xyzw": level.rotation.to_array(),
                              "translation": level.translation.to_array()},
                "normal_frame": s.normal_frame,
                "table_area": s.table_area,
            })),
        },
    };
    writer.write_transforms(&transforms)?;
    // the folder is a valid dataset before it takes the target's place
    Dataset::open(writer.staged_dir())?;
    let out = writer.finish()?;
    Ok(ImportSummary {
        out,
        frames: transforms.frames.len(),
        camera_model: capture.camera_model,
        focal_scale,
        table_inliers: inliers,
        masks_per_frame: masks,
    })
}

/// Writes frame `i`'s images; returns its transforms.json entry, its focal scale and how many
/// SAM masks it had.
fn import_frame(
    s: &ImportSettings,
    capture: &capture::Capture,
    writer: &DatasetWriter,
    level: &Levelling,
    i: usize,
    f: &CaptureFrame,
) -> Result<(FrameJson, f32, usize), DataError> {
    let (w, h) = (f.camera.w, f.camera.h);
    // the image first: its size checks the camera's before anything of that size is made
    let rgb = read_rgb(&f.image, w, h)?;
    let map = UndistortMap::to_covered_pinhole(&f.camera, &f.lens).ok_or_else(|| {
        DataError::new(
            &capture.json,
            format!("frames[{i}]"),
            "the lens is too strong to undistort onto a pinhole without unknown pixels",
        )
    })?;
    let stem = f
        .image
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let normal_path = s.normals.join(format!("{stem}.png"));
    let normals = read_normals(&normal_path, w, h, s.normal_frame)?;
    let sam_masks = sam::read_masks(&s.sam.join(&stem), w, h)?;
    let levels = sam::flatten(&sam_masks, w, h, s.table_area);
    let name = format!("frame_{i:04}");
    let p = map.pinhole;
    writer.write_rgb(
        &format!("images/{name}.png"),
        p.w,
        p.h,
        &map.bilinear(&rgb, w, h),
    )?;
    let normal_rel = format!("normals/{name}.png");
    writer.write_normals(&normal_rel, p.w, p.h, &map.nearest(&normals, w, Vec3::ZERO))?;
    let level_names = ["coarse", "mid", "fine"];
    for (labels, l) in levels.iter().zip(level_names) {
        let rel = format!("masks/{l}/{name}.png");
        writer.write_u16(&rel, p.w, p.h, &map.nearest(labels, w, 0))?;
    }
    let depth_file_path = match &f.depth {
        Some(path) => {
            // depth units -> capture units -> metres -> millimetres
            let to_mm = capture.depth_unit * s.scale * 1000.0;
            let depth: Vec<u16> = read_gray16(path, w, h)?
                .iter()
                .map(|&d| (d as f32 * to_mm).round().min(u16::MAX as f32) as u16)
                .collect();
            let rel = format!("depth/{name}.png");
            writer.write_u16(&rel, p.w, p.h, &map.nearest(&depth, w, 0))?;
            Some(rel)
        }
        None => None,
    };
    let instance_path = match &f.instance {
        Some(path) => {
            let ids = read_gray16(path, w, h)?;
            let rel = format!("instances/{name}.png");
            writer.write_u16(&rel, p.w, p.h, &map.nearest(&ids, w, 0))?;
            Some(rel)
        }
        None => None,
    };
    let eval = s.eval_every > 0 && i % s.eval_every == s.eval_every - 1;
    let split = f
        .split
        .unwrap_or(if eval { Split::Eval } else { Split::Train });
    let frame = FrameJson {
        file_path: format!("images/{name}.png"),
        transform_matrix: pose_rows(&level.pose(&f.world_from_camera)),
        normal_path: normal_rel,
        mask_paths: MaskPaths {
            coarse: format!("masks/coarse/{name}.png"),
            mid: format!("masks/mid/{name}.png"),
            fine: format!("masks/fine/{name}.png"),
        },
        depth_file_path,
        instance_path,
        split,
        intrinsics: IntrinsicsJson {
            fl_x: Some(p.fl_x),
            fl_y: Some(p.fl_y),
            cx: Some(p.cx),
            cy: Some(p.cy),
            w: Some(p.w),
            h: Some(p.h),
            ..Default::default()
        },
    };
    Ok((frame, p.fl_x / f.camera.fl_x, sam_masks.len()))
}

fn read_rgb(path: &Path, w: u32, h: u32) -> Result<Vec<[u8; 3]>, DataError> {
    let img = open_image(path, w, h)?;
    Ok(img.to_rgb8().pixels().map(|p| p.0).collect())
}

fn read_gray16(path: &Path, w: u32, h: u32) -> Result<Vec<u16>, DataError> {
    Ok(open_image(path, w, h)?.to_luma16().into_raw())
}

/// Unit normals in the dataset's (OpenGL) camera frame; all-zero pixels stay unknown.
fn read_normals(path: &Path, w: u32, h: u32, frame: NormalFrame) -> Result<Vec<Vec3>, DataError> {
    let flip = match frame {
        NormalFrame::Opengl => Vec3::ONE,
        NormalFrame::Opencv => Vec3::new(1.0, -1.0, -1.0),
    };
    let normals = super::read::read_normals(path, w, h, "(normal image)")?;
    Ok(normals.into_iter().map(|n| n * flip).collect())
}
