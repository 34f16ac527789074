//! The commands of the fit: `fit` and `render-field`.

use ingrid::artifact;
use ingrid::data::Dataset;
use ingrid::field::train::fit::FitSettings;
use ingrid::gpu::GpuContext;
use std::path::Path;
use std::path::PathBuf;

use anyhow::Result;
use ingrid::field::train::training_rays::TrainingRays;

use super::progress;

pub fn fit_command(
    data_dir: &Path,
    run: &Path,
    settings: FitSettings,
    overwrite: bool,
) -> Result<()> {
    ingrid::pipeline::check_fit_target(run, data_dir, overwrite)?;
    let ctx = GpuContext::new_installing_driver()?;
    let data = Dataset::open(data_dir)?;
    // a frame named twice trains twice as often: worth saying, even with --quiet
    for w in ingrid::data::check::duplicate_warnings(&data) {
        eprintln!("warning: {w}");
    }
    let load = std::time::Instant::now();
    let rays = TrainingRays::from_dataset(&data)?;
    let bar = progress::Progress::new("fit", settings.iters as u64, "steps", 50);
    bar.println(&format!(
        "{} training rays ({} labelled) loaded in {:.1} s; fitting on {}",
        rays.rays.len(),
        rays.labelled,
        load.elapsed().as_secs_f64(),
        ctx.summary.name
    ));
    let mut progress = |step: u32, l: &ingrid::field::train::fit::StepLosses, rate: f64| {
        let figures = format!(
            "mask {:.4}  normal {:.4}  background {:.5}  consistency {:.4}  distortion {:.4}  contrastive {:.4}  mean opacity {:.3}",
            l.mask,
            l.normal,
            l.background,
            l.consistency,
            l.distortion,
            l.contrastive,
            l.mean_opacity
        );
        bar.set(step as u64, &figures, || {
            format!(
                "step {step:>6}/{}  {rate:6.1} it/s  {figures}",
                settings.iters
            )
        });
        if step == settings.iters {
            bar.println("trained; scoring the eval views and the feature fields");
        }
    };
    let outcome = ingrid::pipeline::run_fit_stage(
        &ctx,
        &data,
        &rays,
        run,
        settings,
        overwrite,
        50,
        &mut progress,
    )?;
    for stale in &outcome.removed {
        eprintln!("removed {} (of the replaced field)", stale.display());
    }
    for fig in outcome.file.eval.features.iter().flatten() {
        eprintln!(
            "features {}: 1-NN object accuracy {} ({} queries)",
            fig.level,
            figure(fig.nn_accuracy, 3),
            fig.queries
        );
    }
    let (report, eval) = (&outcome.file.report, &outcome.file.eval.figures);
    if super::output::json() {
        return super::output::result(&outcome.file, || {});
    }
    println!(
        "fit {} iterations in {:.1} s ({:.0} rays/s); eval on {} frames: mask IoU {}, depth L1 {} m (median depth {} m); wrote {}",
        report.iters,
        report.seconds,
        report.rays_per_second,
        eval.frames,
        figure(eval.mask_iou, 3),
        figure(eval.depth_l1_m, 4),
        figure(eval.depth_median_l1_m, 4),
        run.display()
    );
    Ok(())
}

/// A figure to `decimals` places, or "n/a" when it could not be computed.
fn figure(x: Option<f64>, decimals: usize) -> String {
    x.map_or_else(|| "n/a".into(), |x| format!("{x:.decimals$}"))
}

pub fn render_field_command(
    run: &Path,
    data_dir: &Path,
    out: &Path,
    frames: Vec<usize>,
    overwrite: bool,
) -> Result<()> {
    let ctx = GpuContext::new_installing_driver()?;
    let data = Dataset::open(data_dir)?;
    let (dir, frames, palette) =
        ingrid::pipeline::run_render_field_stage(&ctx, run, &data, out, &frames, overwrite)?;
    let result = serde_json::json!({
        "out": dir,
        "frames": frames,
        "depth_near_m": palette.depth_near_m,
        "depth_far_m": palette.depth_far_m,
    });
    super::output::result(&result, || {
        println!(
            "rendered {} frames of {} into {} (depth {} m, white to black, and the features' \
             PCA on one scale for all frames: scales.json)",
            frames.len(),
            run.display(),
            dir.display(),
            match (palette.depth_near_m, palette.depth_far_m) {
                (Some(near), Some(far)) => format!("{near:.3}-{far:.3}"),
                _ => "none: no opaque pixel".into(),
            }
        )
    })
}

#[derive(clap::Args)]
pub struct FitArgs {
    /// The dataset folder (transforms.json; docs/dataset-format.md).
    #[arg(long)]
    pub data: PathBuf,
    /// Run folder: receives field.safetensors and fit.json (also spelled `--run`, as the
    /// later stages spell the run).
    #[arg(long, visible_alias = "run")]
    pub out: PathBuf,
    /// Replace a fitted run's field, removing every artifact made from the old one
    /// (points, tree, visibility, actions, execution, update, eval).
    #[arg(long)]
    pub overwrite: bool,
    /// Training steps [default: 2000, the first quarter on a grid twice as coarse].
    #[arg(long)]
    pub iters: Option<u32>,
    /// Voxel size, metres [default: 0.005].
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Rays per training step [default: 8192].
    #[arg(long)]
    pub rays: Option<u32>,
    /// Feature channels per level (coarse, mid, fine); 0 trains geometry only [default: 8].
    #[arg(long)]
    pub feature_dim: Option<usize>,
    /// Seed of the ray batches and the initial features.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Any other setting, KEY=VALUE with the keys of fit.json's `settings`
    /// (e.g. --set w_consistency=0.05 --set features.margin=0.5); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

pub fn fit(args: FitArgs) -> Result<()> {
    let FitArgs {
        data,
        out,
        overwrite,
        iters,
        voxel,
        rays,
        feature_dim,
        seed,
        overrides,
    } = args;
    let settings = FitSettings::with_choices(iters, voxel, rays, feature_dim, seed)?
        .with_overrides(&overrides)?;
    fit_command(&data, &out, settings, overwrite)
}

#[derive(clap::Args)]
pub struct RenderFieldArgs {
    /// Run folder of a fitted field (`fit --out`).
    #[arg(long)]
    pub run: PathBuf,
    /// Dataset whose cameras are rendered.
    #[arg(long)]
    pub data: PathBuf,
    /// Folder for the PNGs (written atomically; neither --run nor --data).
    #[arg(long)]
    pub out: PathBuf,
    /// Frame indices in transforms.json [default: the first train and the first eval frame].
    #[arg(long, value_delimiter = ',')]
    pub frames: Vec<usize>,
    /// Replace --out when ingrid wrote it (it holds a `.ingrid-output` marker).
    #[arg(long)]
    pub overwrite: bool,
}

pub fn render_field(args: RenderFieldArgs) -> Result<()> {
    let RenderFieldArgs {
        run,
        data,
        out,
        frames,
        overwrite,
    } = args;
    render_field_command(&run, &data, &out, frames, overwrite)
}

#[derive(clap::Args)]
pub struct PointsArgs {
    /// Run folder of a fitted field (`fit --out`).
    #[arg(long)]
    pub run: PathBuf,
    /// Surface threshold: alpha over one voxel length.
    #[arg(long, default_value_t = ingrid::field::points::POINTS_ALPHA)]
    pub alpha: f32,
    /// Replace RUN/points.* although the run holds artifacts made from it (the tree, the plan, the
    /// execution and what came of it), removing those first.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn points(args: PointsArgs) -> Result<()> {
    let PointsArgs {
        run,
        alpha,
        overwrite,
    } = args;
    let stage = ingrid::pipeline::run_points_stage(&run, alpha, overwrite)?;
    crate::print_removed(&stage.removed, ingrid::pipeline::Rewrite::Points);
    let ply = run.join(artifact::POINTS_PLY);
    let result = serde_json::json!({
        "points": stage.points.positions.len(),
        "feature_dim": stage.points.dim,
        "files": [run.join(artifact::POINTS), ply.clone()],
    });
    super::output::result(&result, || {
        println!(
            "{} surface points ({} feature channels per level) -> {}",
            stage.points.positions.len(),
            stage.points.dim,
            ply.display()
        )
    })
}
