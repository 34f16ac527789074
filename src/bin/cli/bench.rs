//! `bench`: the ray marcher (GPU and CPU twin), the ground-truth renderer and, on a dataset,
//! training steps (BENCHMARKS.md). Speed lives here and in `cargo bench`, never in tests.

use std::path::PathBuf;

use anyhow::Result;
use ingrid::data::Dataset;
use ingrid::field::train::fit::FitSettings;
use ingrid::gpu::GpuContext;

use super::output;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Image size of the camera rays marched.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub size: u32,
    /// Views of rays marched per dispatch.
    #[arg(long, default_value_t = 4, value_parser = positive_count)]
    pub views: usize,
    /// Timed repeats of each benchmark (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = positive_count)]
    pub repeats: usize,
    /// Scene for the renderer benchmark.
    #[arg(long, default_value = "assets/scenes/ycb_clutter.json")]
    pub scene: PathBuf,
    /// Also time training steps on this dataset: geometry only, with features, and with
    /// features and a ninth of the voxels trainable (selective finetuning) (also spelled
    /// `--data`, as the other commands spell a dataset).
    #[arg(long, alias = "data")]
    pub fit_data: Option<PathBuf>,
    /// Untimed training steps before the timed ones (32: past the first occupancy
    /// rebuilds; a few hundred: the field of a fit in progress).
    #[arg(long, default_value_t = 32)]
    pub warm_up: u32,
    /// Fit settings for the training-step benchmark, as `fit --set`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

pub fn bench(args: BenchArgs) -> Result<()> {
    let BenchArgs {
        size,
        views,
        repeats,
        scene,
        fit_data,
        warm_up,
        overrides,
    } = args;
    let ctx = GpuContext::new_installing_driver()?;
    let mut rows = ingrid::bench::raymarch(&ctx, size, views, repeats)?;
    rows.push(ingrid::bench::render(&scene, size, 10, repeats.min(3))?);
    if let Some(dir) = fit_data {
        let data = Dataset::open(&dir)?;
        let (fit_rows, counters) = ingrid::bench::fit_step(
            &ctx,
            &data,
            FitSettings::default().with_overrides(&overrides)?,
            warm_up,
            repeats as u32,
        )?;
        rows.extend(fit_rows);
        eprintln!("{}", counters.summary());
    }
    output::result(&rows, || {
        println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
        rows.iter().for_each(|r| println!("{}", r.markdown()));
        println!(
            "GPU / CPU-twin ratio (ray marcher): {:.2}",
            rows[0].per_second / rows[1].per_second
        );
    })
}

/// A count of at least 1 (`bench --views`, `--repeats`).
fn positive_count(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}
