//! `cargo bench --bench fit_step`: the training step's kernels (geometry_step, tv, adam,
//! feature_step, adam_blocks) per pass by timestamps and as a whole step by wall clock, beside
//! the CPU twins, on a noisy single_mug dataset rendered for the bench (128 x 128, 24 views).
//! `ingrid-gpu bench --fit-data DIR` runs the same on any dataset.

use std::path::Path;

use ingrid::field::train::fit::FitSettings;
use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let scene_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/single_mug.json");
    let scene = Scene::load(&scene_path).unwrap_or_else(|e| panic!("{e}"));
    let mut synth = SynthSettings::for_scene(&scene);
    synth.rig.size = 128;
    synth.rig.train_views = 24;
    synth.rig.eval_views = 3;
    let dir = std::env::temp_dir().join(format!("ingrid-bench-fit-step-{}", std::process::id()));
    render_dataset(&scene, &synth, &dir, false, &|_, _| {}).unwrap_or_else(|e| panic!("{e}"));
    let data = ingrid::data::Dataset::open(&dir).unwrap_or_else(|e| panic!("{e}"));
    let (rows, counters) = ingrid::bench::fit_step(&ctx, &data, FitSettings::default(), 200, 5)
        .unwrap_or_else(|e| panic!("{e}"));
    println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
    for row in &rows {
        println!("{}", row.markdown());
    }
    println!("{}", counters.summary());
    // the bench made this folder, so it removes it
    std::fs::remove_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
}
