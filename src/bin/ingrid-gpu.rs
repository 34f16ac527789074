//! `ingrid-gpu`: the headless command line of the engine.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use ingrid::artifact;
use ingrid::data::{self, Dataset};
use ingrid::field::train::feature_fit::FeatureSettings;
use ingrid::field::train::fit::FitSettings;
use ingrid::gpu::GpuContext;

#[cfg(feature = "sim")]
#[path = "cli/bench.rs"]
mod bench;
#[cfg(feature = "sim")]
#[path = "cli/demo.rs"]
mod demo;
#[path = "cli/field.rs"]
mod field;
#[path = "cli/import.rs"]
mod import;
#[path = "cli/info.rs"]
mod info;
#[path = "cli/interaction.rs"]
mod interaction;
#[path = "cli/output.rs"]
mod output;
#[path = "cli/progress.rs"]
mod progress;
#[cfg(feature = "sim")]
#[path = "cli/render.rs"]
mod render;
#[path = "cli/stages.rs"]
mod stages;

#[derive(Parser)]
#[command(
    name = "ingrid-gpu",
    version,
    about = "INGRID on wgpu: find what is hidden on a cluttered table"
)]
struct Cli {
    /// No progress bars or progress lines, only results and errors.
    #[arg(long, global = true)]
    quiet: bool,
    /// Print the command's result as one JSON document on stdout instead of text (progress
    /// and notes stay on stderr); on every command.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Make this machine ready: where no GPU adapter is found, install Mesa's lavapipe
    /// (software Vulkan) with apt-get (through sudo when not root), then print the adapter.
    /// Every command does the same on its own; `.ci/run` calls this.
    Setup,
    /// Print every GPU adapter found, the one in use, its backend, limits and features.
    Info,
    /// Render a scene file into a dataset folder (train and eval rigs, masks, normals, depth).
    #[cfg(feature = "sim")]
    Render(render::RenderArgs),
    /// Bring a real capture into a dataset folder: a nerfstudio capture, SAM's automatic
    /// masks and normal images in; undistorted, levelled (table at z = 0), in metres
    /// (docs/real-data.md).
    Import(import::ImportArgs),
    /// Time the ray marcher (GPU and CPU twin) and the ground-truth renderer.
    #[cfg(feature = "sim")]
    Bench(bench::BenchArgs),
    /// Fit the geometry fields (density, normals) to a dataset's training frames.
    Fit {
        /// The dataset folder (transforms.json; docs/dataset-format.md).
        #[arg(long)]
        data: PathBuf,
        /// Run folder: receives field.safetensors and fit.json (also spelled `--run`, as the
        /// later stages spell the run).
        #[arg(long, visible_alias = "run")]
        out: PathBuf,
        /// Replace a fitted run's field, removing every artifact made from the old one
        /// (points, tree, visibility, actions, execution, update, eval).
        #[arg(long)]
        overwrite: bool,
        /// Training steps [default: 6000].
        #[arg(long)]
        iters: Option<u32>,
        /// Voxel size, metres [default: 0.005].
        #[arg(long)]
        voxel: Option<f32>,
        /// Rays per training step [default: 8192].
        #[arg(long)]
        rays: Option<u32>,
        /// Feature channels per level (coarse, mid, fine); 0 trains geometry only [default: 8].
        #[arg(long)]
        feature_dim: Option<usize>,
        /// Seed of the ray batches and the initial features.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Any other setting, KEY=VALUE with the keys of fit.json's `settings`
        /// (e.g. --set w_consistency=0.05 --set features.margin=0.5); repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Render a fitted field from dataset cameras: depth, opacity, normals and each feature
    /// level as PCA colour, as PNGs (FRAME_depth.png, ...).
    RenderField {
        /// Run folder of a fitted field (`fit --out`).
        #[arg(long)]
        run: PathBuf,
        /// Dataset whose cameras are rendered.
        #[arg(long)]
        data: PathBuf,
        /// Folder for the PNGs (written atomically; neither --run nor --data).
        #[arg(long)]
        out: PathBuf,
        /// Frame indices in transforms.json [default: the first train and the first eval frame].
        #[arg(long, value_delimiter = ',')]
        frames: Vec<usize>,
        /// Replace --out when ingrid wrote it (it holds a `.ingrid-output` marker).
        #[arg(long)]
        overwrite: bool,
    },
    /// Extract surface points (with normals and the three feature vectors) from a fitted run:
    /// writes RUN/points.ply and RUN/points.safetensors.
    Points {
        /// Run folder of a fitted field (`fit --out`).
        #[arg(long)]
        run: PathBuf,
        /// Surface threshold: alpha over one voxel length.
        #[arg(long, default_value_t = ingrid::field::points::POINTS_ALPHA)]
        alpha: f32,
        /// Replace RUN/points.* although the run holds artifacts made from it (the tree, the plan, the
        /// execution and what came of it), removing those first.
        #[arg(long)]
        overwrite: bool,
    },
    /// Cluster the surface points per level (HDBSCAN) and build the instance candidate tree:
    /// writes RUN/tree.json (and RUN/points.* first if absent) and prints the tree; with
    /// --data, scores the levels and the leaves against the dataset's objects in
    /// RUN/tree_eval.json.
    Tree {
        /// Run folder of a fitted field (`fit --out`).
        #[arg(long)]
        run: PathBuf,
        /// Dataset with ground-truth objects and eval frames with instance images.
        #[arg(long)]
        data: Option<PathBuf>,
        /// HDBSCAN's smallest cluster, in surface points [default: 40].
        #[arg(long)]
        min_cluster_size: Option<usize>,
        /// HDBSCAN's min_samples [default: 30].
        #[arg(long)]
        min_samples: Option<usize>,
        /// HDBSCAN's cluster_selection_epsilon (standardised feature units) [default: 0].
        #[arg(long)]
        selection_epsilon: Option<f64>,
        /// Any setting as KEY=VALUE (`cluster.max_points=50000`, `tree.duplicate_iou=0.85`);
        /// the keys are those of tree.json's `clustering.settings` and `settings`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Replace RUN/tree.json although the run holds artifacts made from it (the plan, the
        /// execution and what came of it), removing those first.
        #[arg(long)]
        overwrite: bool,
    },
    /// Compute the visibility field (paper Eq. 3) of a fitted run from the dataset's training
    /// rays: writes RUN/visibility.safetensors, RUN/visibility.json and PNG renders in
    /// RUN/visibility/ (yellow: unseen surface).
    Visibility {
        /// Run folder of a fitted field (`fit --out`).
        #[arg(long)]
        run: PathBuf,
        /// The dataset the run was fitted on: its training rays are the views that saw.
        #[arg(long)]
        data: PathBuf,
        /// Frame indices to render [default: four eval frames spread around the rig].
        #[arg(long, value_delimiter = ',')]
        frames: Vec<usize>,
        /// Replace RUN/visibility.* although the run holds artifacts made from it (the plan, the
        /// execution and what came of it), removing those first.
        #[arg(long)]
        overwrite: bool,
    },
    /// Identify the instances in new views of the changed scene (RUN/instances.json; the
    /// points labelled with them, RUN/instances.ply; a mesh of each, RUN/meshes/) and update
    /// the geometry by cut and paste and finetuning (RUN/update/).
    Update(interaction::UpdateArgs),
    /// The whole loop on a built-in scene: render, fit, tree, visibility, plan, execute,
    /// update and eval, ending with the report's path and headline numbers.
    #[cfg(feature = "sim")]
    Demo(demo::DemoArgs),
    /// The paper's Tables I and II for a run and its after-dataset: RUN/eval.json and
    /// RUN/report.md.
    Eval(interaction::EvalArgs),
    /// Score every action (each target of the tree x 12 directions x 20 distances) by the
    /// unseen surface it reveals and choose one per connected component: writes
    /// RUN/actions.json (computing RUN/visibility.* and RUN/tree.json first when absent).
    Plan {
        /// Run folder with a fitted field (its tree and visibility are made when absent).
        #[arg(long)]
        run: PathBuf,
        /// The dataset the run was fitted on (for the tree and the visibility when absent).
        #[arg(long)]
        data: PathBuf,
        /// Score with the CPU twin instead of the GPU kernel.
        #[arg(long)]
        cpu: bool,
        /// Any action setting as KEY=VALUE (`views=16`, `view_size=96`, `max_distance_m=0.3`);
        /// the keys are those of actions.json's `settings`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Replace RUN/actions.json although the run holds an execution made from it,
        /// removing the execution and what came of it first.
        #[arg(long)]
        overwrite: bool,
    },
    /// Execute the best feasible action of RUN/actions.json with the simulated Franka Panda:
    /// grasp, plan and track the pick and place, write RUN/execution.json and
    /// RUN/trajectory.csv; with --scene, move the grasped object (and what rests on it) in the
    /// simulated world and render the after-dataset into --out. Falls back to the next-best
    /// action when one has no reachable grasp or plan.
    Execute {
        /// Run folder holding actions.json (`plan`), tree.json and the points.
        #[arg(long)]
        run: PathBuf,
        /// The scene the run was captured from (simulation); without it, only plan.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Where to render the after-dataset (with --scene).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Seed of the after-dataset's noise (added to the before-dataset's).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Lift height before the move and descent after it, metres.
        #[arg(long, default_value_t = 0.2)]
        lift_m: f64,
        /// Fraction of the joint velocity limits the trajectory uses.
        #[arg(long, default_value_t = 0.5)]
        speed: f64,
        /// Where the arm's base stands: X,Y,Z in metres in the world frame (the table at
        /// z = 0), and optionally its heading YAW_DEG about +Z from facing +x (docs/robot.md).
        #[arg(long, default_value = "-0.5,0,0", value_parser = ingrid::robot::RobotBase::parse)]
        robot_base: ingrid::robot::RobotBase,
        /// Replace the run's execution (and --out, when ingrid wrote it), removing what was
        /// made from the old one (instances.json, update/, eval.json, report.md). A failed
        /// execution never replaces a successful one.
        #[arg(long)]
        overwrite: bool,
    },
    /// Validate a dataset folder and summarise it.
    CheckData {
        /// The dataset folder (holding transforms.json).
        #[arg(required_unless_present = "data")]
        dir: Option<PathBuf>,
        /// The dataset folder, spelled as the other commands spell it (instead of DIR).
        #[arg(long, conflicts_with = "dir")]
        data: Option<PathBuf>,
    },
    /// Write a contact sheet of one frame: RGB, normals, coarse, mid and fine masks.
    Preview {
        /// The dataset folder (holding transforms.json).
        #[arg(required_unless_present = "data")]
        dir: Option<PathBuf>,
        /// The dataset folder, spelled as the other commands spell it (instead of DIR).
        #[arg(long, conflicts_with = "dir")]
        data: Option<PathBuf>,
        /// Frame index in transforms.json.
        #[arg(long, default_value_t = 0)]
        frame: usize,
        /// The PNG to write.
        #[arg(long)]
        out: PathBuf,
    },
}

fn main() {
    end_quietly_on_a_closed_pipe();
    progress::init_logging();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// Rust ignores SIGPIPE, so `println!` to a closed pipe (`ingrid-gpu check-data DIR | head -1`)
/// panics; with the signal's default action the process ends quietly at that write, as other
/// command-line tools do (status 141 in a shell). Outputs are written to temporary paths and
/// renamed, so an end at any write leaves them as a kill does.
fn end_quietly_on_a_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread exists; SIG_DFL is a valid handler
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Says what a stage removed because it was made from the old `what` (`--overwrite`).
fn print_removed(removed: &[PathBuf], what: ingrid::pipeline::Rewrite) {
    for p in removed {
        eprintln!(
            "removed {} (made from the old {})",
            p.display(),
            what.file()
        );
    }
}

/// The dataset of `check-data` and `preview`: DIR or `--data DIR` (clap requires one).
fn dataset_dir(dir: Option<PathBuf>, data: Option<PathBuf>) -> Result<PathBuf> {
    dir.or(data)
        .context("a dataset folder is needed: DIR or --data DIR")
}

fn run(cli: Cli) -> Result<()> {
    progress::set_quiet(cli.quiet);
    output::set_json(cli.json);
    match cli.command {
        Command::Setup | Command::Info => info::info(output::json()),
        Command::Update(args) => interaction::update(args),
        #[cfg(feature = "sim")]
        Command::Demo(args) => demo::demo(args),
        Command::Eval(args) => interaction::eval(args),
        #[cfg(feature = "sim")]
        Command::Render(args) => render::render(args),
        Command::Import(args) => import::run(args),
        #[cfg(feature = "sim")]
        Command::Bench(args) => bench::bench(args),
        Command::Fit {
            data,
            out,
            iters,
            voxel,
            rays,
            feature_dim,
            seed,
            overrides,
            overwrite,
        } => {
            // a NaN would reach the overrides as JSON null and be reported as a bad --set
            if let Some(v) = voxel.filter(|v| !(v.is_finite() && *v > 0.0)) {
                bail!("--voxel must be a positive finite number of metres, got {v}");
            }
            let defaults = FitSettings::default();
            let settings = FitSettings {
                iters: iters.unwrap_or(defaults.iters),
                voxel: voxel.unwrap_or(defaults.voxel),
                rays_per_step: rays.unwrap_or(defaults.rays_per_step),
                seed,
                features: FeatureSettings {
                    dim: feature_dim.unwrap_or(defaults.features.dim),
                    ..defaults.features
                },
                ..defaults
            }
            .with_overrides(&overrides)?;
            field::fit_command(&data, &out, settings, overwrite)
        }
        Command::RenderField {
            run,
            data,
            out,
            frames,
            overwrite,
        } => field::render_field_command(&run, &data, &out, frames, overwrite),
        Command::Points {
            run,
            alpha,
            overwrite,
        } => {
            let stage = ingrid::pipeline::run_points_stage(&run, alpha, overwrite)?;
            print_removed(&stage.removed, ingrid::pipeline::Rewrite::Points);
            let ply = run.join(artifact::POINTS_PLY);
            let result = serde_json::json!({
                "points": stage.points.positions.len(),
                "feature_dim": stage.points.dim,
                "files": [run.join(artifact::POINTS), ply.clone()],
            });
            output::result(&result, || {
                println!(
                    "{} surface points ({} feature channels per level) -> {}",
                    stage.points.positions.len(),
                    stage.points.dim,
                    ply.display()
                )
            })
        }
        Command::Tree {
            run,
            data,
            min_cluster_size,
            min_samples,
            selection_epsilon,
            overrides,
            overwrite,
        } => {
            let mut settings = ingrid::settings::with_overrides(
                &ingrid::pipeline::TreeStageSettings::default(),
                &overrides,
            )
            .map_err(anyhow::Error::msg)?;
            let c = &mut settings.cluster;
            c.min_cluster_size = min_cluster_size.unwrap_or(c.min_cluster_size);
            c.min_samples = min_samples.unwrap_or(c.min_samples);
            c.selection_epsilon = selection_epsilon.unwrap_or(c.selection_epsilon);
            stages::tree_command(&run, data.as_deref(), &settings, overwrite)
        }
        Command::Visibility {
            run,
            data,
            frames,
            overwrite,
        } => stages::visibility_command(&run, &data, &frames, overwrite),
        Command::Plan {
            run,
            data,
            cpu,
            overrides,
            overwrite,
        } => {
            let settings = ingrid::settings::with_overrides(
                &ingrid::action::ActionSettings::default(),
                &overrides,
            )
            .map_err(anyhow::Error::msg)?;
            let data = Dataset::open(&data)?;
            let ctx = GpuContext::new_installing_driver()?;
            let (plan, inputs) =
                ingrid::pipeline::run_plan_stage(&ctx, !cpu, &run, &data, &settings, overwrite)?;
            output::result(&plan, || stages::print_plan_stage(&run, &plan, &inputs))
        }
        Command::Execute {
            run,
            scene,
            out,
            seed,
            lift_m,
            speed,
            robot_base,
            overwrite,
        } => {
            if !((0.0..=0.5).contains(&lift_m) && lift_m > 0.0 && speed > 0.0 && speed <= 1.0) {
                bail!(
                    "--lift-m must lie in (0, 0.5] m and --speed in (0, 1], got {lift_m} and {speed}"
                );
            }
            if out.is_some() && scene.is_none() {
                bail!("--out needs --scene: without a simulated world there is nothing to render");
            }
            if let Some(out) = out.as_ref().filter(|o| o.exists() && !overwrite) {
                bail!(
                    "{}: already exists; choose a new folder for the after-dataset, or pass --overwrite",
                    out.display()
                );
            }
            let settings = ingrid::robot::pick_place::PickPlaceSettings {
                lift_m,
                speed,
                base: robot_base,
                ..Default::default()
            };
            let e = ingrid::pipeline::run_execute_stage(
                &run,
                scene.as_deref(),
                out.as_deref(),
                seed,
                &settings,
                overwrite,
            )?;
            stages::print_execution(&run, &e)?;
            output::result(&e.file, || {})
        }
        Command::CheckData { dir, data } => {
            let dir = dataset_dir(dir, data)?;
            let summary = ingrid::pipeline::check_dataset(&dir)?;
            if output::json() {
                println!("{}", serde_json::to_string_pretty(&summary)?);
                return Ok(());
            }
            println!("{}: ok", dir.display());
            println!(
                "  frames: {} train, {} eval, {} x {} px",
                summary.frames_train, summary.frames_eval, summary.width, summary.height
            );
            println!(
                "  workspace: {:?} .. {:?} m",
                summary.workspace_min, summary.workspace_max
            );
            for l in &summary.levels {
                println!(
                    "  {:<6} labels per view {}..{} (mean {:.1}), {:.1}% of pixels labelled",
                    l.level,
                    l.labels_min,
                    l.labels_max,
                    l.labels_mean,
                    100.0 * l.labelled_fraction
                );
            }
            println!(
                "  depth in {} frames, instances in {} frames, {} ground-truth objects",
                summary.frames_with_depth, summary.frames_with_instances, summary.gt_objects
            );
            for w in &summary.warnings {
                println!("  warning: {w}");
            }
            Ok(())
        }
        Command::Preview {
            dir,
            data,
            frame,
            out,
        } => {
            let dir = dataset_dir(dir, data)?;
            let data = Dataset::open(&dir)?;
            let f = data.frames.get(frame).with_context(|| {
                format!(
                    "--frame {frame}: the dataset has {} frames",
                    data.frames.len()
                )
            })?;
            data::preview::write_contact_sheet(&data, f, &out)?;
            let result = serde_json::json!({ "out": out, "frame": frame });
            output::result(&result, || println!("wrote {}", out.display()))
        }
    }
}

#[cfg(test)]
#[path = "cli/tests.rs"]
mod tests;
