//! The dataset format (docs/dataset-format.md): nerfstudio's transforms.json plus normals, three
//! mask levels and, for evaluation, depth and instance images. Read, validated and written here.

pub mod arrays;
pub mod check;
pub mod format;
pub mod import;
pub mod preview;
pub mod read;
pub mod source;
pub mod write;

pub use format::{FrameJson, GtObject, IngridMeta, MaskPaths, Split, TransformsJson};
pub use read::{Dataset, Frame, FrameImages};
pub use source::RenderSource;
pub use write::DatasetWriter;

use std::path::PathBuf;

/// A bad dataset: names the file and the field.
#[derive(Debug, thiserror::Error)]
#[error("{}: {field}: {message}", file.display())]
pub struct DataError {
    pub file: PathBuf,
    pub field: String,
    pub message: String,
    /// What the user can do about it, for the front end to word (`base::remedy`).
    pub remedy: Option<crate::base::Remedy>,
}

impl DataError {
    pub fn new(
        file: impl Into<PathBuf>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            file: file.into(),
            field: field.into(),
            message: message.into(),
            remedy: None,
        }
    }

    /// The same error with `remedy`.
    pub fn with_remedy(self, remedy: crate::base::Remedy) -> Self {
        Self {
            remedy: Some(remedy),
            ..self
        }
    }
}
