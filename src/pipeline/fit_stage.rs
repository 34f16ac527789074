//! The fit stage: a dataset's training rays -> RUN/field.safetensors and RUN/fit.json (the
//! CLI's `fit` and the inspector's both run it). A fitted run is replaced only when asked, and
//! then every artifact made from its field goes with it, so no later stage reads a tree, a
//! visibility or a plan of another field. `fit.json` is written last and removed first, so a
//! field without it is an unfinished fit, which every later stage refuses (`load_run_field`).

use std::path::{Path, PathBuf};

use super::fit_file::{FitEval, FitFile, write_fit};
use super::{Maker, Remedy, StageError};
use crate::artifact;
use crate::data::Dataset;
use crate::eval::{evaluate_features, fit_figures};
use crate::field::io::{FieldFile, load_field, save_field};
use crate::field::train::fit::{FitSettings, StepLosses, fit};
use crate::field::train::training_rays::TrainingRays;
use crate::gpu::GpuContext;

/// What one fit wrote into its run.
pub struct FitOutcome {
    /// What fit.json holds: the report, the eval figures (and feature accuracy), the dataset.
    pub file: FitFile,
    /// The artifacts of the replaced field that were removed (with `overwrite`).
    pub removed: Vec<PathBuf>,
}

/// Fits `rays` (of `data`) with `settings` and writes `run`'s field.safetensors and fit.json
/// (training report, eval figures on `data`'s eval frames, feature accuracy). Refuses a fitted
/// `run` unless `overwrite` (before training); with it, the old field's artifacts are removed
/// only once the new field is trained. `progress(step, losses, steps per second)` every
/// `progress_every` steps.
#[allow(clippy::too_many_arguments)]
pub fn run_fit_stage(
    ctx: &GpuContext,
    data: &Dataset,
    rays: &TrainingRays,
    run: &Path,
    settings: FitSettings,
    overwrite: bool,
    progress_every: u32,
    progress: &mut dyn FnMut(u32, &StepLosses, f64),
) -> Result<FitOutcome, StageError> {
    check_fit_target(run, &data.root, overwrite)?;
    let (field, features, report) = fit(ctx, data, rays, settings, progress_every, progress)?;
    let march = settings.march();
    let eval = fit_figures(ctx, data, &field, &march)?;
    let feature_figures = features
        .as_ref()
        .map(|f| evaluate_features(ctx, data, &field, f, &march))
        .transpose()?;
    std::fs::create_dir_all(run).map_err(|e| StageError::Run {
        path: run.into(),
        message: format!("cannot create the run folder: {e}"),
    })?;
    let removed = invalidate_run(run)?;
    save_field(
        &run.join(artifact::FIELD),
        &field,
        features.as_ref(),
        march.shift,
    )?;
    let file = FitFile {
        report,
        eval: FitEval {
            figures: eval,
            features: feature_figures,
        },
        data: Some(data.root.display().to_string()),
        data_fingerprint: Some(data.fingerprint.clone()),
    };
    write_fit(&run.join(artifact::FIT), &file)?;
    Ok(FitOutcome { file, removed })
}

/// The field of `run` for a later stage: refused when it is an unfinished fit (no fit.json
/// beside it; an updated run's folder has update.json instead).
pub fn load_run_field(run: &Path) -> Result<FieldFile, StageError> {
    let path = run.join(artifact::FIELD);
    if !path.exists() {
        return Err(super::refused(
            run,
            "no field.safetensors",
            Remedy::RunFirst(Maker::Fit),
        ));
    }
    if ![artifact::FIT, artifact::UPDATE_SUMMARY]
        .iter()
        .any(|f| run.join(f).exists())
    {
        return Err(super::refused(
            &run.join(artifact::FIT),
            "missing beside field.safetensors: the fit did not finish (killed or failed)",
            Remedy::Overwrite("fit again".into()),
        ));
    }
    Ok(load_field(&path)?)
}

/// Refuses `data` for a stage of `run` when fit.json records another dataset (its
/// `data_fingerprint`): the visibility or the Table II of another scene's views would read as
/// this run's. Runs fitted before the record accept any dataset.
pub fn check_fitted_on(
    run: &Path,
    data: &crate::data::Dataset,
    flag: &str,
) -> Result<(), StageError> {
    let run = super::Run::at(run);
    if !run.has(artifact::FIT) {
        return Ok(());
    }
    let fit = run.fit()?;
    match fit.data_fingerprint.as_deref() {
        Some(f) if f != data.fingerprint => Err(StageError::Run {
            path: data.root.join("transforms.json"),
            message: format!(
                "{flag}: not the dataset this run was fitted on ({}, transforms.json \
                 fingerprint {f}; this one's is {})",
                fit.data.as_deref().unwrap_or("unknown"),
                data.fingerprint
            ),
        }),
        _ => Ok(()),
    }
}

/// The files and folders of a run made from its `field.safetensors` up to the plan
/// (docs/run-folder.md); with them, everything made from the execution
/// (`MADE_FROM_THE_EXECUTION`), which comes from the plan. Removed when `fit --overwrite`
/// replaces the field.
pub const MADE_FROM_THE_FIELD: [&str; 8] = [
    artifact::POINTS_PLY,
    artifact::POINTS,
    artifact::TREE,
    artifact::TREE_EVAL,
    artifact::VISIBILITY,
    artifact::VISIBILITY_SUMMARY,
    "visibility",
    artifact::ACTIONS,
];

/// Whether `run` holds a fitted field (or the record of one).
fn is_fitted(run: &Path) -> bool {
    [artifact::FIELD, artifact::FIT]
        .iter()
        .any(|f| run.join(f).exists())
}

/// Refuses to fit into `run` when it already holds a fitted field, unless `overwrite`; when it
/// is or holds the dataset `data`; and when, not fitted, it holds files no stage writes (a
/// folder of the user's: `fit` would mix its run into it). Called before training, so a
/// refusal costs nothing.
pub fn check_fit_target(run: &Path, data: &Path, overwrite: bool) -> Result<(), StageError> {
    crate::data::write::check_not_an_input(run, &[("--data", data)])?;
    if is_fitted(run) && !overwrite {
        return Err(super::refused(
            run,
            "already holds a fitted field (field.safetensors / fit.json; choose another --out \
             to keep it)",
            Remedy::Overwrite("replace it and every artifact made from it".into()),
        ));
    }
    if run.exists() && !run.is_dir() {
        return Err(StageError::Run {
            path: run.into(),
            message: "is not a folder".into(),
        });
    }
    // a fitted run may hold the user's additions (render-field's PNGs): --overwrite keeps them
    let foreign = std::fs::read_dir(run)
        .into_iter()
        .filter(|_| !is_fitted(run))
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .find(|name| !is_run_entry(name));
    if let Some(name) = foreign {
        return Err(StageError::Run {
            path: run.into(),
            message: format!(
                "holds `{name}`, which no stage of a run writes: fit into a new or empty \
                 folder (--out)"
            ),
        });
    }
    Ok(())
}

/// Whether `name` is something a run's stages write (docs/run-folder.md), or its partial file.
fn is_run_entry(name: &str) -> bool {
    let numbered = name.starts_with("trajectory_") && name.ends_with(".csv");
    [artifact::FIT, artifact::FIELD]
        .iter()
        .chain(&MADE_FROM_THE_FIELD)
        .chain(&super::execute_stage::MADE_FROM_THE_EXECUTION)
        .any(|n| *n == name)
        || numbered
        || name.ends_with(".partial")
}

/// Before a new field is written into a fitted `run`: removes its `fit.json` first (a run killed from
/// here on has no fit.json, which says it is incomplete), then every artifact made from the
/// old field, then the old field. Returns what it removed.
pub fn invalidate_run(run: &Path) -> Result<Vec<PathBuf>, StageError> {
    let mut removed = Vec::new();
    // a folder that never held a field holds nothing made from one (and may be the user's)
    if !is_fitted(run) {
        return Ok(removed);
    }
    removed.extend(remove_artifacts(
        run,
        std::iter::once(artifact::FIT).chain(MADE_FROM_THE_FIELD),
    )?);
    removed.extend(super::execute_stage::remove_made_from_the_execution(run)?);
    removed.extend(remove_artifacts(run, [artifact::FIELD])?);
    Ok(removed)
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

/// `check-data`: the dataset's own checks (`data::check`) and whether the default fit's grid
/// over its workspace fits in memory.
pub fn check_dataset(dir: &std::path::Path) -> Result<crate::data::check::DataSummary, StageError> {
    let data = crate::data::Dataset::open(dir)?;
    let mut summary = crate::data::check::summarise(&data)?;
    summary.warnings.extend(grid_warnings(&data));
    Ok(summary)
}

/// A workspace whose grid at the default voxel size is too large to fit (as `fit` would
/// refuse it, before allocating).
fn grid_warnings(data: &crate::data::Dataset) -> Vec<String> {
    let voxel = crate::field::train::fit::FitSettings::default().voxel;
    let grid = crate::field::GridParams::covering(data.workspace_min, data.workspace_max, voxel);
    let voxels = grid.dims.iter().map(|&d| d as f64).product::<f64>();
    // the density and normal grids alone, 4 floats a voxel, before features and Adam moments
    let mib = voxels * 16.0 / (1024.0 * 1024.0);
    const LIMIT_MIB: f64 = 4096.0;
    if mib <= LIMIT_MIB {
        return Vec::new();
    }
    vec![format!(
        "the workspace {:?}..{:?} m at the default {voxel} m voxels is a {:?} grid whose density \
         and normals alone need {mib:.0} MiB: `fit` refuses it; shrink the workspace to the table \
         or fit with a coarser --voxel",
        data.workspace_min.to_array(),
        data.workspace_max.to_array(),
        grid.dims
    )]
}
