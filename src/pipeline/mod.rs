//! Stages run from and to a run folder (docs/run-folder.md): each reads the artifacts of the
//! stages before it and writes its own, so every CLI step can resume from files.

mod plan_stage;
mod tree_stage;
mod visibility_stage;

pub use plan_stage::{PlanInputs, run_plan_stage};
pub use tree_stage::{
    TreeStage, TreeStageSettings, load_or_extract_points, run_tree_stage, write_tree_eval,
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
    Data(#[from] crate::data::DataError),
    #[error(transparent)]
    Field(#[from] crate::field::FieldError),
    #[error("{0}")]
    Settings(String),
    #[error("{}: {message}", path.display())]
    Run { path: PathBuf, message: String },
}
