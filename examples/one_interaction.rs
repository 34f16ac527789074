//! One interaction of INGRID on a built-in scene through the library alone: render the scene
//! and fit the fields (the stage functions of `render` and `fit`), then `pipeline::interact`,
//! the loop that `demo` runs: the visibility, the instance tree, the action sweep, the chosen
//! pick-and-place executed in simulation (rendering the changed scene), identification and
//! the update from 2 new views, and Tables I and II.
//!
//! `cargo run --release --example one_interaction -- [SCENE] [OUT]`
//! (defaults: assets/scenes/touching_blocks.json and a temporary folder, removed at the end;
//! 128-pixel views and a 300-step fit: 58 s on 2 CPU cores with lavapipe)

use std::path::PathBuf;

use anyhow::Result;
use ingrid::data::Dataset;
use ingrid::field::train::fit::FitSettings;
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::finetune::Method;
use ingrid::gpu::GpuContext;
use ingrid::pipeline::{Event, InteractionPaths, InteractionSettings, interact, run_fit_stage};
use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene_path = PathBuf::from(
        args.first()
            .map_or("assets/scenes/touching_blocks.json", String::as_str),
    );
    let temporary = tempfile::tempdir()?;
    let out = args
        .get(1)
        .map_or(temporary.path().to_path_buf(), PathBuf::from);
    let (data_dir, run, after) = (out.join("data"), out.join("run"), out.join("after"));
    let ctx = GpuContext::new_installing_driver()?;

    let scene = Scene::load(&scene_path)?;
    let mut synth = SynthSettings::for_scene(&scene);
    synth.rig.size = 128;
    render_dataset(&scene, &synth, &data_dir, false, &|_, _| {})?;
    let data = Dataset::open(&data_dir)?;

    let rays = TrainingRays::from_dataset(&data)?;
    let settings = FitSettings {
        iters: 300,
        ..FitSettings::default()
    };
    let fit = run_fit_stage(
        &ctx,
        &data,
        &rays,
        &run,
        settings,
        false,
        100,
        &mut |_, _, _| {},
    )?;
    println!("fit: eval mask IoU {:?}", fit.file.eval.figures.mask_iou);

    // the stages after the fit, as `demo` runs them: 2 new views, Table I at 2 views only
    let mut settings = InteractionSettings::default();
    settings.eval.views = vec![2];
    settings.eval.trials = 1;
    settings.eval.methods = vec![Method::UpdateFinetuneVisibility];
    let paths = InteractionPaths {
        run: &run,
        before: &data_dir,
        scene: &scene_path,
        after: &after,
    };
    let done = interact(&ctx, paths, &settings, &mut |event| match event {
        Event::Started(stage) => println!("== {}", stage.what()),
        Event::Tree(tree, _) => print!("{}", tree.tree.to_text()),
        Event::Plan(plan, _) => {
            for c in &plan.components {
                println!(
                    "component {:?}: move node {:?} by {:?} m",
                    c.roots, c.node, c.displacement
                );
            }
        }
        Event::EvalProgress(line) => println!("{line}"),
        _ => {}
    })?;
    for row in &done.eval.table2 {
        println!(
            "Table II {}: precision {:?}, recall {:?}, mask recall {:?}",
            row.method, row.precision, row.recall, row.mask_recall
        );
    }
    match args.get(1) {
        Some(_) => println!("report: {}", done.report.display()),
        None => println!("(pass OUT to keep the run, its report and the datasets)"),
    }
    Ok(())
}
