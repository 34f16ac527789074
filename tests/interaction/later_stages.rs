//! The main test's later stages on its trained run: render-field, `interact`, the CLI's fit.

use super::*;

/// `render-field`: six pictures per chosen frame, at the frame's size.
pub(super) fn render_field_draws_every_picture_on_one_palette(
    tmp: &Path,
    trained: &Path,
    data_dir: &Path,
) {
    // `render-field`: six pictures per chosen frame, at the frame's size.
    let pictures = tmp.join("pictures");
    common::ingrid_ok(&[
        "render-field",
        "--run",
        trained.to_str().unwrap(),
        "--data",
        data_dir.to_str().unwrap(),
        "--out",
        pictures.to_str().unwrap(),
        "--frames",
        "0,17",
    ]);
    for name in ["depth", "opacity", "normal", "coarse", "mid", "fine"] {
        for frame in [0, 17] {
            let path = pictures.join(format!("frame_{frame:04}_{name}.png"));
            assert_eq!(
                image::image_dimensions(&path).unwrap(),
                (64, 64),
                "{}",
                path.display()
            );
        }
    }
    // one palette for both frames, written beside them
    let scales: serde_json::Value =
        serde_json::from_slice(&std::fs::read(pictures.join("scales.json")).unwrap()).unwrap();
    let (near, far) = (
        scales["depth_near_m"].as_f64(),
        scales["depth_far_m"].as_f64(),
    );
    assert!(
        matches!((near, far), (Some(n), Some(f)) if 0.2 < n && n < f && f < 1.5),
        "{scales}"
    );
    assert_eq!(scales["pca"].as_array().map(Vec::len), Some(3), "{scales}");
}

/// `interact`, the loop `demo` runs, on a copy of the trained field: its stages in order,
pub(super) fn interact_runs_every_stage_in_order(
    ctx: &ingrid::gpu::GpuContext,
    tmp: &Path,
    trained: &Path,
    data_dir: &Path,
) {
    // `interact`, the loop `demo` runs, on a copy of the trained field: its stages in order,
    // each announced before its result, and their files; an execution that finds no grasp
    // on this 400-step fit ends it with that error, after the plan.
    let interacted = tmp.join("interacted");
    std::fs::create_dir_all(&interacted).unwrap();
    for file in ["field.safetensors", "fit.json"] {
        std::fs::copy(trained.join(file), interacted.join(file)).unwrap();
    }
    let mut settings = ingrid::pipeline::InteractionSettings::default();
    settings.actions.view_size = 32;
    settings.update.finetune.iters = 5;
    settings.eval.update = settings.update;
    settings.eval.views = vec![2];
    settings.eval.trials = 1;
    settings.eval.methods = vec![ingrid::finetune::Method::UpdateFinetuneVisibility];
    let scene_file = common::scene_path("single_mug");
    let after_interaction = tmp.join("after_interaction");
    let paths = ingrid::pipeline::InteractionPaths {
        run: &interacted,
        before: data_dir,
        scene: &scene_file,
        after: &after_interaction,
    };
    let mut heard = Vec::new();
    let result = ingrid::pipeline::interact(ctx, paths, &settings, &mut |e| {
        use ingrid::pipeline::Event;
        heard.push(match e {
            Event::Started(stage) => format!("start {stage}"),
            Event::VisibilityProgress { .. } => return,
            Event::Visibility(_) => "visibility".into(),
            Event::Tree(..) => "tree".into(),
            Event::Plan(..) => "plan".into(),
            Event::Executed(_) => "execute".into(),
            Event::Updated(_) => "update".into(),
            Event::EvalProgress(_) => return,
            Event::Evaluated(..) => "eval".into(),
        })
    });
    let stages = ["visibility", "tree", "plan", "execute", "update", "eval"];
    let mut expected: Vec<String> = stages
        .iter()
        .flat_map(|s| [format!("start {s}"), s.to_string()])
        .collect();
    match result {
        Ok(done) => {
            assert!(done.execution.success && done.report.exists());
            for file in [
                "tree_eval.json",
                "actions.json",
                "instances.json",
                "eval.json",
            ] {
                assert!(interacted.join(file).exists(), "{file}");
            }
            assert!(Dataset::open(&after_interaction).is_ok());
        }
        Err(e @ ingrid::pipeline::InteractionError::NotExecuted { .. }) => {
            expected.truncate(7);
            assert!(
                e.to_string().starts_with("execute: nothing was moved"),
                "{e}"
            );
            assert!(!interacted.join("instances.json").exists());
        }
        Err(e) => panic!("interact: {:#}", anyhow::Error::from(e)),
    }
    assert_eq!(heard, expected);
}

/// The CLI writes field.safetensors and fit.json with the contract keys.
pub(super) fn the_cli_fit_writes_the_contract_keys(tmp: &Path, data_dir: &Path) {
    // The CLI writes field.safetensors and fit.json with the contract keys.
    let run = tmp.join("run");
    common::ingrid_ok(&[
        "fit",
        "--data",
        data_dir.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--iters",
        "20",
        "--voxel",
        "0.01",
        "--rays",
        "1024",
    ]);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("fit.json")).unwrap()).unwrap();
    for key in ["iters", "seconds", "device", "losses"] {
        assert!(json.get(key).is_some(), "fit.json lacks {key}");
    }
    assert!(json["eval"]["mask_iou"].is_number() && json["eval"]["depth_l1_m"].is_number());
    let loaded = load_field(&run.join("field.safetensors")).unwrap();
    assert_eq!(loaded.geometry.grid.dims, [51, 61, 31]);
    assert_eq!(
        loaded.features.map(|f| f.dim),
        Some(8),
        "features saved beside the geometry"
    );
}
