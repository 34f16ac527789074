//! The JSON side of the dataset format. Field names are a public contract: add, never rename.

use serde::{Deserialize, Serialize};

/// `transforms.json`. Intrinsics may sit at the top level or in each frame (per-frame wins).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TransformsJson {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_model: Option<String>,
    /// Intrinsics shared by all frames.
    #[serde(flatten)]
    pub intrinsics: IntrinsicsJson,
    pub frames: Vec<FrameJson>,
    pub ingrid: IngridMeta,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrameJson {
    /// RGB image.
    pub file_path: String,
    /// 4x4 camera-to-world, OpenGL camera axes, metres, rows as in nerfstudio.
    pub transform_matrix: [[f32; 4]; 4],
    /// Camera-frame normals, (n + 1) / 2 in 8- or 16-bit RGB; all-zero pixels are unknown.
    pub normal_path: String,
    pub mask_paths: MaskPaths,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_file_path: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance_path: Option<String>,
    pub split: Split,
    /// This frame's own intrinsics; each given key overrides the top level's.
    #[serde(flatten)]
    pub intrinsics: IntrinsicsJson,
}

/// Pinhole intrinsics as written: any key may be missing here and given elsewhere.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct IntrinsicsJson {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fl_x: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fl_y: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h: Option<u32>,
    /// nerfstudio's lens distortion (OPENCV: k1, k2, p1, p2; OPENCV_FISHEYE: k1..k4). Only
    /// zeros are accepted: the cameras are pinholes, so distorted images must be undistorted
    /// first (`Dataset::open` refuses them rather than fit them wrongly).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k2: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k3: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k4: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p1: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p2: Option<f32>,
}

impl IntrinsicsJson {
    /// The first distortion coefficient that is given and not zero, as (key, value).
    pub fn distortion(&self) -> Option<(&'static str, f32)> {
        [
            ("k1", self.k1),
            ("k2", self.k2),
            ("k3", self.k3),
            ("k4", self.k4),
            ("p1", self.p1),
            ("p2", self.p2),
        ]
        .into_iter()
        .find_map(|(key, v)| v.filter(|v| *v != 0.0).map(|v| (key, v)))
    }
}

/// The `camera_model` values a dataset may give: pinholes (OPENCV with zero distortion is one).
pub const PINHOLE_MODELS: [&str; 2] = ["PINHOLE", "OPENCV"];

/// 16-bit grayscale label images, 0 = unlabelled, labels per view.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MaskPaths {
    pub coarse: String,
    pub mid: String,
    pub fine: String,
}

impl MaskPaths {
    pub fn levels(&self) -> [(&'static str, &str); 3] {
        [
            ("coarse", &self.coarse),
            ("mid", &self.mid),
            ("fine", &self.fine),
        ]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Eval,
}

/// The `ingrid` object at the top level of transforms.json.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IngridMeta {
    /// Box the fields are fitted in, metres, world frame (+Z up, table at z = 0).
    pub workspace_min: [f32; 3],
    pub workspace_max: [f32; 3],
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gt_objects: Vec<GtObject>,
    /// Where the dataset came from (scene name, generator settings), free-form.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<serde_json::Value>,
}

/// A ground-truth object (synthetic scenes, or annotated captures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtObject {
    /// The id used in instance images.
    pub id: u16,
    pub name: String,
    pub bbox_min: [f32; 3],
    pub bbox_max: [f32; 3],
    /// World position of the object frame, metres.
    pub position: [f32; 3],
    /// World orientation of the object frame, quaternion [x, y, z, w].
    pub orientation: [f32; 4],
}
