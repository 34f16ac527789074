//! Table I's geometry figures of a field on a dataset's eval views (rendered by the GPU ray
//! marcher): a scene-level BOP VSD, depth error and mask IoU.
//!
//! VSD (Hodan et al., as in the BOP benchmark) with `VSD_TAU_M` = 2 cm and `VSD_DELTA_M` =
//! 1.5 cm, over the scene's objects together: per view, the estimated visible mask is the
//! pixels with rendered opacity > 0.5 whose rendered depth is no more than delta behind the
//! true depth of whatever the pixel shows (table included); the true mask is the pixels of
//! ground-truth objects; the error is the fraction of their union not covered by both with a
//! depth difference below tau. `vsd_bop` is the mean over views (0 is perfect).

use serde::Serialize;

use crate::data::{DataError, Dataset, Split};
use crate::field::FieldError;
use crate::field::geometry_step::GeometryField;
use crate::field::ray::GpuRay;
use crate::field::raymarch::{MarchSettings, RayMarcher};
use crate::field::training_rays::frame_rays;
use crate::gpu::GpuContext;

pub const VSD_TAU_M: f32 = 0.02;
pub const VSD_DELTA_M: f32 = 0.015;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct GeometryScores {
    pub vsd_bop: f64,
    /// Mean |rendered - true planar depth| over ground-truth object pixels, metres.
    pub depth_l1_m: f64,
    pub mask_iou: f64,
    pub views: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum GeometryEvalError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Field(#[from] FieldError),
}

/// Scores `field` on every eval frame of `data` that has depth and instance images.
pub fn score_geometry(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    data: &Dataset,
    field: &GeometryField,
    march: &MarchSettings,
) -> Result<GeometryScores, GeometryEvalError> {
    let density = field.density_grid();
    let (mut inter, mut union) = (0u64, 0u64);
    let (mut depth_err, mut depth_n) = (0.0f64, 0u64);
    let (mut vsd, mut views) = (0.0f64, 0usize);
    for frame in data.frames_in(Split::Eval) {
        let images = data.load_images(frame)?;
        let (Some(instance), Some(depth)) = (images.instance, images.depth) else {
            continue;
        };
        views += 1;
        let pixels = frame_rays(frame);
        let rays: Vec<GpuRay> = pixels.iter().map(|(o, d, _)| GpuRay::new(*o, *d)).collect();
        let out = marcher.march(ctx, &density, None, &rays, march)?;
        let (mut wrong, mut either) = (0u64, 0u64);
        for (i, r) in out.results.iter().enumerate() {
            let (pred, truth) = (r.opacity > 0.5, instance[i] > 0);
            let planar = r.depth / r.opacity.max(1e-6) * pixels[i].2;
            inter += (pred && truth) as u64;
            union += (pred || truth) as u64;
            if truth && depth[i] > 0.0 {
                depth_err += (planar - depth[i]).abs() as f64;
                depth_n += 1;
            }
            let visible = pred && (depth[i] <= 0.0 || planar <= depth[i] + VSD_DELTA_M);
            if visible || truth {
                either += 1;
                let good = visible && truth && (planar - depth[i]).abs() < VSD_TAU_M;
                wrong += (!good) as u64;
            }
        }
        vsd += wrong as f64 / either.max(1) as f64;
    }
    Ok(GeometryScores {
        vsd_bop: vsd / views.max(1) as f64,
        depth_l1_m: depth_err / depth_n.max(1) as f64,
        mask_iou: inter as f64 / union.max(1) as f64,
        views,
    })
}
