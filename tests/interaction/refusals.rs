//! The main test's refusals: hand-edited plans, stale executions, a tree without nodes.

use super::*;

/// A hand-edited plan (displacements out of the workspace, a node that is no root, a choice the
/// sweep did not score) is refused, naming it; a plan written anew makes the execution stale;
/// an earlier stage re-run under a plan and an execution needs --overwrite.
/// `plan_bytes` is the run's actions.json, `first` its execution.json, which `success` says.
pub(super) fn bad_plans_and_stale_executions_are_refused(
    tmp: &Path,
    trained: &Path,
    data_dir: &Path,
    plan_bytes: &[u8],
    success: bool,
    first: &[u8],
) {
    let plan: serde_json::Value = serde_json::from_slice(plan_bytes).unwrap();
    // a hand-edited plan whose displacements leave the workspace: a clear failure, exit
    // non-zero; it replaces a failed execution, and never a successful one
    let mut far = plan.clone();
    far["distances_m"] = serde_json::json!(vec![3.0; 20]);
    for c in far["components"].as_array_mut().unwrap() {
        let a = c["direction_deg"].as_f64().unwrap().to_radians();
        c["distance_m"] = serde_json::json!(3.0);
        c["displacement"] = serde_json::json!([3.0 * a.cos(), 3.0 * a.sin(), 0.0]);
    }
    std::fs::write(trained.join("actions.json"), far.to_string()).unwrap();
    let run_s = trained.to_str().unwrap();
    let out = common::ingrid(&["execute", "--run", run_s, "--overwrite"]);
    assert!(!out.status.success(), "{}", common::text(&out));
    let record = if success {
        assert_eq!(
            std::fs::read(trained.join("execution.json")).unwrap(),
            first
        );
        assert!(common::text(&out).contains("kept as it was"));
        "execution_failed.json"
    } else {
        "execution.json"
    };
    let execution: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trained.join(record)).unwrap()).unwrap();
    let why = execution["fallbacks"][0]["failure"].as_str().unwrap();
    assert!(why.contains("leaves the workspace"), "{why}");
    // a plan whose component names a node that is no root of tree.json: refused, named
    // a component whose choice is not one the sweep scored: refused, named
    let feasible = plan["components"]
        .as_array()
        .unwrap()
        .iter()
        .position(|c| c["feasible"] == true);
    if let Some(k) = feasible {
        for (key, value) in [
            ("distance_m", serde_json::json!(0.123456)),
            ("node", serde_json::json!(999)),
            ("displacement", serde_json::json!([100.0, 0.0, 0.0])),
        ] {
            let mut edited = plan.clone();
            edited["components"][k][key] = value;
            std::fs::write(trained.join("actions.json"), edited.to_string()).unwrap();
            let out = common::ingrid(&["execute", "--run", run_s, "--overwrite"]);
            let field = format!("components[{k}].{key}");
            assert!(
                !out.status.success() && common::text(&out).contains(&field),
                "{key}: {}",
                common::text(&out)
            );
        }
    }
    let mut stranger = plan.clone();
    stranger["components"][0]["roots"] = serde_json::json!([999]);
    std::fs::write(trained.join("actions.json"), stranger.to_string()).unwrap();
    let out = common::ingrid(&["execute", "--run", run_s, "--overwrite"]);
    assert!(
        !out.status.success() && common::text(&out).contains("components[0].roots"),
        "{}",
        common::text(&out)
    );
    // the execution was made from the plan as written: another plan (even the same content
    // written anew) makes it stale, which the stages after it refuse, naming both
    std::fs::write(trained.join("actions.json"), plan.to_string()).unwrap();
    let out = common::ingrid(&[
        "update",
        "--run",
        run_s,
        "--data",
        data_dir.to_str().unwrap(),
    ]);
    let text = common::text(&out);
    assert!(
        !out.status.success()
            && text.contains("execution.json")
            && text.contains("made from another actions.json"),
        "{text}"
    );
    std::fs::write(trained.join("actions.json"), plan_bytes).unwrap();
    // a re-run of an earlier stage (in a copy of the run's files): refused while the plan and
    // the execution made from the old artifacts exist, and with --overwrite they go first
    let copy = tmp.join("rerun");
    std::fs::create_dir_all(&copy).unwrap();
    for entry in std::fs::read_dir(trained).unwrap().flatten() {
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), copy.join(entry.file_name())).unwrap();
        }
    }
    let copy_s = copy.to_str().unwrap();
    let data_s = data_dir.to_str().unwrap();
    let tree_before = std::fs::read(copy.join("tree.json")).unwrap();
    for (stage, made) in [
        (vec!["tree", "--run", copy_s], "actions.json"),
        (vec!["points", "--run", copy_s], "tree.json"),
        (
            vec!["visibility", "--run", copy_s, "--data", data_s],
            "actions.json",
        ),
        (
            vec!["plan", "--run", copy_s, "--data", data_s],
            "execution.json",
        ),
    ] {
        let out = common::ingrid(&stage);
        let msg = common::text(&out);
        assert!(
            !out.status.success() && msg.contains(made) && msg.contains("--overwrite"),
            "{stage:?}: {msg}"
        );
    }
    assert_eq!(std::fs::read(copy.join("tree.json")).unwrap(), tree_before);
    assert!(copy.join("execution.json").exists() && copy.join("actions.json").exists());
    let out = common::ingrid_ok(&["tree", "--run", copy_s, "--overwrite"]);
    assert!(
        common::text(&out).contains("removed") && common::text(&out).contains("execution.json"),
        "{}",
        common::text(&out)
    );
    assert!(!copy.join("execution.json").exists() && !copy.join("actions.json").exists());
    common::ingrid_ok(&[
        "plan",
        "--run",
        copy_s,
        "--data",
        data_s,
        "--set",
        "view_size=32",
    ]);
}

/// A tree with no nodes: an explicit empty result, not a crash
pub(super) fn a_tree_without_nodes_plans_nothing(tmp: &Path, trained: &Path, data_dir: &Path) {
    // a tree with no nodes: an explicit empty result, not a crash
    let empty = tmp.join("empty_tree");
    std::fs::create_dir_all(&empty).unwrap();
    for f in [
        "field.safetensors",
        "fit.json",
        "points.safetensors",
        "visibility.safetensors",
    ] {
        std::fs::copy(trained.join(f), empty.join(f)).unwrap();
    }
    std::fs::write(
        empty.join("tree.json"),
        r#"{"nodes": [], "roots": [], "components": [], "settings": {}}"#,
    )
    .unwrap();
    let out = common::ingrid_ok(&[
        "plan",
        "--run",
        empty.to_str().unwrap(),
        "--data",
        data_dir.to_str().unwrap(),
    ]);
    assert!(
        common::text(&out).contains("no feasible action"),
        "{}",
        common::text(&out)
    );
}
