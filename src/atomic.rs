//! Outputs are written to a temporary sibling and renamed into place, so that a failed or
//! interrupted stage never leaves a half-written artifact under the final name.

use std::path::{Path, PathBuf};

/// `path` with `.partial` appended to its file name.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// Writes `bytes` to `path` atomically.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = partial_path(path);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

/// Copies `from` to `to` atomically.
pub fn copy(from: &Path, to: &Path) -> std::io::Result<()> {
    let tmp = partial_path(to);
    std::fs::copy(from, &tmp)?;
    std::fs::rename(&tmp, to)
}

/// Why `write_json` wrote nothing (the callers add the path).
#[derive(Debug, thiserror::Error)]
pub enum WriteJsonError {
    #[error("{0}")]
    Serialize(#[from] serde_json::Error),
    #[error("{0}")]
    Write(#[from] std::io::Error),
}

/// Writes `value` as pretty JSON to `path` atomically (the callers add the path to the error).
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), WriteJsonError> {
    let text = serde_json::to_string_pretty(value)?;
    Ok(write(path, text.as_bytes())?)
}
