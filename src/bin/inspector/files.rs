//! What a run folder holds, loaded as far as it exists (a partial run shows what it has), and
//! the modification times that tell the inspector to reload.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;

use ingrid::action::{ActionPlan, read_action_plan};
use ingrid::data::Dataset;
use ingrid::field::io::{FieldFile, load_field};
use ingrid::field::points::{SurfacePoints, read_safetensors};
use ingrid::identify::{InstancesFile, read_instances};
use ingrid::pipeline::{EvalReport, read_eval};
use ingrid::tree::{Tree, read_tree};
use ingrid::visibility::{VisibilityField, load_visibility};

/// The files the inspector reads, relative to the run folder.
pub const WATCHED: [&str; 11] = [
    "field.safetensors",
    "fit.json",
    "points.safetensors",
    "tree.json",
    "visibility.safetensors",
    "actions.json",
    "execution.json",
    "instances.json",
    "update/field.safetensors",
    "eval.json",
    "tree_eval.json",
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
        let exists = |f: &str| run.join(f).exists();
        if exists("field.safetensors") {
            match load_field(&run.join("field.safetensors")) {
                Ok(f) => out.field = Some(Arc::new(f)),
                Err(e) => keep(e.to_string()),
            }
        }
        if exists("points.safetensors") {
            match read_safetensors(&run.join("points.safetensors")) {
                Ok(p) => out.points = Some(Arc::new(p)),
                Err(e) => keep(e.to_string()),
            }
        }
        if let (true, Some(p)) = (exists("tree.json"), &out.points) {
            match read_tree(&run.join("tree.json"), p.positions.len()) {
                Ok(t) => out.tree = Some(t),
                Err(e) => keep(e.to_string()),
            }
        }
        if exists("visibility.safetensors") {
            match load_visibility(&run.join("visibility.safetensors")) {
                Ok(v) => out.visibility = Some(Arc::new(v)),
                Err(e) => keep(e.to_string()),
            }
        }
        if let (true, Some(t)) = (exists("actions.json"), &out.tree) {
            match read_action_plan(&run.join("actions.json"), t) {
                Ok(a) => out.actions = Some(a),
                Err(e) => keep(e.to_string()),
            }
        }
        if let (true, Some(t)) = (exists("instances.json"), &out.tree) {
            match read_instances(&run.join("instances.json"), t.nodes.len()) {
                Ok(i) => out.instances = Some(i),
                Err(e) => keep(e.to_string()),
            }
        }
        if exists("update/field.safetensors") {
            match load_field(&run.join("update/field.safetensors")) {
                Ok(f) => out.updated = Some(Arc::new(f)),
                Err(e) => keep(e.to_string()),
            }
        }
        if exists("eval.json") {
            match read_eval(&run.join("eval.json")) {
                Ok(e) => out.eval = Some(e),
                Err(e) => keep(e.to_string()),
            }
        }
        out
    }

    /// Whether any watched file appeared, changed or went away since loading.
    pub fn changed(&self) -> bool {
        stamps(self.run.as_deref()) != self.stamps
    }
}
