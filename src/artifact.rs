//! The file names of a run folder's artifacts, in pipeline order (docs/run-folder.md): the
//! one place that spells them, so that the stages, the CLI, the inspector and the demo agree.
//! The names are a contract with users' scripts and robots: never rename one.

/// The fitted grids (`field::io`).
pub const FIELD: &str = "field.safetensors";
/// The fit's report, eval figures and dataset (`pipeline::fit_file::FitFile`); written last.
pub const FIT: &str = "fit.json";
/// The surface points (`field::points`), and the same as a PLY for viewers.
pub const POINTS: &str = "points.safetensors";
pub const POINTS_PLY: &str = "points.ply";
/// The instance candidate tree (`tree::read_tree`) and its scores against ground truth.
pub const TREE: &str = "tree.json";
pub const TREE_EVAL: &str = "tree_eval.json";
/// The visibility field and its summary (`pipeline::VisibilitySummary`).
pub const VISIBILITY: &str = "visibility.safetensors";
pub const VISIBILITY_SUMMARY: &str = "visibility.json";
/// The action sweep and each component's choice (`action::ActionPlan`).
pub const ACTIONS: &str = "actions.json";
/// What `execute` did (`robot::execution::ExecutionFile`), the changed scene, the first
/// action's trajectory (the next components' are `trajectory_2.csv`, ...).
pub const EXECUTION: &str = "execution.json";
pub const AFTER_SCENE: &str = "after_scene.json";
pub const TRAJECTORY: &str = "trajectory.csv";
/// The identified instances (`identify::InstancesFile`), and the run's points labelled with
/// INGRID's answer (`identify::labelled_ply`).
pub const INSTANCES: &str = "instances.json";
pub const INSTANCES_PLY: &str = "instances.ply";
/// A folder: a mesh per instance of the answer, `instance_K.obj` (`identify::instance_mesh`).
pub const MESHES: &str = "meshes";
/// A folder: the updated run (`RUN/update/`: its field, visibility and `update.json`).
pub const UPDATE_DIR: &str = "update";
/// In the updated run's folder (`RUN/update/`): what the update did.
pub const UPDATE_SUMMARY: &str = "update.json";
/// What each artifact was made from: its inputs' content hashes (`pipeline::check_inputs`).
pub const PROVENANCE: &str = "provenance.json";
/// Tables I and II (`pipeline::EvalReport`) and the report.
pub const EVAL: &str = "eval.json";
pub const REPORT: &str = "report.md";

/// Every artifact name above, in pipeline order.
pub const ALL: [&str; 19] = [
    FIELD,
    FIT,
    POINTS,
    POINTS_PLY,
    TREE,
    TREE_EVAL,
    VISIBILITY,
    VISIBILITY_SUMMARY,
    ACTIONS,
    EXECUTION,
    AFTER_SCENE,
    TRAJECTORY,
    INSTANCES,
    INSTANCES_PLY,
    MESHES,
    UPDATE_SUMMARY,
    EVAL,
    REPORT,
    PROVENANCE,
];

#[cfg(test)]
mod tests {
    /// docs/run-folder.md names every artifact, and every run file it names is one (or one of
    /// the few names derived from them).
    #[test]
    fn the_run_folder_page_names_exactly_the_artifacts() {
        let page = include_str!("../docs/run-folder.md");
        for name in super::ALL {
            assert!(
                page.contains(&format!("`{name}`")),
                "docs/run-folder.md lacks `{name}`"
            );
        }
        // a failed execution's record, and render-field's palette (in its own folder)
        let derived = ["execution_failed.json", "scales.json"];
        let named = page.split('`').skip(1).step_by(2);
        for quoted in named {
            let file = quoted.trim_start_matches("update/");
            let run_file = [".json", ".safetensors", ".ply", ".csv", ".md"]
                .iter()
                .any(|ext| file.ends_with(ext))
                && !file.contains(['/', '*', ' ']);
            assert!(
                !run_file || super::ALL.contains(&file) || derived.contains(&file),
                "docs/run-folder.md names `{quoted}`, which is not in ingrid::artifact"
            );
        }
    }
}
