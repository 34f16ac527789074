//! Table I's geometry figures of a field on a dataset's eval views (rendered by the GPU ray
//! marcher): a scene-level BOP VSD, depth error and mask IoU.
//!
//! VSD (Hodan et al., as in the BOP benchmark) with `VSD_TAU_M` = 2 cm and `VSD_DELTA_M` =
//! 1.5 cm, over the scene's objects together: per view, the estimated visible mask is the
//! pixels with rendered opacity > 0.5 whose rendered depth is no more than delta behind the
//! true depth of whatever the pixel shows (table included); the true mask is the pixels of
//! ground-truth objects; the error is the fraction of their union not covered by both with a
//! depth difference below tau. `vsd_bop` is the mean over views (0 is perfect).
//!
//! The same march and tallies give `fit.json`'s figures (`EvalFigures`: mask IoU, depth L1
//! with the expected and the median depth), so the fit and `eval` cannot drift apart.

use serde::{Deserialize, Serialize};

use crate::data::{DataError, Dataset, Split};
use crate::field::FieldError;
use crate::field::GeometryField;
use crate::field::kernels::raymarch::{MarchSettings, RayMarcher};
use crate::field::ray::GpuRay;
use crate::field::train::training_rays::frame_rays;
use crate::gpu::GpuContext;

pub const VSD_TAU_M: f32 = 0.02;
pub const VSD_DELTA_M: f32 = 0.015;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GeometryScores {
    pub vsd_bop: f64,
    /// Mean |rendered - true planar depth| over ground-truth object pixels, metres.
    pub depth_l1_m: f64,
    pub mask_iou: f64,
    pub views: usize,
}

/// Object-only figures of a fit on its dataset's eval frames (`fit.json`'s `eval`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct EvalFigures {
    /// IoU of (rendered opacity > 0.5) against the union of ground-truth object pixels.
    /// None (null in fit.json) when no eval frame shows an object or is rendered opaque.
    pub mask_iou: Option<f64>,
    /// Mean |rendered planar depth - true depth| over ground-truth object pixels, metres;
    /// rendered depth = sum(w t) / opacity along the ray, converted to planar depth.
    /// None when no eval frame has a ground-truth object pixel with depth.
    pub depth_l1_m: Option<f64>,
    /// The same with the median depth (where the opacity reaches 0.5; the expected depth on
    /// rays that never reach it), which faint fog along the ray does not shift.
    pub depth_median_l1_m: Option<f64>,
    pub frames: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum GeometryEvalError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Field(#[from] FieldError),
}

/// The counts one eval view adds to the scores.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameTally {
    /// Pixels predicted and true, predicted or true (mask IoU).
    pub inter: u64,
    pub union: u64,
    /// Summed |planar depth error| over true pixels with a true depth, and their count; the
    /// same with the median depth.
    pub depth_err: f64,
    pub median_err: f64,
    pub depth_n: u64,
    /// This view's VSD: the share of (visible or true) pixels that are not both within tau.
    pub vsd: f64,
}

/// A rendered pixel: opacity, expected planar depth, median planar depth.
pub type RenderedPixel = (f32, f32, f32);

/// One view's tally from the rendered pixels and the true instance ids and planar depths
/// (0: no surface).
pub fn frame_tally(rendered: &[RenderedPixel], instance: &[u16], depth: &[f32]) -> FrameTally {
    let mut t = FrameTally::default();
    let (mut wrong, mut either) = (0u64, 0u64);
    for ((&(opacity, planar, median), &id), &true_depth) in rendered.iter().zip(instance).zip(depth)
    {
        let (pred, truth) = (opacity > 0.5, id > 0);
        t.inter += (pred && truth) as u64;
        t.union += (pred || truth) as u64;
        if truth && true_depth > 0.0 {
            t.depth_err += (planar - true_depth).abs() as f64;
            t.median_err += (median - true_depth).abs() as f64;
            t.depth_n += 1;
        }
        let visible = pred && (true_depth <= 0.0 || planar <= true_depth + VSD_DELTA_M);
        if visible || truth {
            either += 1;
            let good = visible && truth && (planar - true_depth).abs() < VSD_TAU_M;
            wrong += (!good) as u64;
        }
    }
    t.vsd = wrong as f64 / either.max(1) as f64;
    t
}

/// The tallies of every eval frame of `data` that has depth and instance images, summed
/// (the VSD of each view summed too), and the number of such frames.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ViewsTally {
    pub sum: FrameTally,
    pub views: usize,
}

impl ViewsTally {
    /// Table I's figures (0 where nothing could be counted; `eval` refuses such datasets).
    pub fn geometry(&self) -> GeometryScores {
        let t = &self.sum;
        GeometryScores {
            vsd_bop: t.vsd / self.views.max(1) as f64,
            depth_l1_m: t.depth_err / t.depth_n.max(1) as f64,
            mask_iou: t.inter as f64 / t.union.max(1) as f64,
            views: self.views,
        }
    }

    /// fit.json's figures: null where nothing could be counted.
    pub fn fit_figures(&self) -> EvalFigures {
        let t = &self.sum;
        let depth = |err: f64| (t.depth_n > 0).then(|| err / t.depth_n as f64);
        EvalFigures {
            mask_iou: (t.union > 0).then(|| t.inter as f64 / t.union as f64),
            depth_l1_m: depth(t.depth_err),
            depth_median_l1_m: depth(t.median_err),
            frames: self.views,
        }
    }
}

/// Renders `field` from every eval frame of `data` that has depth and instance images and
/// tallies it against them.
pub fn tally_views(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    data: &Dataset,
    field: &GeometryField,
    march: &MarchSettings,
) -> Result<ViewsTally, GeometryEvalError> {
    let density = field.density_grid();
    let mut out = ViewsTally::default();
    for frame in data.frames_in(Split::Eval) {
        let images = data.load_images(frame)?;
        let (Some(instance), Some(depth)) = (images.instance, images.depth) else {
            continue;
        };
        let pixels = frame_rays(frame);
        let rays: Vec<GpuRay> = pixels.iter().map(|(o, d, _)| GpuRay::new(*o, *d)).collect();
        let marched = marcher.march(ctx, &density, None, &rays, march)?;
        let rendered: Vec<RenderedPixel> = marched
            .results
            .iter()
            .zip(&pixels)
            .map(|(r, p)| {
                let expected = r.depth / r.opacity.max(1e-6);
                let median = if r.median_depth > 0.0 {
                    r.median_depth
                } else {
                    expected
                };
                (r.opacity, expected * p.2, median * p.2)
            })
            .collect();
        let t = frame_tally(&rendered, &instance, &depth);
        let s = &mut out.sum;
        s.inter += t.inter;
        s.union += t.union;
        s.depth_err += t.depth_err;
        s.median_err += t.median_err;
        s.depth_n += t.depth_n;
        s.vsd += t.vsd;
        out.views += 1;
    }
    Ok(out)
}

/// Table I's scores of `field` on the eval frames of `data` (`tally_views`).
pub fn score_geometry(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    data: &Dataset,
    field: &GeometryField,
    march: &MarchSettings,
) -> Result<GeometryScores, GeometryEvalError> {
    Ok(tally_views(ctx, marcher, data, field, march)?.geometry())
}

/// fit.json's figures of `field` on the eval frames of `data` (`tally_views`).
pub fn fit_figures(
    ctx: &GpuContext,
    data: &Dataset,
    field: &GeometryField,
    march: &MarchSettings,
) -> Result<EvalFigures, GeometryEvalError> {
    let marcher = RayMarcher::new(ctx)?;
    Ok(tally_views(ctx, &marcher, data, field, march)?.fit_figures())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_built_view_scores_as_computed_by_hand() {
        // 6 pixels: (rendered opacity, planar depth), true id, true depth
        //   0: object hit 1 cm off            -> in both masks, good for VSD (< 2 cm)
        //   1: object hit 3 cm behind          -> in both masks, occluded by delta: not visible
        //   2: object missed (opacity 0.2)     -> true only
        //   3: fog on the table 5 cm in front  -> predicted only, visible
        //   4: empty and empty                 -> neither
        //   5: object hit exactly              -> both, good
        let rendered = [
            (0.9, 0.51, 0.505),
            (0.8, 0.53, 0.53),
            (0.2, 0.0, 0.0),
            (0.7, 0.55, 0.55),
            (0.1, 0.0, 0.0),
            (1.0, 0.4, 0.4),
        ];
        let ids = [1, 1, 2, 0, 0, 2];
        let depth = [0.50, 0.50, 0.45, 0.60, 0.70, 0.40];
        let t = frame_tally(&rendered, &ids, &depth);
        // IoU: both = {0, 1, 5}, either = {0, 1, 2, 3, 5}
        assert_eq!((t.inter, t.union), (3, 5));
        // depth error over the true pixels 0, 1, 2, 5: 0.01 + 0.03 + 0.45 + 0
        assert_eq!(t.depth_n, 4);
        assert!((t.depth_err - 0.49).abs() < 1e-6, "{}", t.depth_err);
        // the median depth of pixel 0 is 5 mm off, not 1 cm
        assert!((t.median_err - 0.485).abs() < 1e-6, "{}", t.median_err);
        // VSD: (visible or true) = {0, 1, 2, 3, 5}; good = {0, 5}: 3 of 5 wrong
        assert!((t.vsd - 0.6).abs() < 1e-12, "{}", t.vsd);
        // a perfect view
        let t = frame_tally(&[(1.0, 0.5, 0.5), (0.0, 0.0, 0.0)], &[3, 0], &[0.5, 0.8]);
        assert_eq!((t.inter, t.union, t.depth_err, t.vsd), (1, 1, 0.0, 0.0));
    }
}
