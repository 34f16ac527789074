//! The run folder of the next interaction: the updated field of `RUN/update/` and its
//! visibility, as a run of their own that belongs to the after-dataset (its fit.json names that
//! dataset, or the next interaction's stages would refuse it as another scene's; its
//! visibility.json names it as the dataset of the run's views, eval's and execute's
//! before-dataset). The demo's `run_2/`, `run_3/`, ... are made this way.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::StageError;
use super::fit_file::write_fit;
use crate::artifact;
use crate::data::Dataset;

/// `visibility.json` of a run made by `next_run`: the update's visibility has no summary of
/// its own, only where it came from.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UpdatedVisibility {
    pub data: String,
    pub definition: String,
    pub from_update: String,
}

/// Makes `next` (created when absent) the run of the next interaction after `run`'s update,
/// whose new views came from `after`.
pub fn next_run(run: &Path, after: &Dataset, next: &Path) -> Result<(), StageError> {
    let fail = |path: &Path, e: std::io::Error| StageError::Run {
        path: path.into(),
        message: e.to_string(),
    };
    // the update and, through its record, what it was made from
    super::check_inputs(run, super::update_stage::UPDATED_SUMMARY)?;
    std::fs::create_dir_all(next).map_err(|e| fail(next, e))?;
    let update = run.join(artifact::UPDATE_DIR);
    for name in [artifact::FIELD, artifact::VISIBILITY] {
        let from = update.join(name);
        crate::atomic::copy(&from, &next.join(name)).map_err(|e| fail(&from, e))?;
    }
    let mut fit = super::Run::at(run).fit()?;
    fit.data = Some(after.root.display().to_string());
    fit.data_fingerprint = Some(after.fingerprint.clone());
    write_fit(&next.join(artifact::FIT), &fit)?;
    let summary = UpdatedVisibility {
        data: std::fs::canonicalize(&after.root)
            .unwrap_or_else(|_| after.root.clone())
            .display()
            .to_string(),
        definition: "the update's visibility: the previous run's (moved with the identified \
                     instances) and the new views' per voxel, the better of the two"
            .into(),
        from_update: update.display().to_string(),
    };
    super::write_json(&next.join(artifact::VISIBILITY_SUMMARY), &summary)
}
