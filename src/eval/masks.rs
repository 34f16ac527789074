//! Mask recall (paper Fig. 7): the field is rendered from each eval view, each pixel shows the
//! first surface point along its ray from where the ray reaches opacity 0.5 (`shown_points`),
//! and an instance's mask is the pixels showing its points. A ground-truth object counts as
//! detected in a view when some instance's mask has IoU > 0.75 with its instance-image mask.
//! Recall is over (view, object) pairs where the object covers at least `MIN_GT_PIXELS` pixels.
//!
//! The masks come from the field, not from splatting the points (`splat_points`, before
//! 2026-12-22): the points are one shell of voxels, and where a sharp fit leaves it a voxel
//! thin, splats of 1.5 voxels left gaps through which the points behind showed. With the same
//! instances, INGRID's mask recall on noisy stacked_cups fitted for 6,000 steps was 0.667
//! splatted and is 0.909 rendered.

use glam::Vec3;
use serde::Serialize;

use super::GeometryEvalError;
use crate::base::camera::Camera;
use crate::cluster::spatial::NearestPoints;
use crate::data::{Dataset, Frame, Split};
use crate::field::grid::DenseGrid;
use crate::field::kernels::raymarch::{MarchSettings, RayMarcher};
use crate::field::points::SurfacePoints;
use crate::field::ray::GpuRay;
use crate::field::train::training_rays::frame_rays;
use crate::field::{FieldError, GeometryField};
use crate::gpu::GpuContext;

pub const MASK_IOU_THRESHOLD: f32 = 0.75;
/// Objects smaller than this in a view (about 0.1% of a 256 x 256 image) are not counted.
pub const MIN_GT_PIXELS: usize = 64;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MaskRecall {
    /// `None` when no (view, object) pair was counted.
    pub recall: Option<f32>,
    pub detected: usize,
    /// (view, object) pairs counted.
    pub total: usize,
    /// Mean over counted pairs of the best instance mask IoU.
    pub mean_best_iou: Option<f32>,
}

/// The points splatted into `camera`'s image as squares of 1.5 voxel footprints, each pixel
/// the index of the nearest (u32::MAX where none): a picture of the point cloud (the
/// inspector). Mask recall renders the field instead (`rendered_mask_views`).
pub fn splat_points(camera: &Camera, points: &SurfacePoints) -> Vec<u32> {
    let k = camera.intrinsics;
    let (w, h) = (k.w as usize, k.h as usize);
    let mut depth = vec![f32::INFINITY; w * h];
    let mut front = vec![u32::MAX; w * h];
    for (i, &p) in points.positions.iter().enumerate() {
        let (u, v, z) = camera.project(p);
        if z.is_nan() || z <= 1e-4 || !u.is_finite() || !v.is_finite() {
            continue;
        }
        let r = (0.75 * points.voxel_size * k.fl_x / z).max(0.5);
        let x0 = (u - r).floor().max(0.0) as usize;
        let y0 = (v - r).floor().max(0.0) as usize;
        let x1 = ((u + r).ceil() as usize).min(w);
        let y1 = ((v + r).ceil() as usize).min(h);
        for y in y0..y1 {
            for x in x0..x1 {
                let j = y * w + x;
                if z < depth[j] {
                    depth[j] = z;
                    front[j] = i as u32;
                }
            }
        }
    }
    front
}

/// A pixel shows the first surface point along its ray within this many voxels of it...
pub const SHOWN_POINT_RADIUS_VOXELS: f32 = 1.0;
/// ...searched from this many voxels in front of where the ray reaches opacity 0.5...
pub const SHOWN_POINT_FRONT_VOXELS: f32 = 2.0;
/// ...to this many behind it: the points sit on the alpha-0.9 shell (`points::POINTS_ALPHA`),
/// behind the fog a fit leaves over its surfaces, which reaches 4-6 voxels on a noisy
/// 1,000-step fit of single_mug.
pub const SHOWN_POINT_BEHIND_VOXELS: f32 = 8.0;

/// One eval view of mask recall: its instance image and the surface point each pixel shows.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskView {
    pub truth: Vec<u16>,
    /// The point a pixel shows (u32::MAX: none).
    pub front: Vec<u32>,
}

/// For each pixel's surface hit and ray direction (`None` where its ray never reaches opacity
/// 0.5), the first point along the ray, in half-voxel steps from `SHOWN_POINT_FRONT_VOXELS`
/// in front of the hit to `SHOWN_POINT_BEHIND_VOXELS` behind it, that lies within
/// `SHOWN_POINT_RADIUS_VOXELS` of the step (u32::MAX where none).
pub fn shown_points(points: &SurfacePoints, hits: &[Option<(Vec3, Vec3)>]) -> Vec<u32> {
    use rayon::prelude::*;
    let v = points.voxel_size;
    let index = NearestPoints::new(&points.positions, SHOWN_POINT_RADIUS_VOXELS * v, |_| true);
    let steps = (2.0 * (SHOWN_POINT_FRONT_VOXELS + SHOWN_POINT_BEHIND_VOXELS)) as u32 + 1;
    let along = |k: u32| v * (0.5 * k as f32 - SHOWN_POINT_FRONT_VOXELS);
    hits.par_iter()
        .map(|h| {
            h.and_then(|(p, d)| (0..steps).find_map(|k| index.nearest(p + d * along(k))))
                .unwrap_or(u32::MAX)
        })
        .collect()
}

/// The surface point each pixel of `frame` shows when the field whose raw density grid is
/// `density` is rendered (the GPU ray marcher): `shown_points` of the rays' surface hits.
pub fn rendered_front(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    density: &DenseGrid,
    march: &MarchSettings,
    frame: &Frame,
    points: &SurfacePoints,
) -> Result<Vec<u32>, FieldError> {
    let pixels = frame_rays(frame);
    let rays: Vec<GpuRay> = pixels.iter().map(|(o, d, _)| GpuRay::new(*o, *d)).collect();
    let marched = marcher.march(ctx, density, None, &rays, march)?;
    let hits: Vec<Option<(Vec3, Vec3)>> = marched
        .results
        .iter()
        .zip(&pixels)
        .map(|(r, (o, d, _))| (r.median_depth > 0.0).then(|| (*o + r.median_depth * *d, *d)))
        .collect();
    Ok(shown_points(points, &hits))
}

/// The eval views of `data` that have instance images, each with `rendered_front` of `field`.
pub fn rendered_mask_views(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    data: &Dataset,
    field: &GeometryField,
    march: &MarchSettings,
    points: &SurfacePoints,
) -> Result<Vec<MaskView>, GeometryEvalError> {
    let density = field.density_grid();
    let mut views = Vec::new();
    for frame in data.frames_in(Split::Eval) {
        let Some(truth) = data.load_instance(frame)? else {
            continue;
        };
        let front = rendered_front(ctx, marcher, &density, march, frame, points)?;
        views.push(MaskView { truth, front });
    }
    Ok(views)
}

/// For each ground-truth object of a view covering at least `MIN_GT_PIXELS` pixels (ids 1..
/// of `truth`, in order), the best IoU of an instance's mask with it. `front[j]` is the point
/// a pixel shows (u32::MAX: none) and `owners[p]` the instances holding point `p`.
pub fn best_mask_ious(
    front: &[u32],
    truth: &[u16],
    owners: &[Vec<u32>],
    instances: usize,
) -> Vec<f32> {
    let objects = truth.iter().copied().max().unwrap_or(0) as usize + 1;
    let mut gt_count = vec![0usize; objects];
    let mut pred_count = vec![0usize; instances];
    let mut inter = vec![0usize; instances * objects];
    for (&p, &g) in front.iter().zip(truth) {
        gt_count[g as usize] += 1;
        if p == u32::MAX {
            continue;
        }
        for &k in &owners[p as usize] {
            pred_count[k as usize] += 1;
            inter[k as usize * objects + g as usize] += 1;
        }
    }
    (1..objects)
        .filter(|&g| gt_count[g] >= MIN_GT_PIXELS)
        .map(|g| {
            (0..instances)
                .map(|k| {
                    let i = inter[k * objects + g];
                    i as f32 / (pred_count[k] + gt_count[g] - i).max(1) as f32
                })
                .fold(0.0f32, f32::max)
        })
        .collect()
}

/// Mask recall of `instances` (each a list of indices into the `point_count` points) over
/// `views` (`rendered_mask_views`).
pub fn mask_recall(views: &[MaskView], point_count: usize, instances: &[Vec<u32>]) -> MaskRecall {
    let mut owners: Vec<Vec<u32>> = vec![Vec::new(); point_count];
    for (k, members) in instances.iter().enumerate() {
        for &i in members {
            owners[i as usize].push(k as u32);
        }
    }
    let mut out = MaskRecall::default();
    let mut iou_sum = 0.0f32;
    for view in views {
        for best in best_mask_ious(&view.front, &view.truth, &owners, instances.len()) {
            out.total += 1;
            out.detected += (best > MASK_IOU_THRESHOLD) as usize;
            iou_sum += best;
        }
    }
    if out.total > 0 {
        out.recall = Some(out.detected as f32 / out.total as f32);
        out.mean_best_iou = Some(iou_sum / out.total as f32);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pixel_shows_the_first_point_along_its_ray_behind_its_hit() {
        let v = 0.005;
        let down = Vec3::new(0.0, 0.0, -1.0);
        let points = SurfacePoints::bare(
            vec![
                Vec3::ZERO,                    // 0: the surface under the first hit
                Vec3::new(0.0, 0.0, -0.02),    // 1: 4 voxels further down
                Vec3::new(0.1, 0.0, 0.0),      // 2: 1.5 voxels off the third ray
                Vec3::new(0.1075, 0.0, -0.03), // 3: on the third ray, 6 voxels behind its hit
                Vec3::new(0.2, 0.0, -0.0475),  // 4: 9.5 voxels behind the fourth hit
                Vec3::new(0.3, 0.0, 0.0045),   // 5: just in front of the fifth hit
            ],
            v,
        );
        let hits = [
            Some((Vec3::new(0.0, 0.0, 0.01), down)), // fog 2 voxels above point 0
            None,                                    // never reaches opacity 0.5
            Some((Vec3::new(0.1075, 0.0, 0.0), down)),
            Some((Vec3::new(0.2, 0.0, 0.0), down)),
            Some((Vec3::new(0.3, 0.0, 0.0), down)),
        ];
        // 0 before 1 (nearer the camera); 3, not 2 (off the ray); 4 past the search; 5 in front
        assert_eq!(
            shown_points(&points, &hits),
            vec![0, u32::MAX, 3, u32::MAX, 5]
        );
    }

    #[test]
    fn mask_recall_counts_the_pairs_above_the_threshold() {
        // 16 x 16: object 1 the left half (128 px); point 0 shows on the left half in the first
        // view (IoU 1) and everywhere in the second (IoU 128 / 256)
        let truth: Vec<u16> = (0..256).map(|j| u16::from(j % 16 < 8)).collect();
        let left = truth.iter().map(|&t| if t == 1 { 0 } else { u32::MAX });
        let views = [
            MaskView {
                truth: truth.clone(),
                front: left.collect(),
            },
            MaskView {
                truth,
                front: vec![0; 256],
            },
        ];
        let m = mask_recall(&views, 2, &[vec![0], vec![1]]);
        assert_eq!((m.detected, m.total, m.recall), (1, 2, Some(0.5)));
        assert!((m.mean_best_iou.unwrap() - 0.75).abs() < 1e-6);
        // nothing counted: no figure, not 0
        let none = mask_recall(&[], 2, &[vec![0]]);
        assert_eq!((none.recall, none.mean_best_iou), (None, None));
    }

    #[test]
    fn mask_ious_of_a_hand_built_view() {
        // 16 x 16 pixels: object 1 the left half (128 px), object 2 the top right quarter
        // (64 px), object 3 a single pixel (below MIN_GT_PIXELS, not counted)
        let (w, h) = (16usize, 16usize);
        let mut truth = vec![0u16; w * h];
        for y in 0..h {
            for x in 0..w {
                truth[y * w + x] = if x < 8 {
                    1
                } else if y < 8 {
                    2
                } else {
                    0
                };
            }
        }
        truth[15 * w + 15] = 3;
        // points: 0 shows in the left half's top 12 rows (96 px), 1 in its bottom 4 rows and
        // in the whole right half; instance 0 = {0}, instance 1 = {1}, instance 2 = {0, 1}
        let mut front = vec![u32::MAX; w * h];
        for y in 0..h {
            for x in 0..w {
                front[y * w + x] = if x < 8 && y < 12 { 0 } else { 1 };
            }
        }
        let owners = vec![vec![0, 2], vec![1, 2]];
        let best = best_mask_ious(&front, &truth, &owners, 3);
        assert_eq!(best.len(), 2);
        // object 1: instance 0 covers 96 of its 128 px and nothing else: 96 / 128 = 0.75;
        // instance 2 covers all 256 px: 128 / 256 = 0.5; instance 1: 32 / (160 + 128 - 32)
        assert!((best[0] - 0.75).abs() < 1e-6, "{best:?}");
        // object 2: instance 1 (160 px) holds its 64: 64 / 160 = 0.4
        assert!((best[1] - 0.4).abs() < 1e-6, "{best:?}");
    }
}
