//! How well a fit's feature fields tell the ground-truth objects apart (`fit.json`'s
//! `eval.features`): per level, the 1-nearest-neighbour accuracy of the object id of eval-frame
//! object pixels against training-frame object pixels, both rendered through the density.

use serde::{Deserialize, Serialize};

use super::GeometryEvalError;
use crate::data::{Dataset, Split};
use crate::field::FeatureField;
use crate::field::GeometryField;
use crate::field::grid::DenseGrid;
use crate::field::kernels::raymarch::{MarchSettings, RayMarcher};
use crate::field::ray::GpuRay;
use crate::field::train::training_rays::frame_rays;
use crate::gpu::GpuContext;

/// How well one feature level tells ground-truth objects apart.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FeatureFigures {
    pub level: std::borrow::Cow<'static, str>,
    /// 1-nearest-neighbour accuracy of the ground-truth object id: references are rendered
    /// features of object pixels of the training frames, queries those of the eval frames
    /// (pixels with opacity > 0.5 and a ground-truth object).
    /// None (null) when there is no query or no reference pixel.
    pub nn_accuracy: Option<f64>,
    pub references: usize,
    pub queries: usize,
}

/// Object pixels of some frames (every `stride`-th of a frame's): their ground-truth object
/// ids and camera rays.
struct ObjectPixels {
    ids: Vec<u16>,
    rays: Vec<GpuRay>,
}

impl ObjectPixels {
    fn of(data: &Dataset, split: Split, stride: usize) -> Result<Self, GeometryEvalError> {
        let (mut ids, mut rays) = (Vec::new(), Vec::new());
        for frame in data.frames_in(split) {
            let images = data.load_images(frame)?;
            let Some(instance) = images.instance else {
                continue;
            };
            let all = frame_rays(frame);
            for i in (0..instance.len())
                .filter(|&i| instance[i] > 0)
                .step_by(stride)
            {
                ids.push(instance[i]);
                rays.push(GpuRay::new(all[i].0, all[i].1));
            }
        }
        Ok(Self { ids, rays })
    }
}

/// The density and how to march it, for rendering feature levels.
struct DensityView<'a> {
    ctx: &'a GpuContext,
    marcher: RayMarcher,
    density: DenseGrid,
    march: MarchSettings,
}

impl DensityView<'_> {
    /// `values` rendered at `pixels`, with each pixel's object id, where opacity exceeds 0.5.
    /// One march for all frames: a march per frame uploaded the whole value grid (24 MB at 8
    /// channels) every time.
    fn render(
        &self,
        pixels: &ObjectPixels,
        values: &DenseGrid,
    ) -> Result<Vec<(u16, Vec<f32>)>, GeometryEvalError> {
        let rendered = self.marcher.march(
            self.ctx,
            &self.density,
            Some(values),
            &pixels.rays,
            &self.march,
        )?;
        let channels = values.channels;
        Ok(pixels
            .ids
            .iter()
            .zip(
                rendered
                    .results
                    .iter()
                    .zip(rendered.values.chunks_exact(channels)),
            )
            .filter(|(_, (r, _))| r.opacity > 0.5)
            .map(|(&id, (_, v))| (id, v.to_vec()))
            .collect())
    }
}

/// Every k-th element, so that at most `max` remain.
fn thin<T>(items: Vec<T>, max: usize) -> Vec<T> {
    let k = items.len().div_ceil(max.max(1)).max(1);
    items.into_iter().step_by(k).collect()
}

/// Nearest-neighbour separability of each feature level (see `FeatureFigures`).
pub fn evaluate_features(
    ctx: &GpuContext,
    data: &Dataset,
    field: &GeometryField,
    features: &FeatureField,
    march: &MarchSettings,
) -> Result<Vec<FeatureFigures>, GeometryEvalError> {
    use rayon::prelude::*;
    let view = DensityView {
        ctx,
        marcher: RayMarcher::new(ctx)?,
        density: field.density_grid(),
        march: *march,
    };
    let (train, eval) = (
        ObjectPixels::of(data, Split::Train, 7)?,
        ObjectPixels::of(data, Split::Eval, 5)?,
    );
    let mut out = Vec::new();
    for (level, name) in ["coarse", "mid", "fine"].into_iter().enumerate() {
        let values = features.level_grid(level);
        // Brute-force 1-NN: cap both sets (evenly thinned) to keep it to about a second.
        let refs = thin(view.render(&train, &values)?, 20_000);
        let queries = thin(view.render(&eval, &values)?, 5_000);
        let correct = queries
            .par_iter()
            .filter(|(id, q)| {
                let dist =
                    |f: &Vec<f32>| f.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum::<f32>();
                refs.iter()
                    .min_by(|a, b| dist(&a.1).total_cmp(&dist(&b.1)))
                    .is_some_and(|r| r.0 == *id)
            })
            .count();
        out.push(FeatureFigures {
            level: name.into(),
            nn_accuracy: (!queries.is_empty() && !refs.is_empty())
                .then(|| correct as f64 / queries.len() as f64),
            references: refs.len(),
            queries: queries.len(),
        });
    }
    Ok(out)
}
