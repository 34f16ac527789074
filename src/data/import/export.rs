//! The inverse of `import`: a dataset written in the layouts of a real capture (a nerfstudio
//! capture in another frame and other units, with its sparse points; SAM's per-image mask
//! folders with each mask's level; normal images), to test a capture pipeline end to end on a
//! scene whose truth is known (the round trip of tests/import.rs and
//! examples/capture_round_trip.rs).

use std::path::Path;

use glam::{Mat4, Quat, Vec3};
use serde_json::json;

use crate::data::read::pose_rows;
use crate::data::{DataError, Dataset, Split};

/// The capture's frame: p_capture = (rotation p + translation) * units_per_metre.
#[derive(Debug, Clone, Copy)]
pub struct CaptureFrameOf {
    pub rotation: Quat,
    pub translation: Vec3,
    pub units_per_metre: f32,
}

impl CaptureFrameOf {
    /// A frame as COLMAP might choose one: tilted 20 degrees off the table's normal about a
    /// horizontal axis, shifted, and in units of 0.37 m.
    pub fn example() -> Self {
        Self {
            rotation: Quat::from_axis_angle(Vec3::new(1.0, 0.4, 0.0).normalize(), 0.35),
            translation: Vec3::new(0.7, -0.3, 1.1),
            units_per_metre: 1.0 / 0.37,
        }
    }

    pub fn point(&self, p: Vec3) -> Vec3 {
        (self.rotation * p + self.translation) * self.units_per_metre
    }
}

fn io(path: &Path, e: impl std::fmt::Display) -> DataError {
    DataError::new(path, "(export)", e.to_string())
}

fn copy(from: &Path, to: &Path) -> Result<(), DataError> {
    std::fs::copy(from, to).map(drop).map_err(|e| io(to, e))
}

/// Writes `dir/capture/` (transforms.json, images, depth in millimetres of capture units,
/// instances, sparse_pc.ply from the training views' depth), `dir/sam/STEM/` and
/// `dir/normals/STEM.png` for every frame of `data`.
pub fn export_capture(data: &Dataset, dir: &Path, to: &CaptureFrameOf) -> Result<(), DataError> {
    let capture = dir.join("capture");
    for sub in [
        "capture/images",
        "capture/depth",
        "capture/instances",
        "normals",
    ] {
        std::fs::create_dir_all(dir.join(sub)).map_err(|e| io(&dir.join(sub), e))?;
    }
    let mut frames = Vec::new();
    let mut sparse = Vec::new();
    for f in &data.frames {
        let stem = f
            .rgb
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| format!("frame_{}", f.index));
        let k = f.camera.intrinsics;
        copy(&f.rgb, &capture.join(format!("images/{stem}.png")))?;
        copy(&f.normal, &dir.join(format!("normals/{stem}.png")))?;
        let m = f.camera.world_from_camera;
        let (_, rotation, t) = m.to_scale_rotation_translation();
        let pose = Mat4::from_rotation_translation(to.rotation * rotation, to.point(t));
        let mut frame = json!({
            "file_path": format!("images/{stem}.png"),
            "transform_matrix": pose_rows(&pose),
            "split": f.split,
            "fl_x": k.fl_x, "fl_y": k.fl_y, "cx": k.cx, "cy": k.cy, "w": k.w, "h": k.h,
        });
        if let Some(instance) = &f.instance {
            let rel = format!("instances/{stem}.png");
            copy(instance, &capture.join(&rel))?;
            frame["instance_path"] = json!(rel);
        }
        if let Some(depth_path) = &f.depth {
            let depth = image::open(depth_path)
                .map_err(|e| io(depth_path, e))?
                .to_luma16();
            let mut scaled = depth.clone();
            for p in scaled.pixels_mut() {
                p.0[0] = (p.0[0] as f32 * to.units_per_metre).round().min(65535.0) as u16;
            }
            let rel = format!("depth/{stem}.png");
            scaled
                .save(capture.join(&rel))
                .map_err(|e| io(depth_path, e))?;
            frame["depth_file_path"] = json!(rel);
            // sparse points: every third pixel of the training views' depth
            for (i, d) in depth.pixels().enumerate().step_by(3) {
                if d.0[0] == 0 || f.split != Split::Train {
                    continue;
                }
                let (x, y) = ((i as u32 % k.w) as f32 + 0.5, (i as u32 / k.w) as f32 + 0.5);
                let ray = f.camera.camera_dir(x, y); // camera frame, z = -1: planar depth
                let mut p = m.transform_point3(ray * (d.0[0] as f32 / 1000.0));
                if p.z.abs() < 0.003 {
                    p.z = 0.0; // the table is flat: millimetre depth steps would tilt its fit
                }
                sparse.push(to.point(p));
            }
        }
        frames.push(frame);
        write_sam(data, f, &dir.join("sam").join(&stem))?;
    }
    let mut transforms = json!({
        "camera_model": "OPENCV", "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
        "depth_unit_scale_factor": 1e-3,
        "frames": frames,
    });
    if !sparse.is_empty() {
        let mut ply = format!(
            "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\n\
             property float y\nproperty float z\nend_header\n",
            sparse.len()
        )
        .into_bytes();
        ply.extend(
            sparse
                .iter()
                .flat_map(|p| p.to_array())
                .flat_map(f32::to_le_bytes),
        );
        let path = capture.join("sparse_pc.ply");
        std::fs::write(&path, ply).map_err(|e| io(&path, e))?;
        transforms["ply_file_path"] = json!("sparse_pc.ply");
    }
    let path = capture.join("transforms.json");
    let text = serde_json::to_string_pretty(&transforms).map_err(|e| io(&path, e))?;
    std::fs::write(&path, text).map_err(|e| io(&path, e))
}

/// Every region of every level of frame `f` as a binary mask, with its level.
fn write_sam(data: &Dataset, f: &crate::data::Frame, sam: &Path) -> Result<(), DataError> {
    let k = f.camera.intrinsics;
    std::fs::create_dir_all(sam).map_err(|e| io(sam, e))?;
    let mut csv = String::from("id,area,level\n");
    let mut id = 0;
    for (level, name) in ["coarse", "mid", "fine"].iter().enumerate() {
        let labels = data.load_mask(f, level)?;
        let mut regions: Vec<u16> = labels.iter().copied().filter(|&l| l > 0).collect();
        regions.sort_unstable();
        regions.dedup();
        for label in regions {
            let mask: Vec<u8> = labels.iter().map(|&l| 255 * (l == label) as u8).collect();
            let area = mask.iter().filter(|&&v| v > 0).count();
            let path = sam.join(format!("{id}.png"));
            image::GrayImage::from_raw(k.w, k.h, mask)
                .ok_or_else(|| io(&path, "mask size"))?
                .save(&path)
                .map_err(|e| io(&path, e))?;
            csv += &format!("{id},{area},{name}\n");
            id += 1;
        }
    }
    let path = sam.join("metadata.csv");
    std::fs::write(&path, csv).map_err(|e| io(&path, e))
}
