//! Pictures of a fitted field from dataset cameras: depth, opacity, normals and each feature
//! level as PCA colour, rendered with the ray marcher.
//!
//! Normals are composited from the decoded per-voxel normal grid (2 sigmoid(k) - 1, then
//! trilinear), a close stand-in for decoding at each sample; features are composited as in
//! training.

use glam::{Mat3, Vec3};

use super::FieldError;
use super::feature_step::FeatureField;
use super::geometry_step::GeometryField;
use super::grid::DenseGrid;
use super::ray::GpuRay;
use super::raymarch::{MarchSettings, RayMarcher};
use super::training_rays::frame_rays;
use crate::data::Frame;
use crate::gpu::GpuContext;

/// One frame's pictures, row-major RGB. Depth, normals and features are shown where the
/// rendered opacity exceeds 0.5 (black elsewhere); opacity everywhere.
pub struct FieldPictures {
    pub width: u32,
    pub height: u32,
    /// (name, pixels): depth, opacity, normal, then coarse, mid, fine when features exist.
    pub images: Vec<(&'static str, Vec<[u8; 3]>)>,
    /// Planar depth in millimetres where the opacity exceeds 0.5, else 0: the dataset's own
    /// depth format, for comparing with ground truth.
    pub depth_mm: Vec<u16>,
}

pub fn render_frame(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    field: &GeometryField,
    features: Option<&FeatureField>,
    march: &MarchSettings,
    frame: &Frame,
) -> Result<FieldPictures, FieldError> {
    let g = field.grid;
    let v = g.voxel_count();
    let density = field.density_grid();
    let sigmoid = |x: f32| 1.0 / (1.0 + (-x).exp());
    let normals = DenseGrid {
        params: g,
        channels: 3,
        data: field.values[v..]
            .iter()
            .map(|&k| 2.0 * sigmoid(k) - 1.0)
            .collect(),
    };
    let pixels = frame_rays(frame);
    let rays: Vec<GpuRay> = pixels.iter().map(|(o, d, _)| GpuRay::new(*o, *d)).collect();
    let out = marcher.march(ctx, &density, Some(&normals), &rays, march)?;
    let camera_from_world = Mat3::from_mat4(frame.camera.world_from_camera).transpose();
    let depth: Vec<f32> = out
        .results
        .iter()
        .zip(&pixels)
        .map(|(r, p)| r.depth / r.opacity.max(1e-6) * p.2)
        .collect();
    let (near, far) = depth
        .iter()
        .zip(&out.results)
        .filter(|(_, r)| r.opacity > 0.5)
        .fold((f32::MAX, 0.0f32), |(lo, hi), (d, _)| {
            (lo.min(*d), hi.max(*d))
        });
    let depth_mm = depth
        .iter()
        .zip(&out.results)
        .map(|(d, r)| {
            if r.opacity > 0.5 {
                (d * 1000.0).round().clamp(0.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    let grey = |x: f32| [(x.clamp(0.0, 1.0) * 255.0) as u8; 3];
    let mut images = vec![
        (
            "depth",
            out.results
                .iter()
                .zip(&depth)
                .map(|(r, d)| {
                    if r.opacity > 0.5 {
                        grey(1.0 - (d - near) / (far - near).max(1e-6))
                    } else {
                        [0; 3]
                    }
                })
                .collect(),
        ),
        (
            "opacity",
            out.results.iter().map(|r| grey(r.opacity)).collect(),
        ),
        (
            "normal",
            out.values
                .chunks_exact(3)
                .zip(&out.results)
                .map(|(n, r)| {
                    if r.opacity <= 0.5 {
                        return [0; 3];
                    }
                    let n = (camera_from_world * Vec3::from_slice(n)).normalize_or_zero();
                    ((n + 1.0) * 127.5).to_array().map(|c| c as u8)
                })
                .collect(),
        ),
    ];
    if let Some(f) = features {
        for (level, name) in ["coarse", "mid", "fine"].into_iter().enumerate() {
            let values = f.level_grid(level);
            let rendered = marcher.march(ctx, &density, Some(&values), &rays, march)?;
            let opaque: Vec<bool> = rendered.results.iter().map(|r| r.opacity > 0.5).collect();
            images.push((name, pca_colours(&rendered.values, f.dim, &opaque)));
        }
    }
    Ok(FieldPictures {
        width: frame.camera.intrinsics.w,
        height: frame.camera.intrinsics.h,
        images,
        depth_mm,
    })
}

/// Projects `dim`-channel vectors on their top three principal axes (over the `keep` pixels)
/// and maps each to [0, 255]; other pixels are black.
fn pca_colours(values: &[f32], dim: usize, keep: &[bool]) -> Vec<[u8; 3]> {
    let rows: Vec<&[f32]> = values.chunks_exact(dim).collect();
    let kept: Vec<&[f32]> = rows
        .iter()
        .zip(keep)
        .filter(|(_, k)| **k)
        .map(|(r, _)| *r)
        .collect();
    if kept.is_empty() {
        return vec![[0; 3]; rows.len()];
    }
    let mean: Vec<f32> = (0..dim)
        .map(|c| kept.iter().map(|r| r[c]).sum::<f32>() / kept.len() as f32)
        .collect();
    let mut cov = vec![0.0f32; dim * dim];
    for r in &kept {
        for a in 0..dim {
            for b in 0..dim {
                cov[a * dim + b] += (r[a] - mean[a]) * (r[b] - mean[b]);
            }
        }
    }
    // Top three eigenvectors by power iteration with deflation.
    let mut axes: Vec<Vec<f32>> = Vec::new();
    for k in 0..3.min(dim) {
        let mut x: Vec<f32> = (0..dim).map(|c| if c == k { 1.0 } else { 0.1 }).collect();
        for _ in 0..100 {
            let mut y: Vec<f32> = (0..dim)
                .map(|a| (0..dim).map(|b| cov[a * dim + b] * x[b]).sum())
                .collect();
            for axis in &axes {
                let d: f32 = y.iter().zip(axis).map(|(a, b)| a * b).sum();
                y.iter_mut().zip(axis).for_each(|(a, b)| *a -= d * b);
            }
            let n = y.iter().map(|a| a * a).sum::<f32>().sqrt().max(1e-12);
            x = y.iter().map(|a| a / n).collect();
        }
        axes.push(x);
    }
    let project = |r: &[f32]| -> Vec<f32> {
        axes.iter()
            .map(|a| {
                a.iter()
                    .zip(r)
                    .zip(&mean)
                    .map(|((a, x), m)| a * (x - m))
                    .sum()
            })
            .collect()
    };
    let projected: Vec<Vec<f32>> = kept.iter().map(|r| project(r)).collect();
    let range: Vec<(f32, f32)> = (0..axes.len())
        .map(|k| {
            projected.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
                (lo.min(p[k]), hi.max(p[k]))
            })
        })
        .collect();
    rows.iter()
        .zip(keep)
        .map(|(r, k)| {
            if !k {
                return [0; 3];
            }
            let p = project(r);
            std::array::from_fn(|c| {
                p.get(c).map_or(0, |x| {
                    (((x - range[c].0) / (range[c].1 - range[c].0).max(1e-12)) * 255.0) as u8
                })
            })
        })
        .collect()
}
