//! The run folder as a type: one typed reader per artifact, the file names of
//! `crate::artifact`, the check of what each artifact was made from (`check`, `inputs.rs`:
//! a reader of artifacts checks them first, once for all it reads, as every stage does), and
//! the updated run inside it (`RUN/update/`). The stages write the artifacts atomically
//! (`crate::atomic`). A `Run` dereferences to its folder's path, so every stage function,
//! which takes the run's path, takes a `Run` too.
//!
//! | file | type | written by |
//! |---|---|---|
//! | `field.safetensors` | `field::io::FieldFile` | `fit` (`run_fit_stage`), `update` (in `update/`) |
//! | `fit.json` | `fit_file::FitFile` | `fit` |
//! | `points.safetensors` | `field::points::SurfacePoints` | `points`, `tree` |
//! | `tree.json` | `tree::Tree` | `tree` |
//! | `tree_eval.json` | `eval::TreeEval` | `tree --data` |
//! | `visibility.safetensors` | `visibility::VisibilityField` | `visibility`, `update` |
//! | `visibility.json` | `VisibilityFile` | `visibility`, `next_run` |
//! | `actions.json` | `action::ActionPlan` | `plan` |
//! | `execution.json` | `robot::execution::ExecutionFile` | `execute` |
//! | `instances.json` | `identify::InstancesFile` | `update` |
//! | `update/update.json` | `UpdateFile` | `update` |
//! | `eval.json` | `EvalReport` | `eval` |
//! | `provenance.json` | `Provenance` | every stage above |

use std::ops::Deref;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::StageError;
use super::eval_stage::{EvalReport, read_eval};
use super::fit_file::{FitFile, read_fit};
use super::update_stage::UpdateFile;
use super::visibility_stage::VisibilitySummary;
use crate::action::{ActionPlan, read_action_plan};
use crate::artifact;
use crate::field::io::FieldFile;
use crate::field::points::{SurfacePoints, read_safetensors};
use crate::identify::{InstancesFile, read_instances};
use crate::robot::execution::{ExecutionFile, read_execution};
use crate::tree::{Tree, read_tree};
use crate::visibility::{VisibilityField, load_visibility};

/// `RUN/provenance.json`: artifact name -> (input name -> content hash).
pub type Provenance =
    std::collections::BTreeMap<String, std::collections::BTreeMap<String, String>>;

/// `RUN/visibility.json`: the summary `visibility` writes, or, in a run made by `next_run` from
/// an update, where its visibility came from.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum VisibilityFile {
    Computed(VisibilitySummary),
    Updated(super::next_run::UpdatedVisibility),
    /// One with other keys (an earlier version's), read for the dataset it names only.
    Other {
        data: String,
    },
}

impl VisibilityFile {
    /// The dataset the visibility was computed from.
    pub fn data(&self) -> &str {
        match self {
            VisibilityFile::Computed(s) => &s.data,
            VisibilityFile::Updated(u) => &u.data,
            VisibilityFile::Other { data } => data,
        }
    }
}

/// A run folder (`fit --out`, `--run` of every later stage).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Run {
    dir: PathBuf,
}

impl Deref for Run {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.dir
    }
}

impl AsRef<Path> for Run {
    fn as_ref(&self) -> &Path {
        &self.dir
    }
}

impl Run {
    /// The run folder at `dir` (nothing is read or created).
    pub fn at(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The path of the artifact `name` (one of `crate::artifact`'s).
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Whether the artifact `name` exists.
    pub fn has(&self, name: &str) -> bool {
        self.file(name).exists()
    }

    /// The updated run inside this one (`RUN/update/`: its field, visibility and update.json).
    pub fn updated(&self) -> Run {
        Run::at(self.dir.join(artifact::UPDATE_DIR))
    }

    /// Refuses the artifacts `made` when what they were made from changed since, directly or
    /// further up the chain (`provenance.json`; artifacts without a record pass).
    pub fn check(&self, made: &[&str]) -> Result<(), StageError> {
        super::check_all_inputs(self, made)
    }

    /// field.safetensors, refused while it is an unfinished fit (no fit.json or update.json
    /// beside it).
    pub fn field(&self) -> Result<FieldFile, StageError> {
        super::load_run_field(self)
    }

    /// fit.json.
    pub fn fit(&self) -> Result<FitFile, StageError> {
        Ok(read_fit(&self.file(artifact::FIT))?)
    }

    /// points.safetensors.
    pub fn points(&self) -> Result<SurfacePoints, StageError> {
        Ok(read_safetensors(&self.file(artifact::POINTS))?)
    }

    /// tree.json over `point_count` points (the run's points).
    pub fn tree(&self, point_count: usize) -> Result<Tree, StageError> {
        Ok(read_tree(&self.file(artifact::TREE), point_count)?)
    }

    /// tree_eval.json.
    pub fn tree_eval(&self) -> Result<crate::eval::TreeEval, StageError> {
        self.json(artifact::TREE_EVAL)
    }

    /// visibility.safetensors.
    pub fn visibility(&self) -> Result<VisibilityField, StageError> {
        Ok(load_visibility(&self.file(artifact::VISIBILITY))?)
    }

    /// visibility.json.
    pub fn visibility_summary(&self) -> Result<VisibilityFile, StageError> {
        self.json(artifact::VISIBILITY_SUMMARY)
    }

    /// actions.json, whose nodes must be `tree`'s.
    pub fn actions(&self, tree: &Tree) -> Result<ActionPlan, StageError> {
        Ok(read_action_plan(&self.file(artifact::ACTIONS), tree)?)
    }

    /// execution.json.
    pub fn execution(&self) -> Result<ExecutionFile, StageError> {
        Ok(read_execution(&self.file(artifact::EXECUTION))?)
    }

    /// instances.json over `tree`'s nodes.
    pub fn instances(&self, tree: &Tree) -> Result<InstancesFile, StageError> {
        Ok(read_instances(
            &self.file(artifact::INSTANCES),
            tree.nodes.len(),
        )?)
    }

    /// update/update.json.
    pub fn update_summary(&self) -> Result<UpdateFile, StageError> {
        self.updated().json(artifact::UPDATE_SUMMARY)
    }

    /// eval.json.
    pub fn eval(&self) -> Result<EvalReport, StageError> {
        read_eval(&self.file(artifact::EVAL))
    }

    /// provenance.json (empty when the run has none).
    pub fn provenance(&self) -> Result<Provenance, StageError> {
        if !self.has(artifact::PROVENANCE) {
            return Ok(Provenance::new());
        }
        self.json(artifact::PROVENANCE)
    }

    fn json<T: serde::de::DeserializeOwned>(&self, name: &str) -> Result<T, StageError> {
        let path = self.file(name);
        crate::input::read_json(&path).map_err(|e| StageError::Run {
            path,
            message: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visibility_json_of_each_kind_reads_as_its_variant() {
        let computed = serde_json::json!({
            "rays": 10, "seconds": 0.5, "device": "cpu", "object_voxels": 3,
            "mean_visibility": 0.7, "low_voxels": 1, "low_fraction": 0.33, "low_threshold": 0.5,
            "surface_alpha": 0.5, "pictures": [], "definition": "U", "data": "/d/before"
        });
        let updated = serde_json::json!({
            "data": "/d/after", "definition": "the update's", "from_update": "/r/update"
        });
        let older = serde_json::json!({ "data": "/d/old", "rays": 10 });
        let read = |v: serde_json::Value| serde_json::from_value::<VisibilityFile>(v).unwrap();
        assert!(matches!(
            read(computed.clone()),
            VisibilityFile::Computed(_)
        ));
        assert!(matches!(read(updated), VisibilityFile::Updated(_)));
        assert!(matches!(read(older), VisibilityFile::Other { .. }));
        assert_eq!(read(computed).data(), "/d/before");
        assert!(serde_json::from_value::<VisibilityFile>(serde_json::json!({"rays": 1})).is_err());
    }

    #[test]
    fn the_updated_run_is_the_update_folder() {
        let run = Run::at("/r");
        assert_eq!(
            run.updated().file(artifact::UPDATE_SUMMARY),
            Path::new("/r").join(super::super::UPDATED_SUMMARY)
        );
        assert_eq!(&*run, Path::new("/r"));
    }

    /// The table of this module's documentation names the type each reader returns, and
    /// docs/run-folder.md holds the same table.
    #[test]
    fn the_type_table_is_the_readers_and_is_in_the_docs() {
        fn read<T, E>(_: impl Fn(&Run) -> Result<T, E>) -> &'static str {
            std::any::type_name::<T>()
        }
        let tree = |r: &Run| r.tree(0);
        let readers = [
            (artifact::FIELD, read(Run::field)),
            (artifact::FIT, read(Run::fit)),
            (artifact::POINTS, read(Run::points)),
            (artifact::TREE, read(tree)),
            (artifact::TREE_EVAL, read(Run::tree_eval)),
            (artifact::VISIBILITY, read(Run::visibility)),
            (artifact::VISIBILITY_SUMMARY, read(Run::visibility_summary)),
            (artifact::ACTIONS, read(|r: &Run| r.actions(&tree(r)?))),
            (artifact::EXECUTION, read(Run::execution)),
            (artifact::INSTANCES, read(|r: &Run| r.instances(&tree(r)?))),
            (artifact::UPDATE_SUMMARY, read(Run::update_summary)),
            (artifact::EVAL, read(Run::eval)),
            (artifact::PROVENANCE, read(Run::provenance)),
        ];
        let module = include_str!("run.rs");
        let rows: Vec<&str> = module
            .lines()
            .filter_map(|l| l.strip_prefix("//! | `"))
            .map(|l| l.trim_end())
            .collect();
        assert_eq!(rows.len(), readers.len(), "one row per reader: {rows:?}");
        let page = include_str!("../../docs/run-folder.md");
        for (file, type_name) in readers {
            let row = rows
                .iter()
                .find(|r| {
                    r.trim_start_matches("update/")
                        .starts_with(&format!("{file}`"))
                })
                .unwrap_or_else(|| panic!("no row for {file}"));
            let named = row.split('`').nth(2).unwrap();
            // the table may name a re-export (`eval::TreeEval` for `eval::methods::TreeEval`):
            // its segments in order among the type's, ending with its name
            // (a type alias has no name of its own at run time)
            let mut segments = type_name.split("::");
            let same = named.split("::").all(|n| segments.any(|s| s == n))
                && segments.next().is_none()
                || named == "Provenance" && type_name == std::any::type_name::<Provenance>();
            assert!(
                same,
                "{file}: the table says `{named}`, the reader returns {type_name}"
            );
            assert!(
                page.contains(&format!("| `{row}")),
                "docs/run-folder.md lacks the row of {file}: | `{row}"
            );
        }
    }
}
