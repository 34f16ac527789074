//! A tiny fit of the mug on lavapipe and every stage after it on its run: points, tree,
//! visibility, plan, execute, update, eval, render-field, `interact` and the CLI's fit, with
//! their artifacts read back typed and bad input refused along the way.

mod common;
#[path = "interaction/later_stages.rs"]
mod later_stages;
#[path = "interaction/read_back.rs"]
mod read_back;
#[path = "interaction/refusals.rs"]
mod refusals;

use std::path::Path;

use common::fits::{copy_dir, tiny_dataset, tiny_settings};
use ingrid::data::Dataset;
use ingrid::field::GeometryField;
use ingrid::field::io::load_field;
use ingrid::field::train::fit::{self};
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};
use later_stages::{
    interact_runs_every_stage_in_order, render_field_draws_every_picture_on_one_palette,
    the_cli_fit_writes_the_contract_keys,
};
use read_back::every_artifact_reads_back_typed;
use refusals::{a_tree_without_nodes_plans_nothing, bad_plans_and_stale_executions_are_refused};

/// The rows of `tree_eval.json`, and of Table II after INGRID's two.
const PASSIVE_METHODS: [&str; 6] = [
    "coarse",
    "mid",
    "fine",
    "leaves",
    "perfect_grouping",
    "perfect_grouping_all",
];

#[test]
fn a_tiny_fit_learns_the_mug() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    let data = Dataset::open(&tiny_dataset(tmp.path(), "single_mug", 16, 6)).unwrap();
    let rays = TrainingRays::from_dataset(&data).unwrap();
    assert_eq!(rays.rays.len(), 16 * 64 * 64);
    let settings = tiny_settings();
    let untrained = ingrid::eval::fit_figures(
        &ctx,
        &data,
        &GeometryField::new(
            ingrid::field::GridParams::covering(
                data.workspace_min,
                data.workspace_max,
                settings.voxel,
            ),
            0.0,
        ),
        &settings.march(),
    )
    .unwrap();
    let mut logged = Vec::new();
    let (field, features, report) =
        fit::fit(&ctx, &data, &rays, settings, 10, &mut |step, l, _| {
            logged.push((step, l.mask, l.contrastive))
        })
        .unwrap();
    let eval = ingrid::eval::fit_figures(&ctx, &data, &field, &settings.march()).unwrap();
    eprintln!("untrained {untrained:?}, trained {eval:?}, losses {logged:?}");
    assert_eq!(logged.len(), 40);
    let late = logged[36..].iter().map(|l| l.1).sum::<f32>() / 4.0;
    assert!(late < 0.5 * logged[0].1, "the mask loss falls: {logged:?}");
    let (iou, depth) = (eval.mask_iou.unwrap(), eval.depth_l1_m.unwrap());
    assert!(eval.frames == 6 && iou > 0.7, "{eval:?}");
    assert!(
        iou > untrained.mask_iou.unwrap_or(0.0) + 0.3 && depth < 0.05,
        "{untrained:?} -> {eval:?}"
    );
    assert!(field.values.iter().all(|v| v.is_finite()));
    assert_eq!(report.iters, 400);
    let features = features.expect("feature fields are on by default");
    let initial = ingrid::field::FeatureField::random(field.grid, 8, settings.seed ^ 0xFEA7);
    assert!(features.values.iter().all(|v| v.is_finite()));
    assert_ne!(features.values, initial.values, "the features trained");
    let figures =
        ingrid::eval::evaluate_features(&ctx, &data, &field, &features, &settings.march()).unwrap();
    assert_eq!(
        figures.iter().map(|f| &*f.level).collect::<Vec<_>>(),
        ["coarse", "mid", "fine"]
    );
    // One object: every query's nearest reference is that object.
    assert!(
        figures
            .iter()
            .all(|f| f.queries > 0 && f.references > 0 && f.nn_accuracy == Some(1.0)),
        "{figures:?}"
    );
    // Features start after 30% of the steps, once the density has formed.
    let contrastive: Vec<f32> = logged.iter().map(|l| l.2).collect();
    assert!(
        contrastive[..12].iter().all(|&c| c == 0.0) && contrastive[12..].iter().all(|&c| c > 0.0),
        "{contrastive:?}"
    );

    // `points` on the trained field: a shell inside the mug's box, with features.
    let trained = tmp.path().join("trained");
    std::fs::create_dir_all(&trained).unwrap();
    let shift = settings.march().shift;
    ingrid::field::io::save_field(
        &trained.join("field.safetensors"),
        &field,
        Some(&features),
        shift,
    )
    .unwrap();
    // a field without fit.json is an unfinished fit: every later stage refuses it
    let out = common::ingrid(&["points", "--run", trained.to_str().unwrap()]);
    assert!(
        !out.status.success() && common::text(&out).contains("the fit did not finish"),
        "{}",
        common::text(&out)
    );
    let fit_file = ingrid::pipeline::fit_file::FitFile {
        report,
        eval: ingrid::pipeline::fit_file::FitEval {
            figures: eval,
            features: Some(figures),
        },
        data: None,
        data_fingerprint: None,
    };
    ingrid::pipeline::fit_file::write_fit(&trained.join("fit.json"), &fit_file).unwrap();
    common::ingrid_ok(&["points", "--run", trained.to_str().unwrap()]);
    let ply = std::fs::read(trained.join("points.ply")).unwrap();
    assert!(
        ply.starts_with(b"ply\nformat binary_little_endian 1.0\n")
            && trained.join("points.safetensors").exists()
    );
    let points = ingrid::field::points::surface_points(&field, Some(&features), shift, 0.5);
    let mug = &data.gt_objects[0];
    let near = |p: &glam::Vec3| {
        p.cmpge(glam::Vec3::from(mug.bbox_min) - 0.02).all()
            && p.cmple(glam::Vec3::from(mug.bbox_max) + 0.02).all()
    };
    let inside = points.positions.iter().filter(|p| near(p)).count();
    assert!(
        points.positions.len() > 20 && inside as f32 > 0.9 * points.positions.len() as f32,
        "{inside} of {} points near the mug",
        points.positions.len()
    );

    // `tree` on the trained run: one mug, so a node whose box overlaps the mug's (this
    // 400-step, 1 cm fit carries fog: 0.41 here; the oracle tests check the boxes closely),
    // and Table II rows.
    let data_dir = tmp.path().join("data");
    let out = common::ingrid_ok(&[
        "tree",
        "--run",
        trained.to_str().unwrap(),
        "--data",
        data_dir.to_str().unwrap(),
    ]);
    let tree = ingrid::tree::read_tree(&trained.join("tree.json"), points.positions.len()).unwrap();
    let mug_box = (
        glam::Vec3::from(mug.bbox_min),
        glam::Vec3::from(mug.bbox_max),
    );
    let best = tree
        .nodes
        .iter()
        .map(|n| ingrid::eval::box_iou(n.bbox(), mug_box))
        .fold(0.0, f32::max);
    assert!(
        best > 0.3,
        "best node box IoU {best}\n{}",
        common::text(&out)
    );
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join("tree_eval.json")).unwrap()).unwrap();
    let methods: Vec<&str> = eval["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["method"].as_str().unwrap())
        .collect();
    assert_eq!(methods, PASSIVE_METHODS);
    // the bound groups the points by the objects the views see: one mug, masks not scored
    let bound = &eval["methods"][4];
    assert_eq!(bound["instances"], 1);
    assert!(bound["mask_recall"].is_null() && bound["precision"].as_f64().unwrap() > 0.3);
    // its twin keeps the unverified points with the mug, so its masks are scored
    let all = &eval["methods"][5];
    assert_eq!(all["instances"], 1);
    assert!(all["mask_recall"].is_number() && all["precision"].as_f64().unwrap() > 0.3);
    // a run of points alone has no field to render the masks with: boxes scored, masks null
    let points_only = tmp.path().join("points_only");
    std::fs::create_dir(&points_only).unwrap();
    let points_file = |run: &Path| run.join("points.safetensors");
    std::fs::copy(points_file(&trained), points_file(&points_only)).unwrap();
    common::ingrid_ok(&[
        "tree",
        "--run",
        points_only.to_str().unwrap(),
        "--data",
        data_dir.to_str().unwrap(),
    ]);
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(points_only.join("tree_eval.json")).unwrap())
            .unwrap();
    let all = &eval["methods"][5];
    assert!(all["mask_recall"].is_null() && all["precision"].as_f64().unwrap() > 0.3);
    assert_eq!(eval["mask_pairs"], 0);

    // `visibility` and `plan` on the trained run (64 x 64 views, 1 cm voxels)
    // with --json, each command's result is one JSON document on stdout: the artifact it wrote
    let out = common::ingrid_ok(&[
        "visibility",
        "--run",
        trained.to_str().unwrap(),
        "--data",
        data_dir.to_str().unwrap(),
        "--json",
    ]);
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join("visibility.json")).unwrap()).unwrap();
    assert_eq!(printed, written);
    let vis = ingrid::visibility::load_visibility(&trained.join("visibility.safetensors")).unwrap();
    let seen = vis.values.iter().filter(|&&u| u > 0.5).count();
    assert!(seen > 20, "{seen} well-seen object voxels");
    assert!(trained.join("visibility").join("frame_0016.png").exists());
    let out = common::ingrid_ok(&[
        "plan",
        "--run",
        trained.to_str().unwrap(),
        "--data",
        data_dir.to_str().unwrap(),
        "--set",
        "view_size=32",
        "--json",
    ]);
    let plan_bytes = std::fs::read(trained.join("actions.json")).unwrap();
    let plan: serde_json::Value = serde_json::from_slice(&plan_bytes).unwrap();
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(printed["q_table"], plan["q_table"]);
    let table = plan["q_table"].as_array().unwrap();
    assert!(!table.is_empty() && table.iter().all(|t| t.as_array().unwrap().len() == 12));
    assert_eq!(table[0][0].as_array().unwrap().len(), 20);
    let chosen = &plan["components"][0];
    assert!(
        chosen["feasible"].as_bool().unwrap(),
        "{}",
        common::text(&out)
    );
    assert_eq!(chosen["displacement"][2].as_f64(), Some(0.0));
    // `execute` without a scene only plans: execution.json either way, the trajectory on success
    let out = common::ingrid(&["execute", "--run", trained.to_str().unwrap()]);
    let execution: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join("execution.json")).unwrap()).unwrap();
    let success = execution["success"].as_bool().unwrap();
    assert_eq!(out.status.success(), success, "{}", common::text(&out));
    if success {
        let csv = std::fs::read_to_string(trained.join("trajectory.csv")).unwrap();
        assert!(csv.starts_with("t,q1,") && csv.lines().count() > 10);
        assert_eq!(
            execution["grasp"]["orientation"].as_array().unwrap().len(),
            4
        );
        // one entry per feasible component, the first executed one repeated at the top level
        let actions = execution["actions"].as_array().unwrap();
        let executed = actions.iter().filter(|a| a["success"] == true).count();
        assert!(executed >= 1 && actions.len() <= plan["components"].as_array().unwrap().len());
        assert_eq!(
            execution["displacements"].as_array().unwrap().len(),
            executed
        );
        assert_eq!(execution["displacements"][0], execution["displacement"]);
    } else {
        assert!(execution["failure"].is_string());
    }
    // executing again needs --overwrite; the refusal leaves the execution as it was
    let first = std::fs::read(trained.join("execution.json")).unwrap();
    let out = common::ingrid(&["execute", "--run", trained.to_str().unwrap()]);
    assert!(
        !out.status.success() && common::text(&out).contains("--overwrite"),
        "{}",
        common::text(&out)
    );
    assert_eq!(
        std::fs::read(trained.join("execution.json")).unwrap(),
        first
    );
    bad_plans_and_stale_executions_are_refused(
        tmp.path(),
        &trained,
        &data_dir,
        &plan_bytes,
        success,
        &first,
    );
    let data_s = data_dir.to_str().unwrap();
    // `update` and `eval` from new views of the mug moved 6 cm (a tiny after-dataset)
    let after_dir = tmp.path().join("after");
    let mut scene = Scene::load(&common::scene_path("single_mug")).unwrap();
    ingrid::robot::world_update::apply_displacement(
        &mut scene,
        &[0],
        glam::Vec3::new(0.0, 0.06, 0.0),
    );
    let mut synth = SynthSettings::for_scene(&scene);
    synth.rig.size = 64;
    synth.rig.train_views = 8;
    synth.rig.eval_views = 3;
    synth.mask_noise.level = 0.0;
    render_dataset(&scene, &synth, &after_dir, false, &|_, _| {}).unwrap();
    let (run_s, after_s) = (trained.to_str().unwrap(), after_dir.to_str().unwrap());
    let quick = [
        "--set",
        "finetune.iters=5",
        "--set",
        "finetune.scratch_iters=10",
    ];
    let out = common::ingrid_ok(
        &[
            &[
                "update", "--run", run_s, "--data", after_s, "--views", "2", "--json",
            ][..],
            &quick,
        ]
        .concat(),
    );
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(printed["update"]["views"].as_array().map(Vec::len), Some(2));
    assert!(printed["instances"]["instances"].is_array(), "{printed}");
    let instances: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join("instances.json")).unwrap()).unwrap();
    let moved: Vec<f64> = instances["instances"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["translation_m"][1].as_f64().unwrap())
        .collect();
    assert!(
        moved.iter().any(|&y| (y - 0.06).abs() < 0.02),
        "instances moved by {moved:?} in y (truth 0.06)\n{}",
        common::text(&out)
    );
    assert!(trained.join("update").join("field.safetensors").exists());
    // the points labelled with the answer, one row per surface point of the run
    let ply = std::fs::read(trained.join("instances.ply")).unwrap();
    let points = ingrid::field::points::read_safetensors(&trained.join("points.safetensors"))
        .unwrap()
        .positions
        .len();
    let head = String::from_utf8_lossy(&ply[..ply.len().min(600)]).to_string();
    assert!(
        head.contains(&format!("element vertex {points}\n"))
            && head.contains("property int instance"),
        "{head}"
    );
    // a mesh per instance of the answer, the mug's with faces
    let obj = std::fs::read_to_string(trained.join("meshes").join("instance_0.obj")).unwrap();
    assert!(
        obj.starts_with("# ingrid instance 0") && obj.lines().any(|l| l.starts_with("f ")),
        "{}",
        &obj[..obj.len().min(400)]
    );
    // the updated field as the next interaction's run: its stages take the after-dataset
    let next = tmp.path().join("run_2");
    let after_data = Dataset::open(&after_dir).unwrap();
    ingrid::pipeline::next_run(&trained, &after_data, &next).unwrap();
    assert_eq!(
        std::fs::read(next.join("field.safetensors")).unwrap(),
        std::fs::read(trained.join("update").join("field.safetensors")).unwrap()
    );
    let fit = ingrid::pipeline::Run::at(&next).fit().unwrap();
    assert_eq!(
        fit.data_fingerprint.as_deref(),
        Some(&*after_data.fingerprint)
    );
    // its visibility.json says where the visibility came from, and names the after-dataset
    match ingrid::pipeline::Run::at(&next)
        .visibility_summary()
        .unwrap()
    {
        ingrid::pipeline::VisibilityFile::Updated(u) => {
            assert!(u.from_update.ends_with("update"), "{u:?}");
            assert!(Path::new(&u.data).ends_with(after_dir.file_name().unwrap()));
        }
        other => panic!("{other:?}"),
    }
    let next_s = next.to_str().unwrap();
    common::ingrid_ok(&["tree", "--run", next_s, "--data", after_s]);
    let out = common::ingrid(&["tree", "--run", next_s, "--data", data_s, "--overwrite"]);
    assert!(
        !out.status.success() && common::text(&out).contains("not the dataset"),
        "{}",
        common::text(&out)
    );
    let bad = common::ingrid(&["update", "--run", run_s, "--data", after_s, "--views", "0"]);
    assert!(!bad.status.success());
    // new views without any foreground, or of another workspace: refused, the update untouched
    let updated = trained.join("update").join("field.safetensors");
    let before_bad = std::fs::read(&updated).unwrap();
    let blank = tmp.path().join("after_blank");
    copy_dir(&after_dir, &blank);
    for level in ["coarse", "mid", "fine"] {
        for entry in std::fs::read_dir(blank.join("masks").join(level)).unwrap() {
            let path = entry.unwrap().path();
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(64, 64)
                .save(&path)
                .unwrap();
        }
    }
    let out = common::ingrid(&["update", "--run", run_s, "--data", blank.to_str().unwrap()]);
    assert!(
        !out.status.success() && common::text(&out).contains("is labelled"),
        "{}",
        common::text(&out)
    );
    let moved = tmp.path().join("after_elsewhere");
    copy_dir(&after_dir, &moved);
    let json = std::fs::read_to_string(moved.join("transforms.json")).unwrap();
    let mut t: serde_json::Value = serde_json::from_str(&json).unwrap();
    t["ingrid"]["workspace_min"][0] = serde_json::json!(-0.5);
    std::fs::write(moved.join("transforms.json"), t.to_string()).unwrap();
    let out = common::ingrid(&["update", "--run", run_s, "--data", moved.to_str().unwrap()]);
    assert!(
        !out.status.success() && common::text(&out).contains("another workspace"),
        "{}",
        common::text(&out)
    );
    // new views recorded as of another scene, or rendered with another rig: refused, named
    for (key, value, what) in [
        ("scene", serde_json::json!("ycb_clutter"), "another scene"),
        ("fov_deg", serde_json::json!(75.0), "another rig"),
    ] {
        let other = tmp.path().join(format!("after_{key}"));
        copy_dir(&after_dir, &other);
        let json = std::fs::read_to_string(other.join("transforms.json")).unwrap();
        let mut t: serde_json::Value = serde_json::from_str(&json).unwrap();
        t["ingrid"]["source"][key] = value;
        std::fs::write(other.join("transforms.json"), t.to_string()).unwrap();
        let out = common::ingrid(&["update", "--run", run_s, "--data", other.to_str().unwrap()]);
        let text = common::text(&out);
        assert!(
            !out.status.success() && text.contains(what) && text.contains(key),
            "{text}"
        );
    }
    assert_eq!(std::fs::read(&updated).unwrap(), before_bad);
    common::ingrid_ok(
        &[
            &[
                "eval", "--run", run_s, "--data", after_s, "--views", "2", "--trials", "1",
            ][..],
            &["--methods", "update,update+finetune+visibility,scratch"],
            &quick,
        ]
        .concat(),
    );
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join("eval.json")).unwrap()).unwrap();
    let rows = eval["table1"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    every_artifact_reads_back_typed(&trained);
    for key in [
        "method",
        "views",
        "trial",
        "vsd_bop",
        "depth_l1_m",
        "mask_iou",
        "seconds",
    ] {
        assert!(rows.iter().all(|r| !r[key].is_null()), "table1 lacks {key}");
    }
    let table2: Vec<&str> = eval["table2"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["method"].as_str().unwrap())
        .collect();
    assert_eq!(table2[..2], ["ingrid", "identified"]);
    assert_eq!(table2[2..], PASSIVE_METHODS);
    // every component says whether the interaction resolved it or INGRID guessed passively
    let components = eval["components"].as_array().unwrap();
    assert!(!components.is_empty());
    assert!(components.iter().all(|c| c["resolved"].is_boolean()));
    let md = std::fs::read_to_string(trained.join("report.md")).unwrap();
    assert!(md.contains("Table II"));
    // the plots are drawn in the report and exist
    for plot in [
        "losses.svg",
        "table1_iou.svg",
        "table1_depth.svg",
        "table2.svg",
    ] {
        assert!(
            md.contains(&format!("(report/{plot})")) && trained.join("report").join(plot).exists(),
            "{plot}"
        );
    }

    // more trials: Table II per trial (each from other new views) and the spread of both tables
    common::ingrid_ok(
        &[
            &[
                "eval", "--run", run_s, "--data", after_s, "--views", "2", "--trials", "2",
            ][..],
            &["--methods", "update"],
            &quick,
        ]
        .concat(),
    );
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join("eval.json")).unwrap()).unwrap();
    let trials = eval["table2_trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2);
    assert_ne!(trials[0]["frames"], trials[1]["frames"]);
    for spread in eval["table2_spread"]
        .as_array()
        .unwrap()
        .iter()
        .chain(eval["table1_spread"].as_array().unwrap())
    {
        for (key, figure) in spread.as_object().unwrap() {
            if let Some(f) = figure.as_object().filter(|f| f.contains_key("mean")) {
                let (lo, mean, hi) = (f["min"].as_f64(), f["mean"].as_f64(), f["max"].as_f64());
                if let (Some(lo), Some(mean), Some(hi)) = (lo, mean, hi) {
                    assert!(lo <= mean && mean <= hi, "{key}: {f:?}");
                    assert_eq!(f["trials"], 2, "{key}");
                }
            }
        }
    }
    assert_eq!(
        eval["table2_spread"][0]["method"], "ingrid",
        "{}",
        eval["table2_spread"]
    );
    assert!(
        std::fs::read_to_string(trained.join("report.md"))
            .unwrap()
            .contains("Over 2 trials")
    );
    // the update, the instances and the evaluation record what they were made from: a tree
    // replaced under them (the same nodes written anew) makes them stale
    let records: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join("provenance.json")).unwrap()).unwrap();
    for made in ["instances.json", "update/update.json", "eval.json"] {
        assert!(
            records[made]["execution.json"].is_string() && records[made]["tree.json"].is_string(),
            "{made}: {records}"
        );
    }
    let tree_bytes = std::fs::read(trained.join("tree.json")).unwrap();
    let tree_value: serde_json::Value = serde_json::from_slice(&tree_bytes).unwrap();
    std::fs::write(trained.join("tree.json"), tree_value.to_string()).unwrap();
    let err = ingrid::pipeline::next_run(&trained, &after_data, &tmp.path().join("run_3"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("update.json") && err.contains("made from another tree.json"),
        "{err}"
    );
    assert!(!tmp.path().join("run_3").exists(), "nothing written");
    std::fs::write(trained.join("tree.json"), &tree_bytes).unwrap();
    ingrid::pipeline::next_run(&trained, &after_data, &tmp.path().join("run_3")).unwrap();

    a_tree_without_nodes_plans_nothing(tmp.path(), &trained, &data_dir);
    render_field_draws_every_picture_on_one_palette(tmp.path(), &trained, &data_dir);
    interact_runs_every_stage_in_order(&ctx, tmp.path(), &trained, &data_dir);
    the_cli_fit_writes_the_contract_keys(tmp.path(), &data_dir);
}
