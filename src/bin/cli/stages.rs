//! The commands of the interaction's stages before the update (`tree`, `visibility`, `plan`,
//! `execute`) and their printers, which the demo uses too.

use anyhow::bail;
use ingrid::artifact;
use ingrid::data::Dataset;
use ingrid::gpu::GpuContext;
use std::path::Path;
use std::path::PathBuf;

use anyhow::Result;
use ingrid::action::ActionPlan;
use ingrid::eval::{TreeEval, figure};
use ingrid::pipeline::{Execution, PlanInputs, Rewrite, TreeStage, VisibilitySummary};

use super::{print_removed, progress};

pub fn tree_command(
    run: &Path,
    data: Option<&Path>,
    settings: &ingrid::pipeline::TreeStageSettings,
    overwrite: bool,
) -> Result<()> {
    // open the dataset first: a bad --data fails before any work or output
    let data = data.map(Dataset::open).transpose()?;
    let stage = ingrid::pipeline::run_tree_stage(run, settings, overwrite)?;
    let json = super::output::json();
    // the tree is written and shown before its scores, which may still fail
    if !json {
        print_tree(run, &stage);
    }
    // the scores render the field's masks: a GPU context only when they are asked for
    let eval = data
        .map(|data| -> Result<TreeEval> {
            let ctx = GpuContext::new_installing_driver()?;
            Ok(ingrid::pipeline::write_tree_eval(&ctx, run, &data, &stage)?)
        })
        .transpose()?;
    let result = serde_json::json!({
        "tree": stage.tree,
        "levels": stage.levels,
        "tree_eval": eval,
    });
    super::output::result(&result, || {
        if let Some(eval) = &eval {
            print_tree_eval(run, eval);
        }
    })
}

/// The tree stage's levels, the tree and its counts.
pub fn print_tree(run: &Path, stage: &TreeStage) {
    print_removed(&stage.removed, Rewrite::Tree);
    if stage.extracted_points {
        eprintln!(
            "extracted {} surface points from the field -> {}",
            stage.points.positions.len(),
            run.join(artifact::POINTS).display()
        );
    }
    for l in &stage.levels {
        eprintln!(
            "{:>6}: {} clusters, {} noise points, HDBSCAN on {} points, {:.2} s{}",
            l.level,
            l.clusters,
            l.noise_points,
            l.sampled_points,
            l.seconds,
            l.note
                .as_ref()
                .map(|n| format!(" ({n})"))
                .unwrap_or_default()
        );
    }
    let tree = &stage.tree;
    print!("{}", tree.to_text());
    println!(
        "{} nodes, {} roots, {} leaves, {} connected components ({:.2} s) -> {}",
        tree.nodes.len(),
        tree.roots.len(),
        tree.leaves().count(),
        tree.components.len(),
        stage.seconds,
        run.join(artifact::TREE).display()
    );
}

/// Table II of the tree's levels on the dataset it was fitted on (RUN/tree_eval.json).
pub fn print_tree_eval(run: &Path, eval: &TreeEval) {
    println!("method   instances  precision  recall  mask_recall  (one-to-one: precision recall)");
    for m in &eval.methods {
        println!(
            "{:<8} {:>9}  {:>9}  {:>6}  {:>11}  ({} {})",
            m.method,
            m.instances,
            figure(m.precision),
            figure(m.recall),
            figure(m.mask_recall),
            figure(m.precision_one_to_one),
            figure(m.recall_one_to_one)
        );
    }
    println!(
        "({} view-object pairs for mask recall) -> {}",
        eval.mask_pairs,
        run.join(artifact::TREE_EVAL).display()
    );
}

pub fn visibility_command(
    run: &Path,
    data: &Path,
    frames: &[usize],
    overwrite: bool,
) -> Result<()> {
    let data = Dataset::open(data)?;
    let ctx = GpuContext::new_installing_driver()?;
    let bar = std::cell::OnceCell::new();
    let (_, summary) = ingrid::pipeline::run_visibility_stage(
        &ctx,
        run,
        &data,
        frames,
        overwrite,
        &mut |done, total| show_visibility(bar.get_or_init(|| visibility_bar(total)), done, total),
    )?;
    drop(bar);
    super::output::result(&summary, || print_visibility(run, &summary))
}

/// A progress bar over the visibility's `total` training rays (a line per tenth where there
/// is no bar).
pub fn visibility_bar(total: usize) -> progress::Progress {
    let tenth = (total as u64 / 10).max(1);
    progress::Progress::new("visibility", total as u64, "rays", tenth)
}

pub fn show_visibility(bar: &progress::Progress, done: usize, total: usize) {
    bar.set(done as u64, "", || {
        let percent = 100 * done / total.max(1);
        format!("visibility: {done} / {total} rays ({percent}%)")
    });
}

pub fn print_visibility(run: &Path, summary: &VisibilitySummary) {
    print_removed(&summary.removed, Rewrite::Visibility);
    println!(
        "visibility of {} object voxels from {} training rays in {:.2} s on {}: mean {:.3}, {} voxels ({:.1}%) below {} -> {}",
        summary.object_voxels,
        summary.rays,
        summary.seconds,
        summary.device,
        summary.mean_visibility,
        summary.low_voxels,
        100.0 * summary.low_fraction,
        summary.low_threshold,
        run.join(artifact::VISIBILITY).display()
    );
}

/// What the plan stage removed or computed first, the plan, and where it went.
pub fn print_plan_stage(run: &Path, plan: &ActionPlan, inputs: &PlanInputs) {
    print_removed(&inputs.removed, Rewrite::Plan);
    if inputs.computed_visibility {
        eprintln!(
            "computed the visibility field first ({})",
            run.join(artifact::VISIBILITY).display()
        );
    }
    if inputs.computed_tree {
        eprintln!(
            "built the tree first ({})",
            run.join(artifact::TREE).display()
        );
    }
    print_plan(plan);
    println!("-> {}", run.join(artifact::ACTIONS).display());
}

/// The executed move; an error where nothing was executed.
pub fn print_execution(run: &Path, e: &Execution) -> Result<()> {
    let f = &e.file;
    let path = run.join(artifact::EXECUTION);
    let Some(m) = f.first.as_ref().filter(|_| e.success) else {
        bail!(
            "execution failed: {} (see {})",
            f.failure.as_deref().unwrap_or("unknown"),
            path.display()
        );
    };
    if super::output::json() {
        return Ok(());
    }
    let grasp = m.grasp.as_ref();
    println!(
        "moved node #{} by {:.0} cm at {:.0} deg: grasp at {} (width {:.3} m), {:.1} s of motion planned in {:.2} s, PD tracking error max {:.4} rad{}{} -> {}",
        m.node,
        100.0 * m.distance_m,
        m.direction_deg,
        grasp.map_or("unknown".into(), |g| {
            let [x, y, z] = g.position;
            format!("({x:.3}, {y:.3}, {z:.3}) m")
        }),
        grasp.map_or(0.0, |g| g.width),
        m.duration_s,
        m.planning_seconds,
        m.tracking_error_max_rad,
        if f.fallbacks.is_empty() {
            String::new()
        } else {
            format!(", after {} fallbacks", f.fallbacks.len())
        },
        m.moved_object_ids
            .as_ref()
            .map(|ids| format!(", moved objects {ids:?}"))
            .unwrap_or_default(),
        path.display()
    );
    Ok(())
}

pub fn print_plan(plan: &ingrid::action::ActionPlan) {
    println!(
        "{} actions over {} targets, {} feasible; {} pixels rendered in {:.3} s on {} ({:.0} actions/s; {:.2} s in all)",
        plan.actions,
        plan.leaves.len(),
        plan.feasible_actions,
        plan.work_pixels,
        plan.render_seconds,
        plan.device,
        plan.feasible_actions as f64 / plan.render_seconds.max(1e-9),
        plan.seconds
    );
    if plan.components.is_empty() {
        println!("no feasible action: the tree has no nodes to move");
    }
    for c in &plan.components {
        match (c.node, c.displacement) {
            (Some(node), Some(d)) => println!(
                "component {:?}: move node #{node}{} by {:.0} cm at {:.0} deg (dx {:+.3}, dy {:+.3} m): Q {:.1} (gain {:+.1} over the unmoved scene)",
                c.roots,
                if c.carries.is_empty() {
                    String::new()
                } else {
                    format!(" (carrying {:?})", c.carries)
                },
                100.0 * c.distance_m.unwrap_or(0.0),
                c.direction_deg.unwrap_or(0.0),
                d[0],
                d[1],
                c.q.unwrap_or(0.0),
                c.gain.unwrap_or(0.0)
            ),
            _ => println!(
                "component {:?}: {}",
                c.roots,
                c.reason.as_deref().unwrap_or("no feasible action")
            ),
        }
    }
}

#[derive(clap::Args)]
pub struct TreeArgs {
    /// Run folder of a fitted field (`fit --out`).
    #[arg(long)]
    pub run: PathBuf,
    /// Dataset with ground-truth objects and eval frames with instance images.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// HDBSCAN's smallest cluster, in surface points [default: 40].
    #[arg(long)]
    pub min_cluster_size: Option<usize>,
    /// HDBSCAN's min_samples [default: 30].
    #[arg(long)]
    pub min_samples: Option<usize>,
    /// HDBSCAN's cluster_selection_epsilon (standardised feature units) [default: 0].
    #[arg(long)]
    pub selection_epsilon: Option<f64>,
    /// Any setting as KEY=VALUE (`cluster.max_points=50000`, `tree.duplicate_iou=0.85`);
    /// the keys are those of tree.json's `clustering.settings` and `settings`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Replace RUN/tree.json although the run holds artifacts made from it (the plan, the
    /// execution and what came of it), removing those first.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn tree(args: TreeArgs) -> Result<()> {
    let TreeArgs {
        run,
        data,
        min_cluster_size,
        min_samples,
        selection_epsilon,
        overrides,
        overwrite,
    } = args;
    let mut settings = ingrid::settings::with_overrides(
        &ingrid::pipeline::TreeStageSettings::default(),
        &overrides,
    )?;
    let c = &mut settings.cluster;
    c.min_cluster_size = min_cluster_size.unwrap_or(c.min_cluster_size);
    c.min_samples = min_samples.unwrap_or(c.min_samples);
    c.selection_epsilon = selection_epsilon.unwrap_or(c.selection_epsilon);
    tree_command(&run, data.as_deref(), &settings, overwrite)
}

#[derive(clap::Args)]
pub struct VisibilityArgs {
    /// Run folder of a fitted field (`fit --out`).
    #[arg(long)]
    pub run: PathBuf,
    /// The dataset the run was fitted on: its training rays are the views that saw.
    #[arg(long)]
    pub data: PathBuf,
    /// Frame indices to render [default: four eval frames spread around the rig].
    #[arg(long, value_delimiter = ',')]
    pub frames: Vec<usize>,
    /// Replace RUN/visibility.* although the run holds artifacts made from it (the plan, the
    /// execution and what came of it), removing those first.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn visibility(args: VisibilityArgs) -> Result<()> {
    let VisibilityArgs {
        run,
        data,
        frames,
        overwrite,
    } = args;
    visibility_command(&run, &data, &frames, overwrite)
}

#[derive(clap::Args)]
pub struct PlanArgs {
    /// Run folder with a fitted field (its tree and visibility are made when absent).
    #[arg(long)]
    pub run: PathBuf,
    /// The dataset the run was fitted on (for the tree and the visibility when absent).
    #[arg(long)]
    pub data: PathBuf,
    /// Score with the CPU twin instead of the GPU kernel.
    #[arg(long)]
    pub cpu: bool,
    /// Any action setting as KEY=VALUE (`views=16`, `view_size=96`, `max_distance_m=0.3`);
    /// the keys are those of actions.json's `settings`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Replace RUN/actions.json although the run holds an execution made from it,
    /// removing the execution and what came of it first.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn plan(args: PlanArgs) -> Result<()> {
    let PlanArgs {
        run,
        data,
        cpu,
        overrides,
        overwrite,
    } = args;
    let settings =
        ingrid::settings::with_overrides(&ingrid::action::ActionSettings::default(), &overrides)?;
    let data = Dataset::open(&data)?;
    let ctx = GpuContext::new_installing_driver()?;
    let (plan, inputs) =
        ingrid::pipeline::run_plan_stage(&ctx, !cpu, &run, &data, &settings, overwrite)?;
    super::output::result(&plan, || print_plan_stage(&run, &plan, &inputs))
}

#[derive(clap::Args)]
pub struct ExecuteArgs {
    /// Run folder holding actions.json (`plan`), tree.json and the points.
    #[arg(long)]
    pub run: PathBuf,
    /// The scene the run was captured from (simulation); without it, only plan.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Where to render the after-dataset (with --scene).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seed of the after-dataset's noise (added to the before-dataset's).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Lift height before the move and descent after it, metres.
    #[arg(long, default_value_t = 0.2)]
    pub lift_m: f64,
    /// Fraction of the joint velocity limits the trajectory uses.
    #[arg(long, default_value_t = 0.5)]
    pub speed: f64,
    /// Where the arm's base stands: X,Y,Z in metres in the world frame (the table at
    /// z = 0), and optionally its heading YAW_DEG about +Z from facing +x (docs/robot.md).
    #[arg(long, default_value = "-0.5,0,0", value_parser = ingrid::robot::RobotBase::parse)]
    pub robot_base: ingrid::robot::RobotBase,
    /// Replace the run's execution (and --out, when ingrid wrote it), removing what was
    /// made from the old one (instances.json, update/, eval.json, report.md). A failed
    /// execution never replaces a successful one.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn execute(args: ExecuteArgs) -> Result<()> {
    let ExecuteArgs {
        run,
        scene,
        out,
        seed,
        lift_m,
        speed,
        robot_base,
        overwrite,
    } = args;
    let settings = ingrid::robot::pick_place::PickPlaceSettings {
        lift_m,
        speed,
        base: robot_base,
        ..Default::default()
    };
    if !settings.motion_in_range() {
        bail!("--lift-m must lie in (0, 0.5] m and --speed in (0, 1], got {lift_m} and {speed}");
    }
    let e = ingrid::pipeline::run_execute_stage(
        &run,
        scene.as_deref(),
        out.as_deref(),
        seed,
        &settings,
        overwrite,
    )?;
    print_execution(&run, &e)?;
    super::output::result(&e.file, || {})
}
