//! The dataset format: write, read back, and refuse bad input with the file and field named.

mod common;

use std::path::{Path, PathBuf};

use ingrid::data::{Dataset, DatasetWriter, Split};
use ingrid::pipeline::check_dataset as check;
use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};

/// A small dataset: `views` train views, 1 eval view, 32 x 32.
fn small_dataset(dir: &Path, views: u32) -> PathBuf {
    let scene = Scene::load(&common::scene_path("stacked_cups")).unwrap();
    let mut settings = SynthSettings::for_scene(&scene);
    settings.rig.size = 32;
    settings.rig.train_views = views;
    settings.rig.eval_views = 1;
    let out = dir.join("data");
    render_dataset(&scene, &settings, &out, false, &|_, _| {}).unwrap();
    out
}

fn edit_json(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join("transforms.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
}

/// `warnings` (check-data's) hold one that contains `text`.
fn assert_warns(warnings: &[String], text: &str) {
    assert!(
        warnings.iter().any(|w| w.contains(text)),
        "{text}: {warnings:?}"
    );
}

/// Opens and loads every frame; returns the error text.
fn open_err(dir: &Path) -> String {
    let result = Dataset::open(dir).and_then(|d| {
        d.frames
            .iter()
            .try_for_each(|f| d.load_images(f).map(|_| ()))
    });
    match result {
        Ok(()) => panic!("{} was accepted", dir.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_rendered_dataset_reads_back_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::load(&common::scene_path("stacked_cups")).unwrap();
    let mut settings = SynthSettings::for_scene(&scene);
    settings.rig.size = 64;
    let out = tmp.path().join("cups");
    let report = render_dataset(&scene, &settings, &out, false, &|_, _| {}).unwrap();
    assert_eq!((report.train, report.eval), (50, 33));

    let data = Dataset::open(&out).unwrap();
    assert_eq!(data.frames_in(Split::Train).count(), 50);
    assert_eq!(data.frames_in(Split::Eval).count(), 33);
    assert_eq!(data.gt_objects.len(), 3);
    let images = data.load_images(&data.frames[0]).unwrap();
    let known: Vec<_> = images
        .normal
        .iter()
        .filter(|n| **n != glam::Vec3::ZERO)
        .collect();
    assert!(known.len() > 1000 && known.iter().all(|n| (n.length() - 1.0).abs() < 1e-3));
    assert!(images.masks.iter().all(|m| m.iter().any(|&l| l > 0)));
    let instance = images.instance.unwrap();
    assert!([1u16, 2, 3].iter().all(|id| instance.contains(id)));
    let depth = images.depth.unwrap();
    assert!(depth.iter().all(|&d| d == 0.0 || (0.2..2.0).contains(&d)));

    let summary = check(&out).unwrap();
    assert_eq!(
        (summary.frames_train, summary.frames_eval, summary.width),
        (50, 33, 64)
    );
    assert!(
        summary.levels[2].labels_mean >= summary.levels[0].labels_mean,
        "fine has at least as many labels as coarse"
    );
    assert!(summary.warnings.is_empty(), "{:?}", summary.warnings);
}

#[test]
fn check_data_warns_about_what_cannot_train() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_dataset(tmp.path(), 3);
    // frame 1 turned around (it looks away from the table), frame 2 names frame 0's image
    edit_json(&data, |v| {
        let m = &mut v["frames"][1]["transform_matrix"];
        for row in 0..3 {
            let z = m[row][2].as_f64().unwrap();
            m[row][2] = serde_json::json!(-z);
            let x = m[row][0].as_f64().unwrap();
            m[row][0] = serde_json::json!(-x);
        }
        v["frames"][2]["file_path"] = v["frames"][0]["file_path"].clone();
    });
    let warnings = check(&data).unwrap().warnings;
    assert_warns(
        &warnings,
        "1 of 3 training cameras do not see the workspace: frames [1]",
    );
    assert_warns(&warnings, "train_000.png is named by frames [0, 2]");
    // every mask level blank in every frame: fit would refuse it
    let blank = image::GrayImage::new(32, 32);
    for level in ["coarse", "mid", "fine"] {
        for entry in std::fs::read_dir(data.join("masks").join(level)).unwrap() {
            image::DynamicImage::ImageLuma8(blank.clone())
                .into_luma16()
                .save(entry.unwrap().path())
                .unwrap();
        }
    }
    let warnings = check(&data).unwrap().warnings;
    assert_warns(&warnings, "no training pixel is labelled");
}

#[test]
fn missing_files_and_malformed_json_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = small_dataset(tmp.path(), 2);
    std::fs::remove_file(dir.join("images/train_001.png")).unwrap();
    let err = open_err(&dir);
    assert!(
        err.contains("transforms.json") && err.contains("frames[1].file_path"),
        "{err}"
    );

    std::fs::write(dir.join("transforms.json"), "{ \"frames\": [ }").unwrap();
    let err = open_err(&dir);
    assert!(
        err.contains("transforms.json") && err.contains("line 1"),
        "{err}"
    );

    std::fs::remove_file(dir.join("transforms.json")).unwrap();
    assert!(open_err(&dir).contains("cannot read"));
}

#[test]
fn bad_poses_and_intrinsics_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = small_dataset(tmp.path(), 2);
    edit_json(&dir, |v| {
        v["frames"][0]["transform_matrix"][0][0] = 2.0.into()
    });
    let err = open_err(&dir);
    assert!(
        err.contains("frames[0].transform_matrix") && err.contains("orthonormal"),
        "{err}"
    );

    edit_json(&dir, |v| {
        v["frames"][0]["transform_matrix"][0][0] = 1.0.into();
        v["frames"][0]["transform_matrix"][3][1] = 0.5.into();
    });
    assert!(open_err(&dir).contains("last row"));

    // JSON has no NaN: an overflowing number is the closest a file gets to non-finite.
    let path = dir.join("transforms.json");
    let text = std::fs::read_to_string(&path).unwrap().replacen(
        "\"transform_matrix\":[[",
        "\"transform_matrix\":[[1e999,",
        1,
    );
    std::fs::write(&path, text).unwrap();
    assert!(open_err(&dir).contains("transforms.json"));

    let dir = small_dataset(&tmp.path().join("b"), 2);
    edit_json(&dir, |v| {
        v.as_object_mut().unwrap().remove("fl_x");
    });
    let err = open_err(&dir);
    assert!(err.contains("frames[0].fl_x"), "{err}");
}

#[test]
fn distorted_cameras_are_refused_not_fitted_as_pinholes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = small_dataset(tmp.path(), 2);
    // OPENCV with zero distortion is a pinhole
    edit_json(&dir, |v| {
        v["camera_model"] = "OPENCV".into();
        v["k1"] = 0.0.into();
    });
    Dataset::open(&dir).unwrap();
    edit_json(&dir, |v| v["frames"][1]["k1"] = 0.2.into());
    let err = open_err(&dir);
    assert!(
        err.contains("frames[1].k1") && err.contains("undistort"),
        "{err}"
    );
    edit_json(&dir, |v| {
        v["frames"][1]["k1"] = 0.0.into();
        v["p2"] = (-0.01).into();
    });
    assert!(open_err(&dir).contains("p2"));
    edit_json(&dir, |v| {
        v.as_object_mut().unwrap().remove("p2");
        v["camera_model"] = "OPENCV_FISHEYE".into();
    });
    let err = open_err(&dir);
    assert!(
        err.contains("camera_model") && err.contains("OPENCV_FISHEYE"),
        "{err}"
    );
}

#[test]
fn check_data_warns_about_no_training_frame_and_a_grid_too_large() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_dataset(tmp.path(), 2);
    edit_json(&data, |v| {
        v["ingrid"]["workspace_min"] = serde_json::json!([-1000.0, -1000.0, 0.0]);
        v["ingrid"]["workspace_max"] = serde_json::json!([1000.0, 1000.0, 1.0]);
        for f in v["frames"].as_array_mut().unwrap() {
            f["split"] = "eval".into();
        }
    });
    let warnings = check(&data).unwrap().warnings;
    assert_warns(&warnings, "no frame has split \"train\"");
    assert_warns(&warnings, "MiB: `fit` refuses it");
}

#[test]
fn images_of_the_wrong_size_or_bit_depth_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = small_dataset(tmp.path(), 2);
    image::RgbImage::new(16, 16)
        .save(dir.join("images/train_000.png"))
        .unwrap();
    let err = open_err(&dir);
    assert!(
        err.contains("train_000.png") && err.contains("16 x 16") && err.contains("32 x 32"),
        "{err}"
    );

    let dir = small_dataset(&tmp.path().join("b"), 2);
    image::GrayImage::new(32, 32)
        .save(dir.join("masks/mid/train_001.png"))
        .unwrap();
    let err = open_err(&dir);
    assert!(
        err.contains("mask_paths.mid") && err.contains("16-bit grayscale") && err.contains("L8"),
        "{err}"
    );
}

#[test]
fn paths_that_leave_the_dataset_folder_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = small_dataset(tmp.path(), 2);
    std::fs::copy(
        dir.join("images/train_000.png"),
        tmp.path().join("outside.png"),
    )
    .unwrap();
    edit_json(&dir, |v| {
        v["frames"][0]["file_path"] = "../outside.png".into()
    });
    let err = open_err(&dir);
    assert!(
        err.contains("frames[0].file_path") && err.contains("leaves the dataset folder"),
        "{err}"
    );

    let outside = tmp.path().join("outside.png").display().to_string();
    edit_json(&dir, |v| {
        v["frames"][0]["file_path"] = "images/train_000.png".into();
        v["frames"][0]["normal_path"] = outside.into();
    });
    assert!(open_err(&dir).contains("absolute"));
}

#[test]
fn an_unfinished_dataset_leaves_nothing_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let target = tmp.path().join("never");
    {
        let writer = DatasetWriter::create(&target, false).unwrap();
        writer
            .write_u16("masks/fine/a.png", 2, 2, &[1, 2, 3, 4])
            .unwrap();
        // dropped without finish(), as when a later frame fails
    }
    assert!(!target.exists());
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "staging folder removed"
    );

    // A finished one refuses to be overwritten unless asked.
    let dir = small_dataset(tmp.path(), 1);
    let refused = DatasetWriter::create(&dir, false).unwrap_err();
    assert!(
        matches!(refused.remedy, Some(ingrid::base::Remedy::Overwrite(_))),
        "{refused}"
    );
    let writer = DatasetWriter::create(&dir, true).unwrap();
    writer.write_u16("x.png", 1, 1, &[7]).unwrap();
    writer.finish().unwrap();
    assert!(dir.join("x.png").exists() && !dir.join("transforms.json").exists());
}

/// `--overwrite` replaces only what ingrid wrote, and never an input of the same command.
#[test]
fn overwrite_never_deletes_a_folder_ingrid_did_not_write() {
    use ingrid::data::write::{OUTPUT_MARKER, check_not_an_input};
    let tmp = tempfile::tempdir().unwrap();
    // someone's folder: refused by name, left as it was
    let theirs = tmp.path().join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::write(theirs.join("thesis.tex"), "precious").unwrap();
    let err = DatasetWriter::create(&theirs, true)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("thesis.tex") && err.contains("theirs"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(theirs.join("thesis.tex")).unwrap(),
        "precious"
    );
    // a file is not a folder ingrid wrote
    let file = tmp.path().join("scene.json");
    std::fs::write(&file, "{}").unwrap();
    assert!(DatasetWriter::create(&file, true).is_err() && file.exists());

    // what the writer wrote carries the marker and is replaced
    let ours = tmp.path().join("ours");
    let writer = DatasetWriter::create(&ours, false).unwrap();
    writer.write_u16("a.png", 1, 1, &[1]).unwrap();
    writer.finish().unwrap();
    assert!(ours.join(OUTPUT_MARKER).is_file());
    let writer = DatasetWriter::create(&ours, true).unwrap();
    writer.write_u16("b.png", 1, 1, &[2]).unwrap();
    writer.finish().unwrap();
    assert!(ours.join("b.png").exists() && !ours.join("a.png").exists());

    // a dataset written before the marker (only a dataset's entries) is replaced too
    let legacy = small_dataset(&tmp.path().join("old"), 1);
    std::fs::remove_file(legacy.join(OUTPUT_MARKER)).unwrap();
    assert!(DatasetWriter::create(&legacy, true).is_ok());

    // an output that is or holds an input is refused; one inside an input is fine
    let run = tmp.path().join("run");
    std::fs::create_dir_all(&run).unwrap();
    for out in [
        run.clone(),
        tmp.path().to_path_buf(),
        run.join("..").join("run"),
    ] {
        let err = check_not_an_input(&out, &[("--run", &run)]).unwrap_err();
        assert!(err.to_string().contains("--run"), "{err}");
    }
    assert!(check_not_an_input(&run.join("renders"), &[("--run", &run)]).is_ok());
    assert!(check_not_an_input(&tmp.path().join("elsewhere"), &[("--run", &run)]).is_ok());
}
