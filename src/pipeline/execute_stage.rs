//! The execution stage: RUN/actions.json + the run's surface points and tree -> a grasp and a
//! pick-and-place trajectory (RUN/execution.json, RUN/trajectory.csv); with a scene file, the
//! simulated world is updated and rendered into an after-dataset. Obstacles are the run's own
//! surface points (what a real robot would know), never ground truth.

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3};
use serde_json::{Value, json};

use super::{StageError, load_or_extract_points};
use crate::field::points::SurfacePoints;
use crate::robot::collision::Obstacles;
use crate::robot::default_base;
use crate::robot::pick_place::{PickPlace, PickPlaceError, PickPlaceSettings, pick_and_place};
use crate::robot::world_update::{apply_displacement, moved_objects};
use crate::tree::{Tree, read_tree};
use crate::world::Scene;
use crate::world::synth::{SynthSettings, render_dataset};

/// Actions tried, best first, before giving up.
pub const MAX_ACTIONS_TRIED: usize = 10;

/// One candidate action from actions.json.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    node: usize,
    direction_deg: f64,
    distance_m: f64,
    q: f64,
}

fn candidates(plan: &Value) -> Vec<Candidate> {
    let (Some(leaves), Some(table)) = (plan["leaves"].as_array(), plan["q_table"].as_array())
    else {
        return Vec::new();
    };
    let dirs: Vec<f64> = plan["directions_deg"]
        .as_array()
        .map_or(vec![], |a| a.iter().filter_map(Value::as_f64).collect());
    let dists: Vec<f64> = plan["distances_m"]
        .as_array()
        .map_or(vec![], |a| a.iter().filter_map(Value::as_f64).collect());
    let mut out = Vec::new();
    for (k, rows) in table.iter().enumerate() {
        let Some(node) = leaves.get(k).and_then(Value::as_u64) else {
            continue;
        };
        for (i, row) in rows.as_array().into_iter().flatten().enumerate() {
            for (j, q) in row.as_array().into_iter().flatten().enumerate() {
                if let (Some(q), Some(&direction_deg), Some(&distance_m)) =
                    (q.as_f64(), dirs.get(i), dists.get(j))
                {
                    out.push(Candidate {
                        node: node as usize,
                        direction_deg,
                        distance_m,
                        q,
                    });
                }
            }
        }
    }
    out.sort_by(|a, b| b.q.total_cmp(&a.q));
    // one try per target first (the best action of each), then the rest in order
    let mut seen = std::collections::HashSet::new();
    let (firsts, rest): (Vec<Candidate>, Vec<Candidate>) =
        out.into_iter().partition(|c| seen.insert(c.node));
    firsts.into_iter().chain(rest).collect()
}

/// The first field of actions.json that does not hold what `plan` wrote there, as (field,
/// message): the arrays of the sweep and every component's choice (an existing node, one of
/// the swept directions and distances, a displacement that is that move). Without this check
/// a hand-edited or truncated plan made execute fall back to some other action silently.
fn plan_problem(plan: &Value, tree: &Tree) -> Option<(String, String)> {
    let numbers = |key: &str| -> Option<Vec<f64>> {
        plan[key].as_array()?.iter().map(Value::as_f64).collect()
    };
    let bad = |field: String, message: &str| Some((field, message.to_string()));
    let (Some(dirs), Some(dists)) = (numbers("directions_deg"), numbers("distances_m")) else {
        return bad(
            "directions_deg / distances_m".into(),
            "missing or not arrays of numbers",
        );
    };
    for key in ["workspace_min", "workspace_max"] {
        if numbers(key).is_none_or(|v| v.len() != 3 || v.iter().any(|x| !x.is_finite())) {
            return bad(key.into(), "missing or not 3 finite numbers");
        }
    }
    let (Some(leaves), Some(table)) = (plan["leaves"].as_array(), plan["q_table"].as_array())
    else {
        return bad("leaves / q_table".into(), "missing or not arrays");
    };
    if leaves.len() != table.len() {
        return bad("q_table".into(), "needs one table per entry of `leaves`");
    }
    if let Some(k) = leaves
        .iter()
        .position(|n| n.as_u64().is_none_or(|n| n as usize >= tree.nodes.len()))
    {
        return bad(format!("leaves[{k}]"), "not a node of tree.json");
    }
    let Some(components) = plan["components"].as_array() else {
        return bad("components".into(), "missing or not an array");
    };
    for (k, c) in components.iter().enumerate() {
        let field = |key: &str| format!("components[{k}].{key}");
        if c["feasible"].as_bool() != Some(true) {
            continue;
        }
        if c["node"]
            .as_u64()
            .is_none_or(|n| n as usize >= tree.nodes.len())
        {
            return bad(field("node"), "not a node of tree.json");
        }
        let Some(direction) = c["direction_deg"].as_f64().filter(|d| dirs.contains(d)) else {
            return bad(field("direction_deg"), "not one of directions_deg");
        };
        let Some(distance) = c["distance_m"].as_f64().filter(|d| dists.contains(d)) else {
            return bad(field("distance_m"), "not one of distances_m");
        };
        let a = direction.to_radians();
        let expected = [distance * a.cos(), distance * a.sin(), 0.0];
        let given: Option<Vec<f64>> = c["displacement"]
            .as_array()
            .and_then(|d| d.iter().map(Value::as_f64).collect());
        let agrees = given.is_some_and(|g| {
            g.len() == 3 && g.iter().zip(expected).all(|(g, e)| (g - e).abs() < 1e-4)
        });
        if !agrees {
            return bad(
                field("displacement"),
                "not 3 numbers equal to distance_m along direction_deg",
            );
        }
    }
    None
}

/// Why the target's points moved by `d` leave the plan's workspace (horizontally), if they do.
/// The sweep already rules such actions out; this guards hand-edited or foreign plans.
fn outside_workspace(plan: &Value, points: &[DVec3], d: DVec3) -> Option<String> {
    let corner = |key: &str| -> Option<DVec3> {
        let a = plan[key].as_array()?;
        Some(DVec3::new(a.first()?.as_f64()?, a.get(1)?.as_f64()?, 0.0))
    };
    let (lo, hi) = (corner("workspace_min")?, corner("workspace_max")?);
    let margin = 0.01;
    points.iter().map(|&p| p + d).find_map(|p| {
        (p.x < lo.x - margin || p.y < lo.y - margin || p.x > hi.x + margin || p.y > hi.y + margin)
            .then(|| {
                format!(
                    "the displacement leaves the workspace: a target point would be at ({:.3}, {:.3}) m, outside [{:.3}, {:.3}] x [{:.3}, {:.3}]",
                    p.x, p.y, lo.x, hi.x, lo.y, hi.y
                )
            })
    })
}

/// The nodes that move with target `node` (actions.json's `carried`; none for a node that is
/// not a target, such as a part's parent tried as a fallback, whose subtree holds them).
fn carried_with(plan: &Value, node: usize) -> Vec<usize> {
    let Some(k) = plan["leaves"]
        .as_array()
        .and_then(|l| l.iter().position(|n| n.as_u64() == Some(node as u64)))
    else {
        return Vec::new();
    };
    plan["carried"][k]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|n| n.as_u64().map(|n| n as usize))
        .collect()
}

/// Per point (of `count`): whether it belongs to one of `nodes` (ids past the tree's are
/// skipped) or to a node under one of them (children's points are subsets of their parent's,
/// but a tree file need not say so).
fn subtrees_mask(tree: &Tree, nodes: &[usize], count: usize) -> Vec<bool> {
    let mut mask = vec![false; count];
    let mut visited = vec![false; tree.nodes.len()];
    let mut stack: Vec<usize> = nodes
        .iter()
        .copied()
        .filter(|&n| n < tree.nodes.len())
        .collect();
    while let Some(n) = stack.pop() {
        if std::mem::replace(&mut visited[n], true) {
            continue;
        }
        for &p in &tree.nodes[n].points {
            mask[p as usize] = true;
        }
        stack.extend(&tree.nodes[n].children);
    }
    mask
}

/// The target's points and normals; the arm's obstacles: every other point, except points of
/// the same root within 1 cm of the target's box (the rest of the same physical object when
/// the target is one of its parts, like a can's lid; the hand may touch them) and the points of
/// the `riders` (the nodes that move with the target, as the plan moved them); and what the
/// carried object must clear: the points of the other roots (a part's object moves with it),
/// without the points no node holds near the target's box and without the riders'.
fn target_points(
    points: &SurfacePoints,
    tree: &Tree,
    node: usize,
    riders: &[usize],
) -> (Vec<DVec3>, Vec<DVec3>, Obstacles, Obstacles) {
    let n = points.positions.len();
    let inside = subtrees_mask(tree, &[node], n);
    let riding = subtrees_mask(tree, riders, n);
    let root = tree.root_of(node);
    let (lo, hi) = tree.nodes[node].bbox();
    let near_target = |p: Vec3| p.cmpge(lo - 0.01).all() && p.cmple(hi + 0.01).all();
    let mut same_object = vec![false; points.positions.len()];
    for &p in &tree.nodes[root].points {
        same_object[p as usize] = near_target(points.positions[p as usize]);
    }
    let in_root = subtrees_mask(tree, &[root], n);
    let mut assigned = vec![false; points.positions.len()];
    for n in &tree.nodes {
        for &p in &n.points {
            assigned[p as usize] = true;
        }
    }
    let (mut pos, mut nrm, mut other) = (Vec::new(), Vec::new(), Vec::new());
    let mut other_roots = Vec::new();
    for (i, (&p, &n)) in points.positions.iter().zip(&points.normals).enumerate() {
        // a point no node holds (clustering noise) near the target probably belongs to it:
        // as an obstacle it would block every approach to the target's own surface
        let stray_of_target = !assigned[i] && near_target(p);
        if inside[i] {
            pos.push(p.as_dvec3());
            nrm.push(n.as_dvec3());
        } else if !same_object[i] && !riding[i] && !stray_of_target {
            other.push(p.as_dvec3());
        }
        if !in_root[i] && !stray_of_target && !riding[i] {
            other_roots.push(p.as_dvec3());
        }
    }
    (
        pos,
        nrm,
        Obstacles::new(other, 0.02),
        Obstacles::new(other_roots, 0.02),
    )
}

/// What the stage reports (also written as RUN/execution.json).
pub struct Execution {
    pub json: Value,
    pub success: bool,
}

/// The actions to try per connected component, in the order of their chosen actions' Q: the
/// component's choice of actions.json first, then its other targets' best actions, then the
/// rest. A plan without `components` (older files) is one group of every action.
fn component_groups(plan: &Value, tree: &Tree) -> Vec<(Vec<usize>, Vec<Candidate>)> {
    let all = candidates(plan);
    let Some(components) = plan["components"].as_array() else {
        return vec![(Vec::new(), all)];
    };
    let mut groups: Vec<(f64, Vec<usize>, Vec<Candidate>)> = components
        .iter()
        .filter(|c| c["feasible"].as_bool() == Some(true))
        .map(|c| {
            let roots: Vec<usize> = c["roots"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|r| r.as_u64().map(|r| r as usize))
                .collect();
            let chosen = (
                c["node"].as_u64(),
                c["direction_deg"].as_f64(),
                c["distance_m"].as_f64(),
            );
            let mut mine: Vec<Candidate> = all
                .iter()
                .copied()
                .filter(|a| a.node < tree.nodes.len() && roots.contains(&tree.root_of(a.node)))
                .collect();
            if let Some(k) = mine.iter().position(|a| {
                chosen.0 == Some(a.node as u64)
                    && chosen.1.is_some_and(|d| (d - a.direction_deg).abs() < 1e-6)
                    && chosen.2.is_some_and(|d| (d - a.distance_m).abs() < 1e-6)
            }) {
                let first = mine.remove(k);
                mine.insert(0, first);
            }
            (c["q"].as_f64().unwrap_or(f64::NEG_INFINITY), roots, mine)
        })
        .collect();
    groups.sort_by(|a, b| b.0.total_cmp(&a.0));
    groups.into_iter().map(|(_, r, c)| (r, c)).collect()
}

/// The first action of `group` that has a reachable grasp and a collision-free plan, with
/// the failures before it. A target without a grasp that can be reached, approached and lifted
/// has none for any displacement: its other actions are skipped, and its parent (the object a part such as a box's face or a
/// handle belongs to) is tried next with the same displacement, before any other target.
fn first_feasible(
    plan: &Value,
    points: &SurfacePoints,
    tree: &Tree,
    group: &[Candidate],
    base: &glam::DMat4,
    settings: &PickPlaceSettings,
) -> (Option<(Candidate, PickPlace)>, Vec<Value>) {
    let mut tried = Vec::new();
    let mut ungraspable = std::collections::HashSet::new();
    let mut queue: std::collections::VecDeque<Candidate> = group.iter().copied().collect();
    while let Some(c) = queue.pop_front() {
        if ungraspable.contains(&c.node) {
            continue;
        }
        if tried.len() >= MAX_ACTIONS_TRIED {
            break;
        }
        let a = c.direction_deg.to_radians();
        let d = c.distance_m * DVec3::new(a.cos(), a.sin(), 0.0);
        let riders = carried_with(plan, c.node);
        let (pos, nrm, others, other_roots) = target_points(points, tree, c.node, &riders);
        let record = |why: String| json!({"node": c.node, "direction_deg": c.direction_deg, "distance_m": c.distance_m, "q": c.q, "failure": why});
        if let Some(why) = outside_workspace(plan, &pos, d) {
            tried.push(record(why));
            continue;
        }
        match pick_and_place(&pos, &nrm, &others, &other_roots, d, base, settings) {
            Ok(p) => return (Some((c, p)), tried),
            Err(e) => {
                // no grasp, or none that can be reached, approached and lifted: no other
                // displacement of this target can do better
                if matches!(
                    e,
                    PickPlaceError::NoGrasp | PickPlaceError::NoUsableGrasp { .. }
                ) {
                    ungraspable.insert(c.node);
                    if let Some(parent) = tree.nodes[c.node].parent {
                        queue.push_front(Candidate { node: parent, ..c });
                    }
                }
                tried.push(record(e.to_string()));
            }
        }
    }
    (None, tried)
}

/// One executed action's entry of execution.json.
fn action_json(c: &Candidate, p: &PickPlace) -> Value {
    let a = c.direction_deg.to_radians();
    let d = c.distance_m * DVec3::new(a.cos(), a.sin(), 0.0);
    let q = p.grasp.orientation();
    json!({
        "success": true,
        "node": c.node,
        "direction_deg": c.direction_deg,
        "distance_m": c.distance_m,
        "displacement": [d.x, d.y, 0.0],
        "q": c.q,
        "grasp": {"position": p.grasp.position().to_array(), "orientation": [q.x, q.y, q.z, q.w], "width": p.grasp.width, "score": p.grasp.score, "grasps_tried": p.grasps_tried},
        "planning_seconds": p.planning_seconds,
        "path_length_rad": p.path_length_rad,
        "duration_s": p.trajectory.last().map_or(0.0, |s| s.point.t),
        "tracking_error_max_rad": p.tracking_error_max_rad,
        "tracking_error_rms_rad": p.tracking_error_rms_rad,
    })
}

/// Plans (and with `scene` executes) one action per connected component of the run: each
/// component's choice in actions.json, with its own fallbacks, best component first. Each
/// executed move displaces its target's points before the next component is planned, so the
/// arm and the carried object avoid where things are now. execution.json's top-level keys
/// describe the first executed action (as before one action per interaction); `actions[]`
/// has every component's, `displacements` every executed displacement.
pub fn run_execute_stage(
    run: &Path,
    scene: Option<&Path>,
    out: Option<&Path>,
    seed: u64,
    settings: &PickPlaceSettings,
    overwrite: bool,
) -> Result<Execution, StageError> {
    let execution_path = run.join("execution.json");
    let previous = previous_execution(&execution_path, overwrite)?;
    let actions_path = run.join("actions.json");
    let text = crate::input::read_to_string(&actions_path).map_err(|e| StageError::Run {
        path: actions_path.clone(),
        message: format!("cannot read ({e}): run `ingrid-gpu plan` first"),
    })?;
    let plan: Value = serde_json::from_str(&text).map_err(|e| StageError::Run {
        path: actions_path.clone(),
        message: e.to_string(),
    })?;
    let mut scene = scene
        .map(Scene::load)
        .transpose()
        .map_err(|e| StageError::Settings(e.to_string()))?;
    let (mut points, _) = load_or_extract_points(run)?;
    let tree = read_tree(&run.join("tree.json"), points.positions.len())?;
    if let Some((field, message)) = plan_problem(&plan, &tree) {
        return Err(StageError::Run {
            path: actions_path,
            message: format!("{field}: {message}"),
        });
    }
    if let Some(c) = candidates(&plan)
        .iter()
        .find(|c| c.node >= tree.nodes.len())
    {
        return Err(StageError::Run {
            path: actions_path,
            message: format!("leaves: node {} is not in tree.json", c.node),
        });
    }
    if let Some((k, r)) = plan["components"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
        .flat_map(|(k, c)| {
            let roots = c["roots"].as_array().cloned().unwrap_or_default();
            roots.into_iter().map(move |r| (k, r))
        })
        .find(|(_, r)| {
            r.as_u64()
                .is_none_or(|r| !tree.roots.contains(&(r as usize)))
        })
    {
        return Err(StageError::Run {
            path: actions_path,
            message: format!("components[{k}].roots: {r} is not a root of tree.json"),
        });
    }
    let base = default_base();
    let mut json = json!({
        "success": false,
        "robot_base": base.w_axis.truncate().to_array(),
        "settings": {"lift_m": settings.lift_m, "approach_m": settings.approach_m, "speed": settings.speed, "dt_s": settings.dt},
    });
    let (mut actions, mut all_tried, mut displacements) = (Vec::new(), Vec::new(), Vec::new());
    let mut trajectories: Vec<PickPlace> = Vec::new();
    for (roots, group) in component_groups(&plan, &tree) {
        let (done, tried) = first_feasible(&plan, &points, &tree, &group, &base, settings);
        all_tried.extend(tried.iter().cloned());
        let Some((c, p)) = done else {
            actions.push(json!({"roots": roots, "success": false, "fallbacks": tried,
                "failure": if tried.is_empty() { "no feasible action".to_string() } else {
                    format!("none of the {} best actions has a reachable grasp and a collision-free plan", tried.len()) }}));
            continue;
        };
        let mut entry = action_json(&c, &p);
        entry["roots"] = json!(roots);
        entry["fallbacks"] = json!(tried);
        let a = c.direction_deg.to_radians();
        let d = c.distance_m * DVec3::new(a.cos(), a.sin(), 0.0);
        if let Some(scene) = scene.as_mut() {
            let centre = p.grasp.position().as_vec3();
            match moved_objects(scene, centre, 0.03) {
                Ok(moved) => {
                    entry["moved_object_ids"] = json!(
                        moved
                            .iter()
                            .map(|&i| scene.objects[i].spec.id)
                            .collect::<Vec<_>>()
                    );
                    apply_displacement(scene, &moved, Vec3::new(d.x as f32, d.y as f32, 0.0));
                }
                Err(message) => {
                    entry["success"] = json!(false);
                    entry["failure"] = json!(message);
                    actions.push(entry);
                    continue;
                }
            }
        }
        // the next component is planned around where this target is now
        let mut moving = carried_with(&plan, c.node);
        moving.push(c.node);
        let moved = subtrees_mask(&tree, &moving, points.positions.len());
        for (x, _) in points.positions.iter_mut().zip(&moved).filter(|(_, m)| **m) {
            *x += d.as_vec3();
        }
        displacements.push([d.x, d.y, 0.0]);
        actions.push(entry);
        trajectories.push(p);
    }
    json["fallbacks"] = json!(all_tried);
    json["actions"] = json!(actions);
    json["displacements"] = json!(displacements);
    let Some(first) = actions
        .iter()
        .find(|a| a["success"] == json!(true))
        .cloned()
    else {
        let why = match actions.iter().find_map(|a| a["failure"].as_str()) {
            Some(why) => why.to_string(),
            None => "no feasible action in actions.json".to_string(),
        };
        json["failure"] = json!(why);
        if previous == Previous::Succeeded {
            let failed = run.join(FAILED_EXECUTION);
            super::write_json(&failed, &json)?;
            return Err(StageError::Run {
                path: execution_path,
                message: format!(
                    "kept as it was (a successful execution); this one failed ({why}), its \
                     record is {}",
                    failed.display()
                ),
            });
        }
        remove_made_from_the_execution(run)?;
        super::write_json(&execution_path, &json)?;
        return Ok(Execution {
            json,
            success: false,
        });
    };
    for key in [
        "success",
        "node",
        "direction_deg",
        "distance_m",
        "displacement",
        "q",
        "grasp",
        "planning_seconds",
        "path_length_rad",
        "duration_s",
        "tracking_error_max_rad",
        "tracking_error_rms_rad",
        "moved_object_ids",
    ] {
        if !first[key].is_null() {
            json[key] = first[key].clone();
        }
    }
    if let Some(scene) = &scene {
        json["after_scene"] = json!(run.join("after_scene.json").display().to_string());
        if let Some(out) = out {
            // as noisy as the dataset before the interaction, with a fresh seed
            let before = super::eval_stage::before_dataset(run, None)?;
            let synth = match before
                .as_ref()
                .and_then(|b| Some((b, b.meta.ingrid.source.as_ref()?)))
            {
                Some((b, source)) => {
                    let s = SynthSettings::from_source(
                        source,
                        scene,
                        b.frames.first().map_or(256, |f| f.camera.intrinsics.w),
                    );
                    SynthSettings {
                        seed: s.seed.wrapping_add(1).wrapping_add(seed),
                        ..s
                    }
                }
                None => SynthSettings {
                    seed,
                    ..SynthSettings::for_scene(scene)
                },
            };
            render_dataset(scene, &synth, out, overwrite, &|_, _| {})?;
            json["after_dataset"] = json!(out.display().to_string());
        }
    }
    // written only now that the execution (and its after-dataset) is complete
    remove_made_from_the_execution(run)?;
    if let Some(scene) = &scene {
        // the changed scene as a scene file, so that a next interaction can start from it
        super::write_json(
            &run.join("after_scene.json"),
            &scene.file_with_absolute_paths(),
        )?;
    }
    // trajectory.csv: the first action's; trajectory_2.csv, ...: the next components'
    for (k, p) in trajectories.iter().enumerate() {
        let name = if k == 0 {
            "trajectory.csv".to_string()
        } else {
            format!("trajectory_{}.csv", k + 1)
        };
        write_trajectory(&run.join(name), p)?;
    }
    super::write_json(&execution_path, &json)?;
    Ok(Execution {
        json,
        success: true,
    })
}

/// What the run held before this execution.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Previous {
    Nothing,
    Succeeded,
    Failed,
}

/// Refuses to execute into a run that holds an execution unless `overwrite`, and says whether
/// that one succeeded (a failed execution never replaces a successful one).
fn previous_execution(path: &Path, overwrite: bool) -> Result<Previous, StageError> {
    let Ok(text) = crate::input::read_to_string(path) else {
        return Ok(Previous::Nothing);
    };
    if !overwrite {
        return Err(StageError::Run {
            path: path.into(),
            message: "the run already holds an execution; pass --overwrite to replace it and \
                      what was made from it (instances.json, update/, eval.json, report.md)"
                .into(),
        });
    }
    let succeeded =
        serde_json::from_str::<Value>(&text).is_ok_and(|e| e["success"].as_bool() == Some(true));
    Ok(if succeeded {
        Previous::Succeeded
    } else {
        Previous::Failed
    })
}

/// Where a failed execution is recorded when the run's execution.json holds a successful one
/// (which it leaves in place).
pub const FAILED_EXECUTION: &str = "execution_failed.json";

/// The files of a run made from its execution (docs/run-folder.md): the execution's own
/// (execution.json, after_scene.json, trajectory*.csv) and what the update and eval made of
/// it. Removed before a new execution is written, so none of them outlives the execution it
/// came from.
pub const MADE_FROM_THE_EXECUTION: [&str; 10] = [
    "execution.json",
    FAILED_EXECUTION,
    "after_scene.json",
    "instances.json",
    "update",
    ".update.partial",
    "eval.json",
    "report.md",
    "report",
    "trajectory.csv",
];

/// The names of `MADE_FROM_THE_EXECUTION` and of the later components' trajectories
/// (trajectory_2.csv, ...) that `run` holds.
pub(super) fn made_from_the_execution(run: &Path) -> Vec<String> {
    let numbered = std::fs::read_dir(run)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("trajectory_") && n.ends_with(".csv"));
    MADE_FROM_THE_EXECUTION
        .into_iter()
        .map(String::from)
        .chain(numbered)
        .filter(|n| std::fs::symlink_metadata(run.join(n)).is_ok())
        .collect()
}

pub(super) fn remove_made_from_the_execution(run: &Path) -> Result<Vec<PathBuf>, StageError> {
    let names = made_from_the_execution(run);
    super::fit_stage::remove_artifacts(run, names.iter().map(String::as_str))
}

/// time, q1..q7 (rad), qd1..qd7 (rad/s), gripper opening (m), one row per sample.
fn write_trajectory(path: &Path, p: &PickPlace) -> Result<(), StageError> {
    let mut text = String::from("t");
    (1..=7).for_each(|i| text += &format!(",q{i}"));
    (1..=7).for_each(|i| text += &format!(",qd{i}"));
    text += ",gripper_m\n";
    for s in &p.trajectory {
        text += &format!("{:.4}", s.point.t);
        s.point
            .q
            .iter()
            .chain(&s.point.qd)
            .for_each(|v| text += &format!(",{v:.6}"));
        text += &format!(",{:.4}\n", s.gripper_m);
    }
    crate::atomic::write(path, text.as_bytes()).map_err(|e| StageError::Run {
        path: path.into(),
        message: e.to_string(),
    })
}
