//! Fits a dataset through the library (the stage `ingrid-gpu fit` calls) and prints the
//! figures fit.json records: eval mask IoU and depth error, and each feature level's 1-NN
//! object accuracy.
//!
//! `cargo run --release --example fit_and_score -- DATASET RUN [ITERS]`
//! (ITERS defaults to 300)

use std::path::PathBuf;

use anyhow::{Context, Result};
use ingrid::data::Dataset;
use ingrid::field::train::fit::FitSettings;
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::gpu::GpuContext;
use ingrid::pipeline::run_fit_stage;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (data, run) = match args.as_slice() {
        [data, run, ..] => (PathBuf::from(data), PathBuf::from(run)),
        _ => anyhow::bail!("usage: fit_and_score DATASET RUN [ITERS]"),
    };
    let iters = match args.get(2) {
        Some(n) => n.parse().context("ITERS: a number of training steps")?,
        None => 300,
    };
    let ctx = GpuContext::new_installing_driver()?;
    let data = Dataset::open(&data)?;
    let rays = TrainingRays::from_dataset(&data)?;
    let settings = FitSettings {
        iters,
        ..FitSettings::default()
    };
    println!(
        "fitting {} on {} for {iters} steps",
        data.root.display(),
        ctx.summary.name
    );
    let outcome = run_fit_stage(
        &ctx,
        &data,
        &rays,
        &run,
        settings,
        false,
        100,
        &mut |step, losses, rate| {
            println!("step {step}: mask loss {:.4}, {rate:.1} it/s", losses.mask)
        },
    )?;
    let e = &outcome.file.eval.figures;
    println!(
        "{} s of training; on {} eval frames: mask IoU {:?}, depth L1 {:?} m",
        outcome.file.report.seconds, e.frames, e.mask_iou, e.depth_l1_m
    );
    for f in outcome.file.eval.features.iter().flatten() {
        println!(
            "features {}: 1-NN object accuracy {:?}",
            f.level, f.nn_accuracy
        );
    }
    println!("wrote {}", run.display());
    Ok(())
}
