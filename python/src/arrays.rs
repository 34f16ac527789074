//! `write_dataset`: views held as numpy arrays (a robot's own capture loop) written as a
//! dataset folder (`ingrid::data::arrays`). `ingrid/__init__.py` checks the arrays' shapes
//! and passes each as little-endian bytes.

use std::path::PathBuf;

use glam::{Mat4, Vec3};
use ingrid::data::Split;
use ingrid::data::arrays::{DatasetArrays, FrameArrays, write_arrays};
use pyo3::prelude::*;

use super::{bad_argument, detached, fail};

fn u16_le(b: &[u8]) -> u16 {
    u16::from_le_bytes([b[0], b[1]])
}

fn f32_le(b: &[u8]) -> f32 {
    f32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// `bytes` split into `n` equal parts of `T`s, each read by `read` from `size` bytes, or an
/// error naming the array when they do not divide.
fn frames_of<T>(
    name: &str,
    bytes: &[u8],
    n: usize,
    size: usize,
    read: fn(&[u8]) -> T,
) -> PyResult<Vec<Vec<T>>> {
    if n == 0 || !bytes.len().is_multiple_of(n * size) {
        let message = format!("{} bytes do not split into {n} frames", bytes.len());
        return Err(bad_argument(name, message));
    }
    let part = bytes.len() / n;
    Ok(bytes
        .chunks_exact(part)
        .map(|p| p.chunks_exact(size).map(read).collect())
        .collect())
}

/// Writes the views as the dataset folder `out`. `rgb` is uint8 (N, H, W, 3); `normals`
/// float32 (N, H, W, 3), camera frame, OpenGL axes; `masks` uint16 (3, N, H, W), coarse, mid,
/// fine; `world_from_camera` (N, 4, 4) rows as nerfstudio writes them; `intrinsics` (N, 4)
/// fx, fy, cx, cy; `splits` "train" or "eval" per frame; `depth_mm` and `instance` uint16
/// (N, H, W) or None. Returns the folder written.
#[pyfunction]
#[pyo3(signature = (out, width, height, rgb, normals, masks, world_from_camera, intrinsics, splits, workspace_min, workspace_max, depth_mm=None, instance=None, source=None, overwrite=false))]
#[allow(clippy::too_many_arguments)]
pub fn write_dataset(
    py: Python<'_>,
    out: PathBuf,
    width: u32,
    height: u32,
    rgb: &[u8],
    normals: &[u8],
    masks: &[u8],
    world_from_camera: Vec<[[f32; 4]; 4]>,
    intrinsics: Vec<[f32; 4]>,
    splits: Vec<String>,
    workspace_min: [f32; 3],
    workspace_max: [f32; 3],
    depth_mm: Option<&[u8]>,
    instance: Option<&[u8]>,
    source: Option<&str>,
    overwrite: bool,
) -> PyResult<PathBuf> {
    let n = world_from_camera.len();
    if intrinsics.len() != n || splits.len() != n {
        return Err(bad_argument(
            "intrinsics",
            format!(
                "{} intrinsics and {} splits for {n} poses",
                intrinsics.len(),
                splits.len()
            ),
        ));
    }
    let rgb = frames_of("rgb", rgb, n, 1, |b| b[0])?;
    let normals = frames_of("normals", normals, n, 4, f32_le)?;
    let masks = frames_of("masks", masks, 3 * n, 2, u16_le)?;
    let optional = |name: &str, bytes: Option<&[u8]>| -> PyResult<Vec<Option<Vec<u16>>>> {
        Ok(match bytes {
            Some(b) => frames_of(name, b, n, 2, u16_le)?
                .into_iter()
                .map(Some)
                .collect(),
            None => vec![None; n],
        })
    };
    let depth = optional("depth_mm", depth_mm)?;
    let instance = optional("instance", instance)?;
    let source = source
        .map(serde_json::from_str)
        .transpose()
        .map_err(|e| bad_argument("source", e))?;
    let mut frames = Vec::with_capacity(n);
    for (i, ((((rgb, normals), depth_mm), instance), pose)) in rgb
        .into_iter()
        .zip(normals)
        .zip(depth)
        .zip(instance)
        .zip(&world_from_camera)
        .enumerate()
    {
        let split = match splits[i].as_str() {
            "train" => Split::Train,
            "eval" => Split::Eval,
            other => {
                return Err(bad_argument(
                    &format!("splits[{i}]"),
                    format!("{other:?}: expected \"train\" or \"eval\""),
                ));
            }
        };
        frames.push(FrameArrays {
            rgb,
            normals,
            masks: [0, 1, 2].map(|level| masks[level * n + i].clone()),
            world_from_camera: Mat4::from_cols_array_2d(pose).transpose(),
            intrinsics: intrinsics[i],
            split,
            depth_mm,
            instance,
        });
    }
    let arrays = DatasetArrays {
        width,
        height,
        frames,
        workspace_min: Vec3::from_array(workspace_min),
        workspace_max: Vec3::from_array(workspace_max),
        source,
    };
    detached(py, || write_arrays(&arrays, &out, overwrite).map_err(fail))
}
