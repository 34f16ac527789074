//! The points stage: RUN/field.safetensors -> RUN/points.safetensors and RUN/points.ply, the
//! surface points that the tree clusters and the robot grasps (docs/run-folder.md).

use std::path::{Path, PathBuf};

use super::{Rewrite, StageError};
use crate::artifact;
use crate::field::points::{SurfacePoints, surface_points, write_ply, write_safetensors};

pub struct PointsStage {
    pub points: SurfacePoints,
    /// What was made from the old points and removed (`--overwrite`, `provenance`).
    pub removed: Vec<PathBuf>,
}

/// Extracts the surface points of the run's field where a voxel's alpha reaches `alpha` and
/// writes them. A run holding a tree (or more) made from its old points is refused unless
/// `overwrite`, which removes them; an empty field is refused before anything is removed.
pub fn run_points_stage(
    run: &Path,
    alpha: f32,
    overwrite: bool,
) -> Result<PointsStage, StageError> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(StageError::Settings(format!(
            "--alpha must lie in (0, 1), got {alpha}"
        )));
    }
    super::check_rewrite(run, Rewrite::Points, overwrite)?;
    let file = super::load_run_field(run)?;
    let points = surface_points(&file.geometry, file.features.as_ref(), file.shift, alpha);
    if points.positions.is_empty() {
        return Err(StageError::Run {
            path: run.into(),
            message: format!("no voxel reaches alpha {alpha}: the field is empty (was it fitted?)"),
        });
    }
    let removed = super::remove_made_from(run, Rewrite::Points)?;
    write_points(run, &points)?;
    Ok(PointsStage { points, removed })
}

/// Writes RUN/points.ply and RUN/points.safetensors.
pub(super) fn write_points(run: &Path, points: &SurfacePoints) -> Result<(), StageError> {
    write_ply(&run.join(artifact::POINTS_PLY), points)?;
    write_safetensors(&run.join(artifact::POINTS), points)?;
    super::record_inputs(run, artifact::POINTS, &[artifact::FIELD])
}
