//! `RUN/fit.json`: the training report, the fitted field's figures on the dataset's eval
//! frames, and the dataset it was fitted on. Written last by the fit stage (a field without it
//! is an unfinished fit); read back by the stages that check their dataset against the fit's
//! (`fit_stage::check_fitted_on`), by `update` (the fit's settings) and by the demo.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::eval::{EvalFigures, FeatureFigures};
use crate::field::train::fit::FitReport;

/// The fitted field's figures on the eval frames.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FitEval {
    #[serde(flatten)]
    pub figures: EvalFigures,
    /// The 1-NN object accuracy of each feature level (when the fit trains features).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub features: Option<Vec<FeatureFigures>>,
}

/// `RUN/fit.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FitFile {
    #[serde(flatten)]
    pub report: FitReport,
    pub eval: FitEval,
    /// The dataset folder as given to `fit`; absent in runs fitted before it was recorded.
    #[serde(default)]
    pub data: Option<String>,
    /// FNV-1a of its transforms.json (`data::read::fingerprint`); absent likewise, and then
    /// any dataset is accepted.
    #[serde(default)]
    pub data_fingerprint: Option<String>,
}

#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct FitFileError {
    pub path: PathBuf,
    pub message: String,
}

pub fn read_fit(path: &Path) -> Result<FitFile, FitFileError> {
    crate::input::read_json(path).map_err(|e| FitFileError {
        path: path.into(),
        message: e.to_string(),
    })
}

/// Writes fit.json atomically.
pub fn write_fit(path: &Path, fit: &FitFile) -> Result<(), FitFileError> {
    crate::atomic::write_json(path, fit).map_err(|e| FitFileError {
        path: path.into(),
        message: e.to_string(),
    })
}
