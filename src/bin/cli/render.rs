//! `render`: a built-in or user scene rendered into a dataset (docs/dataset-format.md).

use std::path::PathBuf;

use anyhow::{Result, bail};
use ingrid::world::Scene;
use ingrid::world::masks::MaskNoise;
use ingrid::world::synth::{SynthSettings, render_dataset};

use super::progress;

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Scene file (assets/scenes/*.json, or one of your own; docs/dataset-format.md, "Scene
    /// files").
    #[arg(long)]
    pub scene: PathBuf,
    /// The dataset folder to write (atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 256)]
    pub size: u32,
    /// Training views on the 45-degree circle.
    #[arg(long, default_value_t = 50)]
    pub views: u32,
    /// Evaluation views at 30, 45 and 60 degrees elevation.
    #[arg(long, default_value_t = 33)]
    pub eval_views: u32,
    /// Mask noise level in [0, 1]: 0 exact, 1 strong SAM-like noise.
    #[arg(long, default_value_t = 0.5)]
    pub mask_noise: f32,
    /// Angular noise on normals, degrees (standard deviation).
    #[arg(long, default_value_t = 0.0)]
    pub normal_noise_deg: f32,
    /// Seed of the mask and normal noise (the same seed renders the same dataset).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Horizontal field of view, degrees [default: 50].
    #[arg(long)]
    pub fov_deg: Option<f32>,
    /// Camera distance from the workspace centre, metres [default: 0.6].
    #[arg(long)]
    pub radius: Option<f32>,
    /// Replace an existing, non-empty output folder.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn settings_for(scene: &Scene, args: &RenderArgs) -> Result<SynthSettings> {
    let non_negative = |v: f32| v.is_finite() && v >= 0.0;
    if !(8..=4096).contains(&args.size) {
        bail!("--size must be between 8 and 4096, got {}", args.size);
    }
    if args.views == 0 {
        bail!("--views must be at least 1");
    }
    if !non_negative(args.mask_noise) || !non_negative(args.normal_noise_deg) {
        bail!("--mask-noise and --normal-noise-deg must be finite and >= 0");
    }
    if args.mask_noise > 1.0 {
        bail!(
            "--mask-noise {}: the level lies in [0, 1] (0 exact, 1 strong SAM-like noise)",
            args.mask_noise
        );
    }
    let mut settings = SynthSettings::for_scene(scene);
    let rig = &mut settings.rig;
    rig.size = args.size;
    rig.train_views = args.views;
    rig.eval_views = args.eval_views;
    rig.fov_deg = args.fov_deg.unwrap_or(rig.fov_deg);
    rig.radius = args.radius.unwrap_or(rig.radius);
    if !(rig.fov_deg > 1.0 && rig.fov_deg < 170.0) {
        bail!("--fov-deg must lie in (1, 170), got {}", rig.fov_deg);
    }
    if !(rig.radius.is_finite() && rig.radius > 0.0) {
        bail!("--radius must be positive, got {}", rig.radius);
    }
    settings.mask_noise = MaskNoise {
        level: args.mask_noise,
    };
    settings.normal_noise_deg = args.normal_noise_deg;
    settings.seed = args.seed;
    Ok(settings)
}

pub fn render(args: RenderArgs) -> Result<()> {
    let scene = Scene::load(&args.scene)?;
    let settings = settings_for(&scene, &args)?;
    render_scene(&scene, &settings, &args.out, args.overwrite)
}

/// Renders `scene` into the dataset `out` with a progress bar, and says what it wrote.
pub fn render_scene(
    scene: &Scene,
    settings: &SynthSettings,
    out: &std::path::Path,
    overwrite: bool,
) -> Result<()> {
    let start = std::time::Instant::now();
    let bar = std::cell::OnceCell::new();
    let progress = |done: usize, total: usize| {
        bar.get_or_init(|| progress::Progress::new("render", total as u64, "views", 10))
            .set(done as u64, "", || format!("rendered {done}/{total} views"));
    };
    let report = render_dataset(scene, settings, out, overwrite, &progress)?;
    let secs = start.elapsed().as_secs_f64();
    super::output::result(&report, || {
        println!(
            "wrote {} ({} train + {} eval frames, {size} x {size}) in {secs:.1} s ({:.2} Mrays/s)",
            report.dir.display(),
            report.train,
            report.eval,
            report.rays as f64 / secs / 1e6,
            size = settings.rig.size
        )
    })
}
