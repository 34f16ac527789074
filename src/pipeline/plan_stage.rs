//! The planning stage: RUN/field.safetensors, RUN/visibility.safetensors, RUN/points and
//! RUN/tree.json (each computed first when absent) -> RUN/actions.json.

use std::path::Path;

use super::{
    Maker, Remedy, Rewrite, StageError, TreeStageSettings, run_tree_stage, run_visibility_stage,
};
use crate::action::{ActionPlan, ActionSettings, SweepScene, plan_actions};
use crate::artifact;
use crate::data::Dataset;
use crate::field::points::DEFAULT_ALPHA;
use crate::gpu::GpuContext;

/// What the stage had to compute before planning.
#[derive(Debug, Default)]
pub struct PlanInputs {
    pub computed_visibility: bool,
    pub computed_tree: bool,
    /// What was made from the old plan (or the stages run first) and removed (`--overwrite`,
    /// `provenance`).
    pub removed: Vec<std::path::PathBuf>,
}

/// Scores every action (GPU when `ctx` is given, else the CPU twin) and writes RUN/actions.json.
/// A run holding an execution (or more) made from its old plan is refused unless `overwrite`,
/// which removes them (`provenance`).
pub fn run_plan_stage(
    ctx: &GpuContext,
    use_gpu: bool,
    run: &Path,
    data: &Dataset,
    settings: &ActionSettings,
    overwrite: bool,
) -> Result<(ActionPlan, PlanInputs), StageError> {
    if let Some(message) = settings.problem() {
        return Err(StageError::Settings(format!("action settings: {message}")));
    }
    super::check_rewrite(run, Rewrite::Plan, overwrite)?;
    super::fit_stage::check_fitted_on(run, data, "--data")?;
    // past the check, what the visibility or the tree made first would make stale is only the
    // plan this stage replaces
    let mut inputs = PlanInputs::default();
    // the inputs present, at once, so that each file is hashed once
    let run = &super::Run::at(run);
    run.check(&[artifact::VISIBILITY, artifact::POINTS, artifact::TREE])?;
    let file = run.field()?;
    let vis = if run.has(artifact::VISIBILITY) {
        run.visibility()?
    } else {
        inputs.computed_visibility = true;
        let (vis, summary) = run_visibility_stage(ctx, run, data, &[], true, &mut |_, _| {})?;
        inputs.removed.extend(summary.removed);
        vis
    };
    if vis.grid != file.geometry.grid {
        return Err(super::refused(
            &run.file(artifact::VISIBILITY),
            "its grid is not the field's",
            Remedy::Recompute(Maker::Visibility),
        ));
    }
    let tree_path = run.join(artifact::TREE);
    let (points, tree) = if tree_path.exists() {
        super::tree_stage::read_points_and_tree(run)?
    } else {
        inputs.computed_tree = true;
        let stage = run_tree_stage(run, &TreeStageSettings::default(), true)?;
        inputs.removed.extend(stage.removed);
        (stage.points, stage.tree)
    };
    let scene = SweepScene::build(
        &file.geometry,
        file.shift,
        DEFAULT_ALPHA,
        &vis,
        &points,
        &tree,
        settings.cell_voxels,
    );
    let workspace = (data.workspace_min, data.workspace_max);
    let plan = plan_actions(use_gpu.then_some(ctx), &scene, &tree, workspace, settings)?;
    inputs
        .removed
        .extend(super::remove_made_from(run, Rewrite::Plan)?);
    super::write_json(&run.join(artifact::ACTIONS), &plan)?;
    let made_from = [
        artifact::FIELD,
        artifact::POINTS,
        artifact::TREE,
        artifact::VISIBILITY,
    ];
    super::record_inputs(run, artifact::ACTIONS, &made_from)?;
    Ok((plan, inputs))
}
