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
/// The identified instances (`identify::InstancesFile`).
pub const INSTANCES: &str = "instances.json";
/// In the updated run's folder (`RUN/update/`): what the update did.
pub const UPDATE_SUMMARY: &str = "update.json";
/// Tables I and II (`pipeline::EvalReport`) and the report.
pub const EVAL: &str = "eval.json";
pub const REPORT: &str = "report.md";
