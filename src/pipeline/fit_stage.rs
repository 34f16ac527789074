//! What `fit` does to an existing run folder: a fitted run is replaced only when asked, and
//! then every artifact made from its field goes with it, so no later stage reads a tree, a
//! visibility or a plan of another field.

use std::path::{Path, PathBuf};

use super::StageError;

/// The files and folders of a run made (directly or not) from its `field.safetensors`
/// (docs/run-folder.md), removed when `fit --overwrite` replaces the field.
pub const MADE_FROM_THE_FIELD: [&str; 18] = [
    "points.ply",
    "points.safetensors",
    "tree.json",
    "tree_eval.json",
    "visibility.safetensors",
    "visibility.json",
    "visibility",
    "actions.json",
    "execution.json",
    super::execute_stage::FAILED_EXECUTION,
    "trajectory.csv",
    "after_scene.json",
    "instances.json",
    "update",
    ".update.partial",
    "eval.json",
    "report.md",
    "report",
];

/// Whether `run` holds a fitted field (or the record of one).
fn is_fitted(run: &Path) -> bool {
    ["field.safetensors", "fit.json"]
        .iter()
        .any(|f| run.join(f).exists())
}

/// Refuses to fit into `run` when it already holds a fitted field, unless `overwrite`.
/// Called before training, so a refusal costs nothing.
pub fn check_fit_target(run: &Path, overwrite: bool) -> Result<(), StageError> {
    if is_fitted(run) && !overwrite {
        return Err(StageError::Run {
            path: run.into(),
            message: "already holds a fitted field (field.safetensors / fit.json); pass \
                      --overwrite to replace it and every artifact made from it, or choose \
                      another --out"
                .into(),
        });
    }
    if run.exists() && !run.is_dir() {
        return Err(StageError::Run {
            path: run.into(),
            message: "is not a folder".into(),
        });
    }
    Ok(())
}

/// Before a new field is written into a fitted `run`: removes its `fit.json` first (a run killed from
/// here on has no fit.json, which says it is incomplete), then every artifact made from the
/// old field. Returns what it removed.
pub fn invalidate_run(run: &Path) -> Result<Vec<PathBuf>, StageError> {
    let mut removed = Vec::new();
    // a folder that never held a field holds nothing made from one (and may be the user's)
    if !is_fitted(run) {
        return Ok(removed);
    }
    let names = std::iter::once("fit.json").chain(MADE_FROM_THE_FIELD);
    let trajectories = numbered_trajectories(run);
    removed.extend(remove_artifacts(
        run,
        names.chain(trajectories.iter().map(String::as_str)),
    )?);
    Ok(removed)
}

/// The trajectories of an execution's later components (trajectory_2.csv, ...) in `run`.
pub(super) fn numbered_trajectories(run: &Path) -> Vec<String> {
    std::fs::read_dir(run)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("trajectory_") && n.ends_with(".csv"))
        .collect()
}

/// Removes the files and folders `names` of `run` that exist; returns what it removed.
pub(super) fn remove_artifacts<'a>(
    run: &Path,
    names: impl IntoIterator<Item = &'a str>,
) -> Result<Vec<PathBuf>, StageError> {
    let mut removed = Vec::new();
    for name in names {
        let path = run.join(name);
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        let result = if meta.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        result.map_err(|e| StageError::Run {
            path: path.clone(),
            message: format!("cannot remove a stale artifact: {e}"),
        })?;
        removed.push(path);
    }
    Ok(removed)
}
