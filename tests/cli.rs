//! The `ingrid-gpu` command line, as a user runs it.

mod common;

use std::process::Command;

use common::{ingrid, text};

#[test]
fn info_json_names_the_adapter() {
    let out = ingrid(&["info", "--json"]);
    assert!(out.status.success(), "{}", text(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "name",
        "backend",
        "device_type",
        "float_atomics",
        "max_storage_buffer_binding_size",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {v}");
    }
    // every adapter found is listed, the one in use among them
    let listed = v["adapters"].as_array().expect("adapters");
    assert!(listed.iter().any(|a| a["name"] == v["name"]), "{v}");
    let out = ingrid(&["info"]);
    assert!(out.status.success() && text(&out).contains("adapter:"));
    assert!(text(&out).contains("adapters found"));
}

#[test]
fn no_matching_adapter_says_how_to_install_one() {
    let out = Command::new(env!("CARGO_BIN_EXE_ingrid-gpu"))
        .args(["info"])
        .env("WGPU_ADAPTER_NAME", "no-such-gpu-anywhere")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let msg = text(&out);
    assert!(
        msg.contains("no GPU adapter") && msg.contains("mesa-vulkan-drivers"),
        "{msg}"
    );
}

#[test]
fn render_then_check_data() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("cups");
    let scene = common::scene_path("stacked_cups");
    let args = [
        "render",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--size",
        "64",
        "--mask-noise",
        "0.8",
        "--normal-noise-deg",
        "3",
        "--seed",
        "9",
    ];
    let out = ingrid(&args);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("50 train + 33 eval"), "{}", text(&out));
    // off a terminal, progress is plain lines on stderr; --quiet leaves only the result
    let progress = String::from_utf8_lossy(&out.stderr);
    assert!(progress.contains("rendered 50/83 views"), "{progress}");
    let quiet_dir = tmp.path().join("quiet");
    let quiet_args: Vec<&str> = args
        .iter()
        .map(|&a| {
            if a == out_dir.to_str().unwrap() {
                quiet_dir.to_str().unwrap()
            } else {
                a
            }
        })
        .chain(["--quiet"])
        .collect();
    let quiet = ingrid(&quiet_args);
    assert!(quiet.status.success(), "{}", text(&quiet));
    assert!(
        quiet.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&quiet.stderr)
    );
    assert!(String::from_utf8_lossy(&quiet.stdout).contains("50 train + 33 eval"));

    let again = ingrid(&args);
    assert!(
        !again.status.success() && text(&again).contains("--overwrite"),
        "refuses to clobber"
    );

    let out = ingrid(&["check-data", out_dir.to_str().unwrap()]);
    let msg = text(&out);
    assert!(out.status.success(), "{msg}");
    assert!(
        msg.contains("50 train, 33 eval, 64 x 64")
            && msg.contains("coarse")
            && msg.contains("fine"),
        "{msg}"
    );

    let out = ingrid(&["check-data", out_dir.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frames_eval"], 33);

    // a reader that went away (`check-data DIR | head -0`): a quiet end, not a panic
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_ingrid-gpu"))
        .args(["check-data", out_dir.to_str().unwrap()])
        .stdout(writer)
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        !msg.contains("panicked") && out.status.code() != Some(101),
        "{msg}"
    );
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
    }

    let sheet = tmp.path().join("sheet.png");
    let out = ingrid(&[
        "preview",
        out_dir.to_str().unwrap(),
        "--frame",
        "2",
        "--out",
        sheet.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    assert_eq!(image::image_dimensions(&sheet).unwrap(), (5 * 64, 64));
}

#[test]
fn bad_input_exits_non_zero_with_file_and_field_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("bad.json");
    std::fs::write(&scene, r#"{"name": "bad", "objects": [{"id": 1, "name": "far", "mesh": {"cylinder": {"radius": 0.03, "height": 0.1}}, "position": [0.9, 0, 0], "color": [1, 1, 1]}]}"#).unwrap();
    let out_dir = tmp.path().join("out");
    let out = ingrid(&[
        "render",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--size",
        "32",
    ]);
    let msg = text(&out);
    assert!(!out.status.success());
    assert!(
        msg.contains("bad.json") && msg.contains("objects[0].position"),
        "{msg}"
    );
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "only the scene file is there"
    );

    let out = ingrid(&["check-data", tmp.path().to_str().unwrap()]);
    assert!(!out.status.success() && text(&out).contains("transforms.json"));

    let out = ingrid(&[
        "render",
        "--scene",
        "missing.json",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success() && text(&out).contains("missing.json"));
}

#[test]
fn fit_set_names_unknown_settings_before_touching_anything() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let args = |set: &'static str| {
        let out = ingrid(&[
            "fit",
            "--data",
            "/nonexistent",
            "--out",
            run.to_str().unwrap(),
            "--set",
            set,
        ]);
        (out.status.success(), text(&out))
    };
    let (ok, msg) = args("w_fog=1");
    assert!(!ok && msg.contains("no setting `w_fog`"), "{msg}");
    let (ok, msg) = args("w_distortion=much");
    assert!(!ok && msg.contains("--set w_distortion=much"), "{msg}");
    assert!(!run.exists(), "nothing written");
}

#[test]
fn tree_refuses_runs_without_points_and_bad_points_files() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path();
    let tree = |extra: &[&str]| {
        let mut args = vec!["tree", "--run", run.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = ingrid(&args);
        (out.status.success(), text(&out))
    };
    let (ok, msg) = tree(&[]);
    assert!(!ok && msg.contains("ingrid-gpu fit"), "{msg}");
    std::fs::write(
        run.join("points.safetensors"),
        b"\x10\0\0\0\0\0\0\0{\"positions\": 1}",
    )
    .unwrap();
    let (ok, msg) = tree(&[]);
    assert!(
        !ok && msg.contains("points.safetensors") && msg.contains("positions"),
        "{msg}"
    );
    let (ok, msg) = tree(&["--set", "tree.duplicate_iou=high"]);
    assert!(!ok && msg.contains("tree.duplicate_iou"), "{msg}");
    let (ok, msg) = tree(&["--set", "tree.containment=1.5"]);
    assert!(!ok && msg.contains("containment 1.5"), "{msg}");
    let (ok, msg) = tree(&["--min-cluster-size", "1"]);
    assert!(!ok && msg.contains("min_cluster_size"), "{msg}");
    assert!(!run.join("tree.json").exists(), "nothing written");
}

/// A fitted run is replaced only with --overwrite, and then nothing made from the old field
/// stays beside the new one (a user's own file does).
#[test]
fn fit_into_a_fitted_run_needs_overwrite_and_removes_what_the_old_field_made() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let scene = common::scene_path("single_mug");
    let (data_s, scene_s) = (data.to_str().unwrap(), scene.to_str().unwrap());
    common::ingrid_ok(&[
        "render", "--scene", scene_s, "--out", data_s, "--size", "32",
    ]);
    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    let fit = |extra: &[&str]| {
        let mut args = vec!["fit", "--data", data_s, "--out", run_s, "--iters", "2"];
        args.extend(extra);
        args.extend(["--voxel", "0.02", "--feature-dim", "0"]);
        ingrid(&args)
    };
    assert!(fit(&[]).status.success());
    let stale = ["tree.json", "points.safetensors", "actions.json"];
    for f in stale {
        std::fs::write(run.join(f), "old").unwrap();
    }
    std::fs::create_dir_all(run.join("update")).unwrap();
    std::fs::write(run.join("notes.txt"), "mine").unwrap();
    let before = std::fs::read(run.join("field.safetensors")).unwrap();

    let out = fit(&[]);
    assert!(
        !out.status.success() && text(&out).contains("--overwrite"),
        "{}",
        text(&out)
    );
    assert_eq!(
        std::fs::read(run.join("field.safetensors")).unwrap(),
        before
    );
    assert!(run.join("tree.json").exists(), "a refusal changes nothing");

    let out = fit(&["--overwrite", "--seed", "3"]);
    assert!(out.status.success(), "{}", text(&out));
    for f in stale.iter().chain(&["update"]) {
        assert!(!run.join(f).exists(), "{f} made from the old field is gone");
    }
    assert!(run.join("fit.json").exists() && run.join("notes.txt").exists());
}

/// `fit` writes a run only into a new, empty or run folder, never into the dataset or a folder
/// of the user's; a fitted run's later stages refuse another dataset than the one it was fitted
/// on (fit.json's `data_fingerprint`), so another scene's views never read as its own.
#[test]
fn fit_keeps_to_run_folders_and_stages_refuse_another_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, other) = (tmp.path().join("data"), tmp.path().join("other"));
    let scene = common::scene_path("single_mug");
    let (data_s, other_s, scene_s) = (
        data.to_str().unwrap(),
        other.to_str().unwrap(),
        scene.to_str().unwrap(),
    );
    for (out, seed) in [(data_s, "0"), (other_s, "1")] {
        common::ingrid_ok(&[
            "render", "--scene", scene_s, "--out", out, "--size", "32", "--seed", seed,
        ]);
    }
    let fit = |out: &str| {
        ingrid(&[
            "fit",
            "--data",
            data_s,
            "--out",
            out,
            "--iters",
            "2",
            "--voxel",
            "0.02",
            "--feature-dim",
            "0",
        ])
    };
    let before = std::fs::read(data.join("transforms.json")).unwrap();
    let out = fit(data_s);
    assert!(
        !out.status.success() && text(&out).contains("overlaps --data"),
        "{}",
        text(&out)
    );
    let mine = tmp.path().join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("thesis.tex"), "x").unwrap();
    let out = fit(mine.to_str().unwrap());
    assert!(
        !out.status.success() && text(&out).contains("thesis.tex"),
        "{}",
        text(&out)
    );
    assert!(!mine.join("field.safetensors").exists() && !data.join("field.safetensors").exists());
    assert_eq!(std::fs::read(data.join("transforms.json")).unwrap(), before);

    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    assert!(fit(run_s).status.success());
    let out = ingrid(&["visibility", "--run", run_s, "--data", other_s]);
    assert!(
        !out.status.success() && text(&out).contains("not the dataset this run was fitted on"),
        "{}",
        text(&out)
    );
    assert!(!run.join("visibility.safetensors").exists());
    common::ingrid_ok(&["visibility", "--run", run_s, "--data", data_s]);
    // a fit.json that does not parse is refused, naming the field, not taken as no record
    let fit_json = std::fs::read_to_string(run.join("fit.json")).unwrap();
    let mut broken: serde_json::Value = serde_json::from_str(&fit_json).unwrap();
    broken["eval"] = serde_json::json!(3);
    std::fs::write(run.join("fit.json"), broken.to_string()).unwrap();
    let args = [
        "visibility",
        "--run",
        run_s,
        "--data",
        data_s,
        "--overwrite",
    ];
    let out = ingrid(&args);
    assert!(
        !out.status.success() && text(&out).contains("fit.json: eval: invalid type"),
        "{}",
        text(&out)
    );
    std::fs::write(run.join("fit.json"), fit_json).unwrap();
    // more new views than the after-dataset has training frames, a first view past them
    for (flag, value) in [("--views", "1000"), ("--first-view", "1000")] {
        let out = ingrid(&["update", "--run", run_s, "--data", data_s, flag, value]);
        assert!(
            !out.status.success() && text(&out).contains("training frames"),
            "{flag}: {}",
            text(&out)
        );
    }
    assert!(!run.join("instances.json").exists() && !run.join("update").exists());
    // eval checks its views before it loads the run (which has no tree yet)
    let out = ingrid(&["eval", "--run", run_s, "--data", data_s, "--views", "1000"]);
    assert!(
        !out.status.success() && text(&out).contains("training frames"),
        "{}",
        text(&out)
    );
    assert!(!run.join("eval.json").exists());
    // flags a later step would refuse are refused before anything is written
    let r = tmp.path().join("r");
    let demo = tmp.path().join("demo");
    for args in [
        vec![
            "render",
            "--scene",
            scene_s,
            "--out",
            r.to_str().unwrap(),
            "--mask-noise",
            "5",
        ],
        vec!["demo", "--fit-iters", "0", "--out", demo.to_str().unwrap()],
        vec!["demo", "--views", "2,x", "--out", demo.to_str().unwrap()],
    ] {
        let out = ingrid(&args);
        assert!(!out.status.success(), "{args:?}: {}", text(&out));
    }
    assert!(!r.exists() && !demo.exists(), "a refusal writes nothing");
}

/// A `fit` killed at any moment leaves the old complete run or one every later stage refuses:
/// killed while training, nothing of it is written (a fitted run keeps its field, fit.json and
/// what was made from them); killed after the field but before fit.json, the field has no
/// fit.json and `points`, `tree`, `visibility` and `plan` refuse it.
#[test]
fn a_killed_fit_leaves_the_old_run_or_one_that_later_stages_refuse() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let scene = common::scene_path("single_mug");
    let (data_s, scene_s) = (data.to_str().unwrap(), scene.to_str().unwrap());
    common::ingrid_ok(&[
        "render",
        "--scene",
        scene_s,
        "--out",
        data_s,
        "--size",
        "32",
        "--views",
        "8",
        "--eval-views",
        "2",
    ]);
    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    let small = ["--voxel", "0.02", "--feature-dim", "0"];
    // killed once training has started (a progress line), into a new run and into a fitted one
    let fit_and_kill = |extra: &[&str]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ingrid-gpu"))
            .args([
                "fit", "--data", data_s, "--out", run_s, "--iters", "1000000",
            ])
            .args(small)
            .args(extra)
            .stderr(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        let stderr = BufReader::new(child.stderr.take().unwrap());
        let training = stderr
            .lines()
            .map_while(Result::ok)
            .any(|l| l.starts_with("step"));
        assert!(training, "fit never reported a step");
        child.kill().unwrap();
        child.wait().unwrap();
    };
    fit_and_kill(&[]);
    assert!(
        !run.join("field.safetensors").exists() && !run.join("fit.json").exists(),
        "a fit killed while training wrote nothing"
    );
    common::ingrid_ok(&[
        "fit", "--data", data_s, "--out", run_s, "--iters", "2", small[0], small[1], small[2],
        small[3],
    ]);
    std::fs::write(run.join("tree.json"), "made from the field").unwrap();
    let kept: Vec<(&str, Vec<u8>)> = ["field.safetensors", "fit.json", "tree.json"]
        .into_iter()
        .map(|f| (f, std::fs::read(run.join(f)).unwrap()))
        .collect();
    fit_and_kill(&["--overwrite"]);
    for (f, bytes) in &kept {
        assert_eq!(&std::fs::read(run.join(f)).unwrap(), bytes, "{f} as it was");
    }
    // the moment between the new field and its fit.json
    std::fs::remove_file(run.join("fit.json")).unwrap();
    std::fs::remove_file(run.join("tree.json")).unwrap();
    for stage in [
        vec!["points", "--run", run_s],
        vec!["tree", "--run", run_s],
        vec!["visibility", "--run", run_s, "--data", data_s],
        vec!["plan", "--run", run_s, "--data", data_s],
    ] {
        let out = ingrid(&stage);
        assert!(
            !out.status.success() && text(&out).contains("the fit did not finish"),
            "{stage:?}: {}",
            text(&out)
        );
    }
}
