//! Pictures of a fitted field from dataset cameras: depth, opacity, normals and each feature
//! level as PCA colour, rendered with the ray marcher.
//!
//! Normals are composited from the decoded per-voxel normal grid (2 sigmoid(k) - 1, then
//! trilinear), a close stand-in for decoding at each sample; features are composited as in
//! training.

use glam::{Mat3, Vec3};

use super::FeatureField;
use super::FieldError;
use super::GeometryField;
use super::grid::DenseGrid;
use super::kernels::raymarch::{MarchSettings, RayMarcher};
use super::ray::GpuRay;
use super::train::training_rays::frame_rays;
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

/// What the ray marcher gives of one frame, before colouring.
pub struct FieldRender {
    pub width: u32,
    pub height: u32,
    pub opacity: Vec<f32>,
    /// Planar depth, metres (meaningful where the opacity exceeds 0.5).
    pub depth_m: Vec<f32>,
    /// Camera-frame normals, unit or zero.
    pub normal: Vec<Vec3>,
    /// Per level (coarse, mid, fine) the composited `dim`-channel features, pixel-major.
    pub features: Vec<Vec<f32>>,
    pub dim: usize,
}

impl FieldRender {
    fn opaque(&self) -> impl Iterator<Item = bool> + Clone + '_ {
        self.opacity.iter().map(|&o| o > 0.5)
    }
}

/// The colour scales of a set of pictures: depth from `near` (white) to `far` (black), metres,
/// and one PCA basis per feature level, fitted over the opaque pixels of every frame at once,
/// so that a shade means the same depth and a colour the same feature in every picture.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Palette {
    /// None where no pixel of any frame is opaque.
    pub depth_near_m: Option<f32>,
    pub depth_far_m: Option<f32>,
    pub pca: Vec<Option<PcaBasis>>,
}

impl Palette {
    pub fn of(renders: &[FieldRender]) -> Self {
        let depths = renders.iter().flat_map(|r| {
            r.depth_m
                .iter()
                .zip(r.opaque())
                .filter(|p| p.1)
                .map(|p| *p.0)
        });
        let range = depths.fold(None, |r: Option<(f32, f32)>, d| {
            Some(r.map_or((d, d), |(lo, hi)| (lo.min(d), hi.max(d))))
        });
        let levels = renders.first().map_or(0, |r| r.features.len());
        let dim = renders.first().map_or(0, |r| r.dim);
        let pca = (0..levels)
            .map(|l| {
                let rows = renders.iter().flat_map(|r| {
                    r.features[l]
                        .chunks_exact(dim)
                        .zip(r.opaque())
                        .filter(|p| p.1)
                        .map(|p| p.0)
                });
                PcaBasis::fit(rows, dim)
            })
            .collect();
        Self {
            depth_near_m: range.map(|r| r.0),
            depth_far_m: range.map(|r| r.1),
            pca,
        }
    }

    /// Depth in metres on this palette's grey scale where `shown`, black elsewhere (also for
    /// a dataset's true depth beside a field's).
    pub fn depth_picture(&self, depth_m: &[f32], shown: &[bool]) -> Vec<[u8; 3]> {
        let (near, far) = (
            self.depth_near_m.unwrap_or(0.0),
            self.depth_far_m.unwrap_or(0.0),
        );
        let span = (far - near).max(1e-6);
        depth_m
            .iter()
            .zip(shown)
            .map(|(d, &o)| match o {
                true => [((1.0 - (d - near) / span).clamp(0.0, 1.0) * 255.0) as u8; 3],
                false => [0; 3],
            })
            .collect()
    }

    /// `render` coloured on this palette's scales.
    pub fn pictures(&self, render: &FieldRender) -> FieldPictures {
        let opaque: Vec<bool> = render.opaque().collect();
        let grey = |x: f32| [(x.clamp(0.0, 1.0) * 255.0) as u8; 3];
        let depth = self.depth_picture(&render.depth_m, &opaque);
        let normal = render
            .normal
            .iter()
            .zip(&opaque)
            .map(|(n, &o)| match o {
                true => ((*n + 1.0) * 127.5).to_array().map(|c| c as u8),
                false => [0; 3],
            })
            .collect();
        let mut images = vec![
            ("depth", depth),
            ("opacity", render.opacity.iter().map(|&o| grey(o)).collect()),
            ("normal", normal),
        ];
        let names = ["coarse", "mid", "fine"];
        for ((values, basis), name) in render.features.iter().zip(&self.pca).zip(names) {
            let colours = values
                .chunks_exact(render.dim)
                .zip(&opaque)
                .map(|(r, &o)| match (o, basis) {
                    (true, Some(b)) => b.colour(r),
                    _ => [0; 3],
                })
                .collect();
            images.push((name, colours));
        }
        let depth_mm = render
            .depth_m
            .iter()
            .zip(&opaque)
            .map(|(d, &o)| match o {
                true => (d * 1000.0).round().clamp(0.0, 65535.0) as u16,
                false => 0,
            })
            .collect();
        FieldPictures {
            width: render.width,
            height: render.height,
            images,
            depth_mm,
        }
    }
}

/// One frame's pictures on its own scales (a live view); a set of frames should share
/// `Palette::of` their renders instead.
pub fn render_frame(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    field: &GeometryField,
    features: Option<&FeatureField>,
    march: &MarchSettings,
    frame: &Frame,
) -> Result<FieldPictures, FieldError> {
    let render = render_field(ctx, marcher, field, features, march, frame)?;
    Ok(Palette::of(std::slice::from_ref(&render)).pictures(&render))
}

/// Marches `frame`'s pixels through `field`: opacity, depth, normals and features.
pub fn render_field(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    field: &GeometryField,
    features: Option<&FeatureField>,
    march: &MarchSettings,
    frame: &Frame,
) -> Result<FieldRender, FieldError> {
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
    let depth_m = out
        .results
        .iter()
        .zip(&pixels)
        .map(|(r, p)| r.depth / r.opacity.max(1e-6) * p.2)
        .collect();
    let normal = out
        .values
        .chunks_exact(3)
        .map(|n| (camera_from_world * Vec3::from_slice(n)).normalize_or_zero())
        .collect();
    let mut levels = Vec::new();
    if let Some(f) = features {
        for level in 0..3 {
            let values = f.level_grid(level);
            levels.push(
                marcher
                    .march(ctx, &density, Some(&values), &rays, march)?
                    .values,
            );
        }
    }
    Ok(FieldRender {
        width: frame.camera.intrinsics.w,
        height: frame.camera.intrinsics.h,
        opacity: out.results.iter().map(|r| r.opacity).collect(),
        depth_m,
        normal,
        features: levels,
        dim: features.map_or(0, |f| f.dim),
    })
}

/// The top three principal axes of a set of feature vectors, with the range of the
/// projections, as colours.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PcaBasis {
    pub mean: Vec<f32>,
    pub axes: Vec<Vec<f32>>,
    pub range: Vec<(f32, f32)>,
}

impl PcaBasis {
    /// `None` for no rows.
    pub fn fit<'a>(rows: impl Iterator<Item = &'a [f32]> + Clone, dim: usize) -> Option<Self> {
        let count = rows.clone().count();
        if count == 0 || dim == 0 {
            return None;
        }
        let mut mean = vec![0.0f32; dim];
        for r in rows.clone() {
            mean.iter_mut().zip(r).for_each(|(m, x)| *m += x);
        }
        mean.iter_mut().for_each(|m| *m /= count as f32);
        let mut cov = vec![0.0f32; dim * dim];
        for r in rows.clone() {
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
        let mut basis = Self {
            mean,
            axes,
            range: Vec::new(),
        };
        basis.range = vec![(f32::MAX, f32::MIN); basis.axes.len()];
        for r in rows {
            let p = basis.project(r);
            for (range, x) in basis.range.iter_mut().zip(p) {
                *range = (range.0.min(x), range.1.max(x));
            }
        }
        Some(basis)
    }

    fn project(&self, r: &[f32]) -> Vec<f32> {
        self.axes
            .iter()
            .map(|a| {
                a.iter()
                    .zip(r)
                    .zip(&self.mean)
                    .map(|((a, x), m)| a * (x - m))
                    .sum()
            })
            .collect()
    }

    /// The vector's first three projections, each mapped from its range to [0, 255].
    pub fn colour(&self, r: &[f32]) -> [u8; 3] {
        let p = self.project(r);
        std::array::from_fn(|c| {
            p.get(c).map_or(0, |x| {
                let (lo, hi) = self.range[c];
                ((x - lo) / (hi - lo).max(1e-12) * 255.0).clamp(0.0, 255.0) as u8
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn render(depth: &[f32], features: &[f32]) -> FieldRender {
        FieldRender {
            width: depth.len() as u32,
            height: 1,
            opacity: depth
                .iter()
                .map(|&d| if d > 0.0 { 1.0 } else { 0.0 })
                .collect(),
            depth_m: depth.to_vec(),
            normal: vec![Vec3::Z; depth.len()],
            features: vec![features.to_vec()],
            dim: 2,
        }
    }

    #[test]
    fn one_palette_gives_one_depth_and_feature_the_same_colour_in_every_frame() {
        let near = render(&[0.5, 0.6, 0.0], &[0.0, 0.0, 1.0, 1.0, 9.0, 9.0]);
        let far = render(&[0.6, 0.9, 0.7], &[1.0, 1.0, 2.0, 0.0, 0.5, 0.5]);
        let palette = Palette::of(&[near, far]);
        assert_eq!(
            (palette.depth_near_m, palette.depth_far_m),
            (Some(0.5), Some(0.9))
        );
        let [near, far] = [
            render(&[0.5, 0.6, 0.0], &[0.0, 0.0, 1.0, 1.0, 9.0, 9.0]),
            render(&[0.6, 0.9, 0.7], &[1.0, 1.0, 2.0, 0.0, 0.5, 0.5]),
        ]
        .map(|r| palette.pictures(&r));
        let depth = |p: &FieldPictures, i: usize| p.images[0].1[i];
        assert_eq!(depth(&near, 1), depth(&far, 0), "0.6 m is one grey");
        assert_eq!(depth(&near, 0), [255; 3]);
        assert_eq!(depth(&far, 1), [0; 3]);
        assert_eq!(depth(&near, 2), [0; 3], "not opaque: black");
        // the feature (1, 1) in the first frame and in the second is one colour
        let feature = |p: &FieldPictures, i: usize| p.images[3].1[i];
        assert_eq!(feature(&near, 1), feature(&far, 0));
        assert_eq!(near.depth_mm, vec![500, 600, 0]);
        // nothing opaque: no depth scale, no basis
        let empty = Palette::of(&[render(&[0.0], &[0.0, 0.0])]);
        assert_eq!((empty.depth_near_m, empty.depth_far_m), (None, None));
        assert!(empty.pca[0].is_none());
    }
}
