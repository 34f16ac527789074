//! `import` by round trip: a built-in dataset exported in the layouts of a real capture (a
//! nerfstudio capture in a tilted, shifted frame in other units with its sparse points, SAM's
//! per-image mask folders, normal images) and imported back gives the same cameras, masks and
//! fit figures; bad captures get errors that name the file and the field.

mod common;

use std::collections::HashMap;
use std::path::Path;

use ingrid::data::Dataset;
use ingrid::data::import::export::{CaptureFrameOf, export_capture};
use ingrid::field::train::fit::{self, FitSettings};
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};
use serde_json::json;

fn import_args(dir: &Path, out: &Path) -> Vec<String> {
    let p = |s: &str| dir.join(s).display().to_string();
    [
        "import",
        "--capture",
        &p("capture"),
        "--sam",
        &p("sam"),
        "--normals",
        &p("normals"),
        "--out",
        &out.display().to_string(),
    ]
    .map(String::from)
    .to_vec()
}

/// Whether two label images are the same partition (labels renamed one to one).
fn same_partition(a: &[u16], b: &[u16]) -> bool {
    let (mut ab, mut ba) = (HashMap::new(), HashMap::new());
    a.iter()
        .zip(b)
        .all(|(x, y)| *ab.entry(*x).or_insert(*y) == *y && *ba.entry(*y).or_insert(*x) == *x)
}

#[test]
fn a_built_in_dataset_comes_back_through_the_capture_layouts() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::load(&common::scene_path("touching_blocks")).unwrap();
    let mut synth = SynthSettings::for_scene(&scene);
    synth.rig.size = 96;
    synth.rig.train_views = 20;
    synth.rig.eval_views = 8;
    let direct_dir = tmp.path().join("direct");
    render_dataset(&scene, &synth, &direct_dir, false, &|_, _| {}).unwrap();
    let direct = Dataset::open(&direct_dir).unwrap();
    export_capture(&direct, tmp.path(), &CaptureFrameOf::example()).unwrap();
    let out = tmp.path().join("imported");
    let mut args = import_args(tmp.path(), &out);
    args.push("--scale=0.37".into());
    let run = common::ingrid(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let imported = Dataset::open(&out).unwrap();
    assert_eq!(imported.frames.len(), direct.frames.len());
    assert!((imported.workspace_min - direct.workspace_min).length() < 1e-6);
    assert!((imported.workspace_max - direct.workspace_max).length() < 1e-6);
    for (a, b) in direct.frames.iter().zip(&imported.frames) {
        assert_eq!(a.split, b.split);
        let (ma, mb) = (a.camera.world_from_camera, b.camera.world_from_camera);
        let moved = (ma.w_axis - mb.w_axis).truncate().length();
        let turned = (ma.z_axis - mb.z_axis).truncate().length();
        assert!(
            moved < 1e-3 && turned < 1e-3,
            "frame {}: {moved} m, {turned}",
            a.index
        );
        assert_eq!(a.camera.intrinsics, b.camera.intrinsics);
        for level in 0..3 {
            let (la, lb) = (
                direct.load_mask(a, level).unwrap(),
                imported.load_mask(b, level).unwrap(),
            );
            assert!(same_partition(&la, &lb), "frame {} level {level}", a.index);
        }
        let (da, db) = (
            direct.load_depth(a).unwrap().unwrap(),
            imported.load_depth(b).unwrap().unwrap(),
        );
        let worst = da
            .iter()
            .zip(&db)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        assert!(worst < 0.002, "frame {}: depth off by {worst} m", a.index);
        assert_eq!(
            direct.load_instance(a).unwrap(),
            imported.load_instance(b).unwrap()
        );
    }
    // The same fit on both gives the same figures (float sums aside).
    let settings = FitSettings {
        iters: 500,
        voxel: 0.01,
        rays_per_step: 4096,
        ..FitSettings::default()
    }
    .with_overrides(&["features.dim=0".into()])
    .unwrap();
    let figures = |data: &Dataset| {
        let rays = TrainingRays::from_dataset(data).unwrap();
        let (field, _, _) = fit::fit(&ctx, data, &rays, settings, 50, &mut |_, _, _| {}).unwrap();
        ingrid::eval::fit_figures(&ctx, data, &field, &settings.march()).unwrap()
    };
    let (a, b) = (figures(&direct), figures(&imported));
    eprintln!("direct {a:?}\nimported {b:?}");
    let (ia, ib) = (a.mask_iou.unwrap(), b.mask_iou.unwrap());
    assert!(ia > 0.5 && (ia - ib).abs() < 0.005, "IoU {ia} / {ib}");
    let (da, db) = (a.depth_l1_m.unwrap(), b.depth_l1_m.unwrap());
    assert!((da - db).abs() < 0.002, "depth L1 {da} / {db}");
}

#[test]
fn bad_captures_are_refused_naming_the_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::load(&common::scene_path("single_mug")).unwrap();
    let mut synth = SynthSettings::for_scene(&scene);
    synth.rig.size = 32;
    synth.rig.train_views = 3;
    synth.rig.eval_views = 0;
    let direct_dir = tmp.path().join("direct");
    render_dataset(&scene, &synth, &direct_dir, false, &|_, _| {}).unwrap();
    export_capture(
        &Dataset::open(&direct_dir).unwrap(),
        tmp.path(),
        &CaptureFrameOf::example(),
    )
    .unwrap();
    let out = tmp.path().join("imported");
    let json_path = tmp.path().join("capture/transforms.json");
    let original = std::fs::read_to_string(&json_path).unwrap();
    let refused = |edit: &dyn Fn(&mut serde_json::Value), scale: &str, expect: &[&str]| {
        let mut v: serde_json::Value = serde_json::from_str(&original).unwrap();
        edit(&mut v);
        std::fs::write(&json_path, v.to_string()).unwrap();
        let mut args = import_args(tmp.path(), &out);
        args.push(format!("--scale={scale}"));
        let run = common::ingrid(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let err = String::from_utf8_lossy(&run.stderr).into_owned();
        assert!(!run.status.success(), "accepted: {expect:?}");
        for e in expect {
            assert!(err.contains(e), "{err} lacks {e}");
        }
        assert!(!out.exists(), "{expect:?} left {}", out.display());
    };
    refused(
        &|v| v["camera_model"] = json!("EQUIRECTANGULAR"),
        "0.37",
        &["transforms.json", "camera_model", "EQUIRECTANGULAR"],
    );
    refused(
        &|v| {
            v["camera_model"] = json!("PINHOLE");
            v["k1"] = json!(0.2);
        },
        "0.37",
        &["transforms.json", "k1", "PINHOLE"],
    );
    refused(
        &|v| v["frames"][1]["transform_matrix"][0][0] = json!(3.0),
        "0.37",
        &["frames[1].transform_matrix"],
    );
    refused(
        &|v| {
            v["frames"][0].as_object_mut().unwrap().remove("fl_x");
        },
        "0.37",
        &["frames[0].fl_x"],
    );
    refused(
        &|v| {
            v.as_object_mut().unwrap().remove("ply_file_path");
        },
        "0.37",
        &["ply_file_path", "--table-plane"],
    );
    refused(&|_| {}, "-1", &["--scale"]);
    // no scale at all
    std::fs::write(&json_path, &original).unwrap();
    let args = import_args(tmp.path(), &out);
    let run = common::ingrid(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && err.contains("--scale") && err.contains("--metric"),
        "{err}"
    );
    // an output folder that holds an input
    let mut args = import_args(tmp.path(), &tmp.path().join("sam/.."));
    args.push("--scale=0.37".into());
    args.push("--overwrite".into());
    let run = common::ingrid(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && err.contains("overlaps --capture"),
        "{err}"
    );
    assert!(tmp.path().join("capture/transforms.json").exists());
    // a SAM mask that does not match its image
    let mask = tmp.path().join("sam/train_000/0.png");
    image::GrayImage::new(8, 8).save(&mask).unwrap();
    refused(&|_| {}, "0.37", &["0.png", "w/h"]);
}
