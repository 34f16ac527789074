//! What skipping empty space changes in a fit's eval: `eval::fit_figures` (mask IoU, depth L1) and
//! `eval::evaluate_features` (1-NN accuracy per level) on a run's field, marched densely
//! (`skip_alpha` 0) and with the default skip threshold, each with its time.
//!
//! `cargo run --release --example march_skipping -- DATASET RUN`

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use ingrid::data::Dataset;
use ingrid::eval::{evaluate_features, fit_figures};
use ingrid::field::io::load_field;
use ingrid::field::kernels::raymarch::{DEFAULT_SKIP_ALPHA, MarchSettings};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [data, run] = args.as_slice() else {
        anyhow::bail!("usage: march_skipping DATASET RUN");
    };
    let ctx = ingrid::gpu::GpuContext::new_installing_driver()?;
    let data = Dataset::open(Path::new(data))?;
    let path = Path::new(run).join("field.safetensors");
    let file = load_field(&path)?;
    for skip_alpha in [0.0, DEFAULT_SKIP_ALPHA] {
        let march = MarchSettings {
            shift: file.shift,
            skip_alpha,
            ..MarchSettings::for_voxel(file.geometry.grid.voxel_size)
        };
        let start = Instant::now();
        let e = fit_figures(&ctx, &data, &file.geometry, &march)?;
        let eval_s = start.elapsed().as_secs_f64();
        println!(
            "skip_alpha {skip_alpha:e}: eval {eval_s:.2} s, mask IoU {:?}, depth L1 {:?} m",
            e.mask_iou, e.depth_l1_m
        );
        let Some(features) = &file.features else {
            continue;
        };
        let start = Instant::now();
        let figures = evaluate_features(&ctx, &data, &file.geometry, features, &march)
            .with_context(|| format!("features of {}", path.display()))?;
        let accuracy: Vec<Option<f64>> = figures.iter().map(|f| f.nn_accuracy).collect();
        println!(
            "skip_alpha {skip_alpha:e}: features {:.2} s, 1-NN accuracy {accuracy:?}",
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
