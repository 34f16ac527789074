//! Stages run from and to a run folder (docs/run-folder.md): each reads the artifacts of the
//! stages before it and writes its own, so every CLI step can resume from files.

mod tree_stage;

pub use tree_stage::{
    TreeStage, TreeStageSettings, load_or_extract_points, run_tree_stage, write_tree_eval,
};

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
    #[error("{0}")]
    Settings(String),
    #[error("{}: {message}", path.display())]
    Run { path: PathBuf, message: String },
}
