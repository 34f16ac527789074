//! Mask recall (paper Fig. 7): each instance's surface points are splatted into the eval views
//! with a depth test against all surface points (a pixel shows the nearest point; splats are
//! squares of 1.5 voxel footprints), and a ground-truth object counts as detected in a view
//! when some instance's mask has IoU > 0.75 with its instance-image mask. Recall is over
//! (view, object) pairs where the object covers at least `MIN_GT_PIXELS` pixels.

use serde::Serialize;

use crate::base::camera::Camera;
use crate::data::{DataError, Dataset, Split};
use crate::field::points::SurfacePoints;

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

/// Index of the nearest surface point per pixel (u32::MAX where none).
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

/// Mask recall of `instances` (each a list of point indices) over the dataset's eval frames
/// that have instance images.
pub fn mask_recall(
    data: &Dataset,
    points: &SurfacePoints,
    instances: &[Vec<u32>],
) -> Result<MaskRecall, DataError> {
    let mut owners: Vec<Vec<u32>> = vec![Vec::new(); points.positions.len()];
    for (k, members) in instances.iter().enumerate() {
        for &i in members {
            owners[i as usize].push(k as u32);
        }
    }
    let mut out = MaskRecall::default();
    let mut iou_sum = 0.0f32;
    for frame in data.frames_in(Split::Eval) {
        let Some(truth) = data.load_instance(frame)? else {
            continue;
        };
        let front = splat_points(&frame.camera, points);
        for best in best_mask_ious(&front, &truth, &owners, instances.len()) {
            out.total += 1;
            out.detected += (best > MASK_IOU_THRESHOLD) as usize;
            iou_sum += best;
        }
    }
    if out.total > 0 {
        out.recall = Some(out.detected as f32 / out.total as f32);
        out.mean_best_iou = Some(iou_sum / out.total as f32);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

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
