//! The tree stage: RUN/points.safetensors (extracted from RUN/field.safetensors when absent)
//! -> clusters per level -> RUN/tree.json, and with a dataset RUN/tree_eval.json.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Maker, Remedy, Rewrite, StageError};
use crate::artifact;
use crate::cluster::{ClusterSettings, LevelClusters, cluster_points};
use crate::data::Dataset;
use crate::eval::{TreeEval, evaluate_tree, rendered_mask_views};
use crate::field::kernels::raymarch::RayMarcher;
use crate::field::points::{POINTS_ALPHA, SurfacePoints, read_safetensors, surface_points};
use crate::gpu::GpuContext;
use crate::tree::{Clustering, Tree, TreeSettings, build_tree, write_tree};

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TreeStageSettings {
    pub cluster: ClusterSettings,
    pub tree: TreeSettings,
}

pub struct TreeStage {
    pub points: SurfacePoints,
    pub levels: Vec<LevelClusters>,
    pub tree: Tree,
    /// Whether the points were extracted from the field by this stage.
    pub extracted_points: bool,
    /// What was made from the old tree and removed (`--overwrite`, `provenance`).
    pub removed: Vec<std::path::PathBuf>,
    /// Wall-clock seconds of the stage.
    pub seconds: f64,
}

/// RUN/points.safetensors, or the surface points of RUN/field.safetensors at `POINTS_ALPHA`
/// (written to RUN/points.* for the next stages) when it is absent.
pub fn load_or_extract_points(run: &Path) -> Result<(SurfacePoints, bool), StageError> {
    super::check_inputs(run, artifact::POINTS)?;
    read_or_extract_points(run)
}

/// `load_or_extract_points` for a caller that has checked the points' inputs.
fn read_or_extract_points(run: &Path) -> Result<(SurfacePoints, bool), StageError> {
    let path = run.join(artifact::POINTS);
    if path.exists() {
        return Ok((read_safetensors(&path)?, false));
    }
    if !run.join(artifact::FIELD).exists() {
        return Err(super::refused(
            run,
            "neither points.safetensors nor field.safetensors",
            Remedy::RunFirst(Maker::Fit),
        ));
    }
    let file = super::load_run_field(run)?;
    let points = surface_points(
        &file.geometry,
        file.features.as_ref(),
        file.shift,
        POINTS_ALPHA,
    );
    if !points.positions.is_empty() {
        super::points_stage::write_points(run, &points)?;
    }
    Ok((points, true))
}

/// Clusters the run's surface points and writes RUN/tree.json. A run holding a plan (or more)
/// made from its old tree is refused unless `overwrite`, which removes them (`provenance`).
pub fn run_tree_stage(
    run: &Path,
    settings: &TreeStageSettings,
    overwrite: bool,
) -> Result<TreeStage, StageError> {
    let start = std::time::Instant::now();
    settings.cluster.check()?;
    super::check_rewrite(run, Rewrite::Tree, overwrite)?;
    if let Some(message) = settings.tree.problem() {
        return Err(StageError::Settings(format!("tree settings: {message}")));
    }
    let (points, extracted_points) = load_or_extract_points(run)?;
    let levels = cluster_points(&points, &settings.cluster)?;
    let tree = build_tree(&points, &levels, &settings.tree);
    let clustering = Clustering::new(
        artifact::POINTS,
        points.positions.len(),
        settings.cluster,
        &levels,
    );
    let removed = super::remove_made_from(run, Rewrite::Tree)?;
    write_tree(&run.join(artifact::TREE), &tree, Some(clustering))?;
    super::record_inputs(run, artifact::TREE, &[artifact::POINTS])?;
    Ok(TreeStage {
        points,
        levels,
        tree,
        extracted_points,
        removed,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The run's points and its tree, each checked against what it was made from.
pub fn load_points_and_tree(run: &Path) -> Result<(SurfacePoints, Tree), StageError> {
    super::check_all_inputs(run, &[artifact::POINTS, artifact::TREE])?;
    read_points_and_tree(run)
}

/// `load_points_and_tree` for a caller that has checked their inputs.
pub(super) fn read_points_and_tree(run: &Path) -> Result<(SurfacePoints, Tree), StageError> {
    let (points, _) = read_or_extract_points(run)?;
    let tree = super::Run::at(run).tree(points.positions.len())?;
    Ok((points, tree))
}

/// Scores the stage's instance sets against `data` and writes RUN/tree_eval.json; boxes use
/// only the seen points when RUN/visibility.safetensors exists (on the same grid), masks are
/// the points that RUN/field.safetensors shows in `data`'s eval views (`rendered_mask_views`;
/// without the field, the mask figures are null).
pub fn write_tree_eval(
    ctx: &GpuContext,
    run: &Path,
    data: &Dataset,
    stage: &TreeStage,
) -> Result<TreeEval, StageError> {
    super::fit_stage::check_fitted_on(run, data, "--data")?;
    let run = super::Run::at(run);
    let seen = if run.has(artifact::VISIBILITY) {
        let vis = run.visibility()?;
        (vis.grid.voxel_size == stage.points.voxel_size)
            .then(|| vis.seen_points(&stage.points, super::LOW_VISIBILITY))
    } else {
        None
    };
    // a run of points alone has no field to render the masks with: its mask figures are null
    let views = if run.has(artifact::FIELD) {
        let field = run.field()?;
        let marcher = RayMarcher::new(ctx)?;
        let march = field.march();
        rendered_mask_views(ctx, &marcher, data, &field.geometry, &march, &stage.points)?
    } else {
        Vec::new()
    };
    let eval = evaluate_tree(
        data,
        &stage.points,
        seen.as_deref(),
        &views,
        &stage.levels,
        &stage.tree,
    )?;
    super::write_json(&run.join(artifact::TREE_EVAL), &eval)?;
    Ok(eval)
}
