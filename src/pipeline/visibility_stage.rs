//! The visibility stage: RUN/field.safetensors + the dataset's training rays ->
//! RUN/visibility.safetensors, RUN/visibility.json and pictures in RUN/visibility/.

use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{Rewrite, StageError};
use crate::artifact;
use crate::data::{Dataset, DatasetWriter, Split};
use crate::field::kernels::raymarch::RayMarcher;
use crate::field::points::DEFAULT_ALPHA;
use crate::gpu::GpuContext;
use crate::visibility::{
    VisibilityField, render_visibility, save_visibility, training_pixel_rays, visibility_field,
};

/// Visibility below this counts as unseen in the summaries.
pub const LOW_VISIBILITY: f32 = 0.5;

/// `RUN/visibility.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VisibilitySummary {
    pub rays: usize,
    pub seconds: f64,
    pub device: String,
    pub object_voxels: usize,
    pub mean_visibility: f64,
    /// Object voxels with visibility below `LOW_VISIBILITY`, and their fraction.
    pub low_voxels: usize,
    pub low_fraction: f64,
    pub low_threshold: f32,
    pub surface_alpha: f32,
    pub pictures: Vec<String>,
    pub definition: String,
    /// The dataset the visibility was computed from (eval finds the before-dataset here).
    pub data: String,
    /// What was made from the old visibility and removed (`--overwrite`, `provenance`).
    #[serde(skip)]
    pub removed: Vec<std::path::PathBuf>,
}

/// Computes the visibility of the run's field from every training pixel of `data` and writes
/// the artifacts; `pictures` are frame indices (default: four eval frames spread around).
/// A run holding a plan (or more) made from its old visibility is refused unless `overwrite`,
/// which removes them (`provenance`).
pub fn run_visibility_stage(
    ctx: &GpuContext,
    run: &Path,
    data: &Dataset,
    pictures: &[usize],
    overwrite: bool,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(VisibilityField, VisibilitySummary), StageError> {
    super::check_rewrite(run, Rewrite::Visibility, overwrite)?;
    super::fit_stage::check_fitted_on(run, data, "--data")?;
    let file = super::load_run_field(run)?;
    let frames = picture_frames(data, pictures)?;
    let rays = training_pixel_rays(data);
    if rays.is_empty() {
        return Err(StageError::Run {
            path: data.root.join("transforms.json"),
            message: "no frame has split \"train\": visibility needs the training views".into(),
        });
    }
    let start = Instant::now();
    let field = visibility_field(
        ctx,
        &file.geometry,
        file.shift,
        DEFAULT_ALPHA,
        &rays,
        progress,
    )?;
    let seconds = start.elapsed().as_secs_f64();
    let object: Vec<f32> = field.values.iter().copied().filter(|&u| u >= 0.0).collect();
    let low = field.low_count(LOW_VISIBILITY);

    let marcher = RayMarcher::new(ctx)?;
    let march = file.march();
    let writer = DatasetWriter::replace_own(&run.join("visibility"))?;
    let mut names = Vec::new();
    for &i in &frames {
        let frame = &data.frames[i];
        let pixels = render_visibility(ctx, &marcher, &file.geometry, &field, &march, frame)?;
        let k = frame.camera.intrinsics;
        let name = format!("frame_{i:04}.png");
        writer.write_rgb(&name, k.w, k.h, &pixels)?;
        names.push(format!("visibility/{name}"));
    }
    writer.finish()?;
    let removed = super::remove_made_from(run, Rewrite::Visibility)?;
    save_visibility(&run.join(artifact::VISIBILITY), &field)?;
    super::record_inputs(run, artifact::VISIBILITY, &[artifact::FIELD])?;
    let summary = VisibilitySummary {
        rays: rays.len(),
        seconds,
        device: ctx.summary.name.clone(),
        object_voxels: object.len(),
        mean_visibility: object.iter().map(|&u| u as f64).sum::<f64>() / object.len().max(1) as f64,
        low_voxels: low,
        low_fraction: low as f64 / object.len().max(1) as f64,
        low_threshold: LOW_VISIBILITY,
        surface_alpha: DEFAULT_ALPHA,
        pictures: names,
        definition: "U = max over training-ray samples nearest the voxel of the transmittance \
                     before the sample; object voxels only (alpha over one voxel >= surface_alpha), \
                     -1 elsewhere".into(),
        data: std::fs::canonicalize(&data.root)
            .unwrap_or_else(|_| data.root.clone())
            .display()
            .to_string(),
        removed,
    };
    super::write_json(&run.join(artifact::VISIBILITY_SUMMARY), &summary)?;
    Ok((field, summary))
}

/// The requested frames, checked, or four eval frames spread over the eval rig.
fn picture_frames(data: &Dataset, requested: &[usize]) -> Result<Vec<usize>, StageError> {
    if let Some(&bad) = requested.iter().find(|&&i| i >= data.frames.len()) {
        return Err(StageError::Settings(format!(
            "--frames {bad}: the dataset has {} frames",
            data.frames.len()
        )));
    }
    if !requested.is_empty() {
        return Ok(requested.to_vec());
    }
    let mut eval: Vec<usize> = data.frames_in(Split::Eval).map(|f| f.index).collect();
    if eval.is_empty() {
        eval = data.frames_in(Split::Train).map(|f| f.index).collect();
    }
    let n = eval.len();
    let mut picked: Vec<usize> = (0..4.min(n))
        .map(|k| eval[k * n / 4.min(n).max(1)])
        .collect();
    picked.dedup();
    Ok(picked)
}
