//! Stages run from and to a run folder (docs/run-folder.md): each reads the artifacts of the
//! stages before it and writes its own, so every CLI step can resume from files.

mod answer_files;
mod eval_stage;
mod execute_stage;
pub mod fit_file;
mod fit_stage;
mod inputs;
mod interact;
mod next_run;
mod plan_stage;
mod points_stage;
mod provenance;
mod remedy;
mod render_field_stage;
mod report;
mod report_plots;
mod run;
mod simulated_world;
mod tree_stage;
mod update_stage;
mod visibility_stage;

/// Moved to `crate::base`; this path keeps working.
pub use crate::base::palette;
pub use eval_stage::{
    EvalReport, EvalSettings, Table1Row, Table2Row, read_eval, run_eval_and_report, run_eval_stage,
};
pub use execute_stage::{
    Execution, FAILED_EXECUTION, MADE_FROM_THE_EXECUTION, MAX_ACTIONS_TRIED, run_execute_stage,
};
pub use fit_stage::{
    FitOutcome, MADE_FROM_THE_FIELD, check_dataset, check_fit_target, invalidate_run,
    load_run_field, run_fit_stage,
};
pub use inputs::{
    InputChecker, check_all_inputs, check_inputs, record_inputs, record_inputs_of_all,
};
pub use interact::{
    Event, Interaction, InteractionError, InteractionPaths, InteractionSettings, Stage, interact,
};
pub use next_run::next_run;
pub use plan_stage::{PlanInputs, run_plan_stage};
pub use points_stage::{PointsStage, run_points_stage};
pub use provenance::{Rewrite, check_rewrite, made_from, remove_made_from};
pub use remedy::{Maker, Remedy, Spelling, remedy_of};
pub use render_field_stage::run_render_field_stage;
pub use run::{Provenance, Run, VisibilityFile};
pub use tree_stage::{
    TreeStage, TreeStageSettings, load_or_extract_points, load_points_and_tree, run_tree_stage,
    write_tree_eval,
};
pub use update_stage::{
    RunState, UPDATED_SUMMARY, UpdateFile, UpdateResult, UpdateSettings, UpdateTimes,
    check_views as check_update_views, run_update_stage, update,
};
pub use visibility_stage::{LOW_VISIBILITY, VisibilitySummary, run_visibility_stage};

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error(transparent)]
    FieldFile(#[from] crate::field::io::FieldFileError),
    #[error(transparent)]
    Cluster(#[from] crate::cluster::ClusterError),
    #[error(transparent)]
    TreeFile(#[from] crate::tree::TreeFileError),
    #[error(transparent)]
    ActionPlanFile(#[from] crate::action::ActionPlanFileError),
    #[error(transparent)]
    GeometryEval(#[from] crate::eval::GeometryEvalError),
    #[error(transparent)]
    FitFile(#[from] fit_file::FitFileError),
    #[error(transparent)]
    ExecutionFile(#[from] crate::robot::execution::ExecutionFileError),
    #[error(transparent)]
    Data(#[from] crate::data::DataError),
    #[error(transparent)]
    InstancesFile(#[from] crate::identify::InstancesFileError),
    #[error(transparent)]
    Field(#[from] crate::field::FieldError),
    #[error(transparent)]
    Fit(#[from] crate::field::train::fit::FitError),
    #[error(transparent)]
    Overrides(#[from] crate::settings::OverrideError),
    #[cfg(feature = "sim")]
    #[error(transparent)]
    Scene(#[from] crate::world::scene::SceneError),

    /// Identification from the after-dataset `after` failed (`error`, not `source`: the
    /// message holds it, and `{:#}` would print it twice).
    #[error("{}: {error}", after.display())]
    Identify {
        after: PathBuf,
        error: crate::identify::IdentifyError,
    },
    #[error("{0}")]
    Settings(String),
    #[error("{}: {message}", path.display())]
    Run { path: PathBuf, message: String },
    /// A refusal the user can put right by `remedy` (a missing or stale artifact, or one that
    /// only `overwrite` may replace), which each front end words its own way (`remedy_of`).
    #[error("{}: {message}", path.display())]
    Refused {
        path: PathBuf,
        message: String,
        remedy: Remedy,
    },
}

impl StageError {
    /// What the user can do about it, when the library knows.
    pub fn remedy(&self) -> Option<Remedy> {
        match self {
            StageError::Refused { remedy, .. } => Some(remedy.clone()),
            StageError::ActionPlanFile(e) => e.remedy.clone(),
            StageError::Data(e) => e.remedy.clone(),
            _ => None,
        }
    }
}

/// The refusal of `path` for `message`, which `remedy` puts right.
pub(crate) fn refused(
    path: &std::path::Path,
    message: impl Into<String>,
    remedy: Remedy,
) -> StageError {
    StageError::Refused {
        path: path.into(),
        message: message.into(),
        remedy,
    }
}

/// A run folder's file that cannot be used, and why.
pub(crate) fn run_error(path: &std::path::Path, message: impl Into<String>) -> StageError {
    StageError::Run {
        path: path.into(),
        message: message.into(),
    }
}

/// Writes `value` as pretty JSON to `path` atomically.
pub(crate) fn write_json<T: serde::Serialize>(
    path: &std::path::Path,
    value: &T,
) -> Result<(), StageError> {
    crate::atomic::write_json(path, value).map_err(|e| StageError::Run {
        path: path.into(),
        message: e.to_string(),
    })
}
