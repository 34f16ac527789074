//! What a run folder holds, loaded as far as it exists (a partial run shows what it has), and
//! the modification times that tell the inspector to reload.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;

use ingrid::action::ActionPlan;
use ingrid::artifact;
use ingrid::data::Dataset;
use ingrid::field::io::{FieldFile, load_field};
use ingrid::field::points::SurfacePoints;
use ingrid::identify::InstancesFile;
use ingrid::pipeline::{EvalReport, InputChecker, Run, UPDATED_SUMMARY};
use ingrid::tree::Tree;
use ingrid::visibility::VisibilityField;

/// The files the inspector reads, relative to the run folder.
pub const WATCHED: [&str; 12] = [
    artifact::FIELD,
    artifact::FIT,
    artifact::POINTS,
    artifact::TREE,
    artifact::VISIBILITY,
    artifact::ACTIONS,
    artifact::EXECUTION,
    artifact::INSTANCES,
    "update/field.safetensors",
    artifact::EVAL,
    artifact::TREE_EVAL,
    artifact::PROVENANCE,
];

#[derive(Default)]
pub struct RunFiles {
    pub dataset: Option<Arc<Dataset>>,
    pub run: Option<PathBuf>,
    pub field: Option<Arc<FieldFile>>,
    pub points: Option<Arc<SurfacePoints>>,
    pub tree: Option<Tree>,
    pub visibility: Option<Arc<VisibilityField>>,
    pub actions: Option<ActionPlan>,
    pub instances: Option<InstancesFile>,
    pub updated: Option<Arc<FieldFile>>,
    pub eval: Option<EvalReport>,
    /// Why a file that exists could not be read.
    pub problems: Vec<String>,
    stamps: Vec<Option<SystemTime>>,
}

fn stamps(run: Option<&Path>) -> Vec<Option<SystemTime>> {
    WATCHED
        .iter()
        .map(|f| {
            run.and_then(|r| std::fs::metadata(r.join(f)).ok())
                .and_then(|m| m.modified().ok())
        })
        .collect()
}

/// `load`'s result once the inputs of the run's `name` are checked; either error as text.
fn checked<T, E: std::fmt::Display>(
    checker: &mut Result<InputChecker, String>,
    name: &str,
    load: impl FnOnce() -> Result<T, E>,
) -> Result<T, String> {
    match checker {
        Ok(c) => c.check(name).map_err(|e| e.to_string())?,
        Err(e) => return Err(e.clone()),
    }
    load().map_err(|e| e.to_string())
}

impl RunFiles {
    pub fn load(dataset: &Path, run: Option<&Path>) -> Self {
        let mut out = RunFiles {
            run: run.map(Into::into),
            stamps: stamps(run),
            ..Default::default()
        };
        match Dataset::open(dataset) {
            Ok(d) => out.dataset = Some(Arc::new(d)),
            Err(e) => out.problems.push(e.to_string()),
        }
        let Some(run) = run else { return out };
        let mut keep = |what: String| out.problems.push(what);
        // an artifact whose inputs changed since it was made is shown as a problem, not read
        let mut checker = InputChecker::open(run).map_err(|e| e.to_string());
        let run = Run::at(run);
        let exists = |f: &str| run.has(f);
        if exists(artifact::FIELD) {
            match load_field(&run.file(artifact::FIELD)) {
                Ok(f) => out.field = Some(Arc::new(f)),
                Err(e) => keep(e.to_string()),
            }
        }
        if exists(artifact::POINTS) {
            match checked(&mut checker, artifact::POINTS, || run.points()) {
                Ok(p) => out.points = Some(Arc::new(p)),
                Err(e) => keep(e),
            }
        }
        if let (true, Some(p)) = (exists(artifact::TREE), &out.points) {
            match checked(&mut checker, artifact::TREE, || run.tree(p.positions.len())) {
                Ok(t) => out.tree = Some(t),
                Err(e) => keep(e),
            }
        }
        if exists(artifact::VISIBILITY) {
            match checked(&mut checker, artifact::VISIBILITY, || run.visibility()) {
                Ok(v) => out.visibility = Some(Arc::new(v)),
                Err(e) => keep(e),
            }
        }
        if let (true, Some(t)) = (exists(artifact::ACTIONS), &out.tree) {
            match checked(&mut checker, artifact::ACTIONS, || run.actions(t)) {
                Ok(a) => out.actions = Some(a),
                Err(e) => keep(e),
            }
        }
        if let (true, Some(t)) = (exists(artifact::INSTANCES), &out.tree) {
            match checked(&mut checker, artifact::INSTANCES, || run.instances(t)) {
                Ok(i) => out.instances = Some(i),
                Err(e) => keep(e),
            }
        }
        if exists("update/field.safetensors") {
            let updated = checked(&mut checker, UPDATED_SUMMARY, || {
                load_field(&run.updated().file(artifact::FIELD))
            });
            match updated {
                Ok(f) => out.updated = Some(Arc::new(f)),
                Err(e) => keep(e),
            }
        }
        if exists(artifact::EVAL) {
            match checked(&mut checker, artifact::EVAL, || run.eval()) {
                Ok(e) => out.eval = Some(e),
                Err(e) => keep(e),
            }
        }
        out
    }

    /// Whether any watched file appeared, changed or went away since loading.
    pub fn changed(&self) -> bool {
        stamps(self.run.as_deref()) != self.stamps
    }
}
