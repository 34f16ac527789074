//! `ingrid-gpu`: the headless command line of the engine.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

#[cfg(feature = "sim")]
#[path = "cli/bench.rs"]
mod bench;
#[path = "cli/dataset.rs"]
mod dataset;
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
    Fit(field::FitArgs),
    /// Render a fitted field from dataset cameras: depth, opacity, normals and each feature
    /// level as PCA colour, as PNGs (FRAME_depth.png, ...).
    RenderField(field::RenderFieldArgs),
    /// Extract surface points (with normals and the three feature vectors) from a fitted run:
    /// writes RUN/points.ply and RUN/points.safetensors.
    Points(field::PointsArgs),
    /// Cluster the surface points per level (HDBSCAN) and build the instance candidate tree:
    /// writes RUN/tree.json (and RUN/points.* first if absent) and prints the tree; with
    /// --data, scores the levels and the leaves against the dataset's objects in
    /// RUN/tree_eval.json.
    Tree(stages::TreeArgs),
    /// Compute the visibility field (paper Eq. 3) of a fitted run from the dataset's training
    /// rays: writes RUN/visibility.safetensors, RUN/visibility.json and PNG renders in
    /// RUN/visibility/ (yellow: unseen surface).
    Visibility(stages::VisibilityArgs),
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
    Plan(stages::PlanArgs),
    /// Execute the best feasible action of RUN/actions.json with the simulated Franka Panda:
    /// grasp, plan and track the pick and place, write RUN/execution.json and
    /// RUN/trajectory.csv; with --scene, move the grasped object (and what rests on it) in the
    /// simulated world and render the after-dataset into --out. Falls back to the next-best
    /// action when one has no reachable grasp or plan.
    Execute(stages::ExecuteArgs),
    /// Validate a dataset folder and summarise it.
    CheckData(dataset::CheckDataArgs),
    /// Write a contact sheet of one frame: RGB, normals, coarse, mid and fine masks.
    Preview(dataset::PreviewArgs),
}

fn main() {
    end_quietly_on_a_closed_pipe();
    progress::init_logging();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}{}", remedy(&e));
        std::process::exit(1);
    }
}

/// What the library says would put `e` right, in the command line's words.
fn remedy(e: &anyhow::Error) -> String {
    let cli = ingrid::pipeline::Spelling {
        call: |m| format!("`ingrid-gpu {}`", m.name()),
        overwrite: "--overwrite",
        list_adapters: Some("`ingrid-gpu info`"),
    };
    ingrid::pipeline::remedy_of(&**e)
        .map(|r| r.suffix(&cli))
        .unwrap_or_default()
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
        Command::Fit(args) => field::fit(args),
        Command::RenderField(args) => field::render_field(args),
        Command::Points(args) => field::points(args),
        Command::Tree(args) => stages::tree(args),
        Command::Visibility(args) => stages::visibility(args),
        Command::Plan(args) => stages::plan(args),
        Command::Execute(args) => stages::execute(args),
        Command::CheckData(args) => dataset::check_data(args),
        Command::Preview(args) => dataset::preview(args),
    }
}

#[cfg(test)]
#[path = "cli/tests.rs"]
mod tests;
