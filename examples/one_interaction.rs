//! One interaction of INGRID on a built-in scene through the library alone: the stage
//! functions that the CLI's commands (and the demo) call, in pipeline order. Render the scene,
//! fit the fields, build the instance tree, compute the visibility, sweep the actions, execute
//! the chosen pick-and-place in simulation (rendering the changed scene), identify the
//! instances and update the geometry from 2 new views, and score Tables I and II.
//!
//! `cargo run --release --example one_interaction -- [SCENE] [OUT]`
//! (defaults: assets/scenes/touching_blocks.json and a temporary folder, removed at the end;
//! 128-pixel views and a 300-step fit: 58 s on 2 CPU cores with lavapipe)

use std::path::PathBuf;

use anyhow::Result;
use ingrid::action::ActionSettings;
use ingrid::data::Dataset;
use ingrid::field::fit::FitSettings;
use ingrid::field::training_rays::TrainingRays;
use ingrid::finetune::{FinetuneSettings, Method};
use ingrid::gpu::GpuContext;
use ingrid::identify::IdentifySettings;
use ingrid::pipeline::{
    EvalSettings, TreeStageSettings, UpdateSettings, run_eval_and_report, run_execute_stage,
    run_fit_stage, run_plan_stage, run_tree_stage, run_visibility_stage,
};
use ingrid::robot::pick_place::PickPlaceSettings;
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

    let tree = run_tree_stage(&run, &TreeStageSettings::default(), false)?;
    print!("{}", tree.tree.to_text());
    run_visibility_stage(&ctx, &run, &data, &[], false, &mut |_, _| {})?;
    let (plan, _) = run_plan_stage(&ctx, true, &run, &data, &ActionSettings::default(), false)?;
    for c in &plan.components {
        println!(
            "component {:?}: move node {:?} by {:?} m",
            c.roots, c.node, c.displacement
        );
    }
    let execution = run_execute_stage(
        &run,
        Some(&scene_path),
        Some(&after),
        0,
        &PickPlaceSettings::default(),
        false,
    )?;
    anyhow::ensure!(
        execution.success,
        "nothing was executed: {:?}",
        execution.file.failure
    );

    let eval = EvalSettings {
        views: vec![2],
        trials: 1,
        methods: vec![Method::UpdateFinetuneVisibility],
        update: UpdateSettings {
            method: Method::UpdateFinetuneVisibility,
            identify: IdentifySettings::default(),
            finetune: FinetuneSettings::default(),
        },
    };
    let (report, md) =
        run_eval_and_report(&ctx, &run, &after, Some(&data_dir), &eval, &mut |line| {
            println!("{line}")
        })?;
    for row in &report.table2 {
        println!(
            "Table II {}: precision {:?}, recall {:?}, mask recall {:?}",
            row.method, row.precision, row.recall, row.mask_recall
        );
    }
    match args.get(1) {
        Some(_) => println!("report: {}", md.display()),
        None => println!("(pass OUT to keep the run, its report and the datasets)"),
    }
    Ok(())
}
