//! A nerfstudio capture's transforms.json (as `ns-process-data` writes it): cameras, lens
//! models and poses, in the capture's own frame and units.

use std::path::{Path, PathBuf};

use glam::Mat4;
use serde::Deserialize;

use super::lens::Lens;
use crate::base::Intrinsics;
use crate::data::format::IntrinsicsJson;
use crate::data::read::rigid_pose;
use crate::data::{DataError, Split};

#[derive(Debug, Deserialize)]
struct CaptureJson {
    #[serde(default)]
    camera_model: Option<String>,
    #[serde(flatten)]
    intrinsics: IntrinsicsJson,
    frames: Vec<CaptureFrameJson>,
    /// nerfstudio: the sparse points of the reconstruction (`sparse_pc.ply`).
    #[serde(default)]
    ply_file_path: Option<String>,
    /// nerfstudio: depth image units to capture units (default 1e-3: millimetres).
    #[serde(default)]
    depth_unit_scale_factor: Option<f32>,
}

#[derive(Debug, Deserialize)]
struct CaptureFrameJson {
    file_path: String,
    transform_matrix: [[f32; 4]; 4],
    #[serde(flatten)]
    intrinsics: IntrinsicsJson,
    #[serde(default)]
    depth_file_path: Option<String>,
    /// The project's own keys, carried through when a capture has them (ground-truth object
    /// ids for evaluation, and the split).
    #[serde(default)]
    instance_path: Option<String>,
    #[serde(default)]
    split: Option<Split>,
}

/// One frame of a capture, paths resolved against the capture folder.
#[derive(Debug, Clone)]
pub struct CaptureFrame {
    pub image: PathBuf,
    pub world_from_camera: Mat4,
    pub camera: Intrinsics,
    pub lens: Lens,
    pub depth: Option<PathBuf>,
    pub instance: Option<PathBuf>,
    pub split: Option<Split>,
}

pub struct Capture {
    pub json: PathBuf,
    pub camera_model: String,
    pub frames: Vec<CaptureFrame>,
    pub sparse_points: Option<PathBuf>,
    pub depth_unit: f32,
}

/// Reads `dir/transforms.json`; every error names the file and the field.
pub fn read_capture(dir: &Path) -> Result<Capture, DataError> {
    let json = dir.join("transforms.json");
    let capture: CaptureJson = crate::input::read_json(&json)
        .map_err(|e| DataError::new(&json, "(json)", e.to_string()))?;
    let model = capture.camera_model.as_deref().unwrap_or("PINHOLE");
    if capture.frames.is_empty() {
        return Err(DataError::new(&json, "frames", "no frame"));
    }
    let mut frames = Vec::with_capacity(capture.frames.len());
    for (i, f) in capture.frames.iter().enumerate() {
        let field = |key: &str| format!("frames[{i}].{key}");
        let own = &f.intrinsics;
        let top = &capture.intrinsics;
        let need = |v: Option<f32>, key: &str| {
            v.filter(|v| v.is_finite() && *v > 0.0).ok_or_else(|| {
                DataError::new(
                    &json,
                    field(key),
                    "missing or not positive (top level or frame)",
                )
            })
        };
        let fl_x = need(own.fl_x.or(top.fl_x), "fl_x")?;
        let w = need(own.w.or(top.w).map(|v| v as f32), "w")? as u32;
        let h = need(own.h.or(top.h).map(|v| v as f32), "h")? as u32;
        let camera = Intrinsics {
            fl_x,
            fl_y: need(own.fl_y.or(top.fl_y).or(Some(fl_x)), "fl_y")?,
            cx: need(own.cx.or(top.cx), "cx")?,
            cy: need(own.cy.or(top.cy), "cy")?,
            w,
            h,
        };
        let k = |key: fn(&IntrinsicsJson) -> Option<f32>| key(own).or(key(top)).unwrap_or(0.0);
        let lens = match model {
            "PINHOLE" | "SIMPLE_PINHOLE" => Lens::Pinhole,
            "OPENCV" => Lens::OpenCv {
                k: [k(|j| j.k1), k(|j| j.k2), k(|j| j.k3)],
                p: [k(|j| j.p1), k(|j| j.p2)],
            },
            "OPENCV_FISHEYE" => Lens::Fisheye {
                k: [k(|j| j.k1), k(|j| j.k2), k(|j| j.k3), k(|j| j.k4)],
            },
            other => {
                return Err(DataError::new(
                    &json,
                    "camera_model",
                    format!(
                        "`{other}` cannot be undistorted onto a pinhole here (PINHOLE, \
                         SIMPLE_PINHOLE, OPENCV and OPENCV_FISHEYE can)"
                    ),
                ));
            }
        };
        if lens == Lens::Pinhole
            && let Some((key, v)) = own.distortion().or(top.distortion())
        {
            return Err(DataError::new(
                &json,
                field(key),
                format!("{key} = {v} with camera_model {model}: which lens is it?"),
            ));
        }
        let world_from_camera = rigid_pose(&f.transform_matrix)
            .map_err(|e| DataError::new(&json, field("transform_matrix"), e))?;
        let inside = |rel: &str| dir.join(rel);
        frames.push(CaptureFrame {
            image: inside(&f.file_path),
            world_from_camera,
            camera,
            lens,
            depth: f.depth_file_path.as_deref().map(inside),
            instance: f.instance_path.as_deref().map(inside),
            split: f.split,
        });
    }
    let depth_unit = capture.depth_unit_scale_factor.unwrap_or(1e-3);
    if !(depth_unit.is_finite() && depth_unit > 0.0) {
        return Err(DataError::new(
            &json,
            "depth_unit_scale_factor",
            "must be positive",
        ));
    }
    Ok(Capture {
        json: json.clone(),
        camera_model: model.to_string(),
        frames,
        sparse_points: capture.ply_file_path.as_deref().map(|p| dir.join(p)),
        depth_unit,
    })
}
