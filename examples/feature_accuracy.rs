//! The 1-NN object accuracy of a run's feature fields on a dataset's eval frames (as `fit`
//! reports it at the end), for any run folder, e.g. an update's: how well the updated features
//! tell the objects of the changed scene apart.
//!
//! `cargo run --release --example feature_accuracy -- DATASET RUN [RUN...]`

use std::path::Path;

use anyhow::{Context, Result};
use ingrid::data::Dataset;
use ingrid::eval::evaluate_features;
use ingrid::field::io::load_field;
use ingrid::field::kernels::raymarch::MarchSettings;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (data, runs) = args
        .split_first()
        .context("usage: feature_accuracy DATASET RUN [RUN...]")?;
    let ctx = ingrid::gpu::GpuContext::new_installing_driver()?;
    let data = Dataset::open(Path::new(data))?;
    for run in runs {
        let path = Path::new(run).join("field.safetensors");
        let file = load_field(&path)?;
        let features = file
            .features
            .as_ref()
            .with_context(|| format!("{} has no feature fields", path.display()))?;
        let march = MarchSettings {
            shift: file.shift,
            ..MarchSettings::for_voxel(file.geometry.grid.voxel_size)
        };
        let figures = evaluate_features(&ctx, &data, &file.geometry, features, &march)?;
        let text: Vec<String> = figures
            .iter()
            .map(|f| match f.nn_accuracy {
                Some(a) => format!("{} {a:.3}", f.level),
                None => format!("{} n/a", f.level),
            })
            .collect();
        println!("{run}: {}", text.join("  "));
    }
    Ok(())
}
