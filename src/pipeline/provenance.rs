//! Which artifacts of a run are made from which (docs/run-folder.md). A stage that rewrites an
//! artifact refuses while the run holds artifacts made from the old one, or, told to
//! overwrite, removes them first: no later stage reads a plan made from another tree, or an
//! execution made from another plan.

use std::path::{Path, PathBuf};

use super::StageError;
use super::execute_stage::made_from_the_execution;
use super::fit_stage::remove_artifacts;
use crate::artifact;

/// An artifact that a stage after `fit` rewrites.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rewrite {
    /// `points` (points.safetensors, points.ply)
    Points,
    /// `tree` (tree.json)
    Tree,
    /// `visibility` (visibility.safetensors)
    Visibility,
    /// `plan` (actions.json)
    Plan,
}

impl Rewrite {
    pub fn file(self) -> &'static str {
        match self {
            Self::Points => artifact::POINTS,
            Self::Tree => artifact::TREE,
            Self::Visibility => artifact::VISIBILITY,
            Self::Plan => artifact::ACTIONS,
        }
    }

    /// The artifacts made from this one before the execution; everything made from the
    /// execution (`MADE_FROM_THE_EXECUTION`) comes from all of them through the plan.
    fn made_from(self) -> &'static [&'static str] {
        match self {
            Self::Points => &[artifact::TREE, artifact::TREE_EVAL, artifact::ACTIONS],
            Self::Tree | Self::Visibility => &[artifact::ACTIONS],
            Self::Plan => &[],
        }
    }
}

/// The names of the artifacts of `run` that are made from its `what` and would be stale once
/// it is rewritten.
pub fn made_from(run: &Path, what: Rewrite) -> Vec<String> {
    // the execution's records are listed only where they exist
    let execution = made_from_the_execution(run);
    what.made_from()
        .iter()
        .map(|&name| name.to_string())
        .filter(|name| std::fs::symlink_metadata(run.join(name)).is_ok())
        .chain(execution)
        .collect()
}

/// Refuses to rewrite `what` in `run` while artifacts made from it exist, unless
/// `overwrite`. Called before the stage's work, so a refusal costs nothing.
pub fn check_rewrite(run: &Path, what: Rewrite, overwrite: bool) -> Result<(), StageError> {
    let stale = made_from(run, what);
    if overwrite || stale.is_empty() {
        return Ok(());
    }
    let message = format!(
        "holds {} made from its {} (work in a copy of the run to keep them)",
        stale.join(", "),
        what.file()
    );
    let does = format!("remove them and write a new {}", what.file());
    Err(super::refused(run, message, super::Remedy::Overwrite(does)))
}

/// Removes the artifacts made from `what` (right before the new one is written); returns
/// what it removed.
pub fn remove_made_from(run: &Path, what: Rewrite) -> Result<Vec<PathBuf>, StageError> {
    remove_artifacts(run, made_from(run, what).iter().map(String::as_str))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rewrite_refuses_while_later_artifacts_exist_and_overwrite_removes_only_them() {
        let tmp = tempfile::tempdir().unwrap();
        let run = tmp.path();
        for f in [
            artifact::TREE,
            artifact::ACTIONS,
            artifact::EXECUTION,
            "trajectory_2.csv",
            "notes.txt",
        ] {
            std::fs::write(run.join(f), "x").unwrap();
        }
        std::fs::create_dir(run.join("update")).unwrap();
        // nothing is made from the execution's own inputs but the execution's records
        assert_eq!(
            made_from(run, Rewrite::Plan).len(),
            3,
            "{:?}",
            made_from(run, Rewrite::Plan)
        );
        let err = check_rewrite(run, Rewrite::Tree, false).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains(artifact::ACTIONS) && text.contains(artifact::EXECUTION),
            "{text}"
        );
        assert!(
            matches!(err.remedy(), Some(crate::pipeline::Remedy::Overwrite(_))),
            "{err:?}"
        );
        assert!(check_rewrite(run, Rewrite::Tree, true).is_ok());
        let removed = remove_made_from(run, Rewrite::Tree).unwrap();
        assert_eq!(removed.len(), 4, "{removed:?}");
        for kept in [artifact::TREE, "notes.txt"] {
            assert!(run.join(kept).exists(), "{kept}");
        }
        assert!(check_rewrite(run, Rewrite::Tree, false).is_ok());
        // the points feed the tree too
        assert!(check_rewrite(run, Rewrite::Points, false).is_err());
    }
}
