//! The execution stage: RUN/actions.json + the run's surface points and tree -> a grasp and a
//! pick-and-place trajectory (RUN/execution.json, RUN/trajectory.csv); with a scene file, the
//! simulated world is updated and rendered into an after-dataset. Obstacles are the run's own
//! surface points (what a real robot would know), never ground truth.

use std::path::Path;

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

/// The target's points and normals; the arm's obstacles: every other point, except points of
/// the same root within 1 cm of the target's box (the rest of the same physical object when
/// the target is one of its parts, like a can's lid; the hand may touch them); and what the
/// carried object must clear: the points of the other roots (a part's object moves with it),
/// without the points no node holds near the target's box.
fn target_points(
    points: &SurfacePoints,
    tree: &Tree,
    node: usize,
) -> (Vec<DVec3>, Vec<DVec3>, Obstacles, Obstacles) {
    let mut inside = vec![false; points.positions.len()];
    let mut stack = vec![node];
    while let Some(n) = stack.pop() {
        for &p in &tree.nodes[n].points {
            inside[p as usize] = true;
        }
        stack.extend(&tree.nodes[n].children);
    }
    let mut root = node;
    while let Some(p) = tree.nodes[root].parent {
        root = p;
    }
    let (lo, hi) = tree.nodes[node].bbox();
    let near_target = |p: Vec3| p.cmpge(lo - 0.01).all() && p.cmple(hi + 0.01).all();
    let mut same_object = vec![false; points.positions.len()];
    for &p in &tree.nodes[root].points {
        same_object[p as usize] = near_target(points.positions[p as usize]);
    }
    let mut in_root = vec![false; points.positions.len()];
    let mut stack = vec![root];
    while let Some(n) = stack.pop() {
        for &p in &tree.nodes[n].points {
            in_root[p as usize] = true;
        }
        stack.extend(&tree.nodes[n].children);
    }
    let mut assigned = vec![false; points.positions.len()];
    for n in &tree.nodes {
        for &p in &n.points {
            assigned[p as usize] = true;
        }
    }
    let (mut pos, mut nrm, mut other) = (Vec::new(), Vec::new(), Vec::new());
    let mut other_roots = Vec::new();
    for (i, (&p, &n)) in points.positions.iter().zip(&points.normals).enumerate() {
        if inside[i] {
            pos.push(p.as_dvec3());
            nrm.push(n.as_dvec3());
        } else if !same_object[i] {
            other.push(p.as_dvec3());
        }
        // a point no node holds (clustering noise) near the target probably belongs to it
        let stray_of_target = !assigned[i] && near_target(p);
        if !in_root[i] && !stray_of_target {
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

/// Plans (and with `scene` executes) the best feasible action of the run.
pub fn run_execute_stage(
    run: &Path,
    scene: Option<&Path>,
    out: Option<&Path>,
    seed: u64,
    settings: &PickPlaceSettings,
) -> Result<Execution, StageError> {
    let actions_path = run.join("actions.json");
    let text = std::fs::read_to_string(&actions_path).map_err(|e| StageError::Run {
        path: actions_path.clone(),
        message: format!("cannot read ({e}): run `ingrid-gpu plan` first"),
    })?;
    let plan: Value = serde_json::from_str(&text).map_err(|e| StageError::Run {
        path: actions_path.clone(),
        message: e.to_string(),
    })?;
    let scene = scene
        .map(Scene::load)
        .transpose()
        .map_err(|e| StageError::Settings(e.to_string()))?;
    let (points, _) = load_or_extract_points(run)?;
    let tree = read_tree(&run.join("tree.json"), points.positions.len())?;
    let base = default_base();
    let mut tried = Vec::new();
    let mut done: Option<(Candidate, PickPlace)> = None;
    // a target without a reachable grasp has none for any displacement: skip its other actions
    let mut ungraspable = std::collections::HashSet::new();
    for c in candidates(&plan) {
        if ungraspable.contains(&c.node) {
            continue;
        }
        if tried.len() >= MAX_ACTIONS_TRIED {
            break;
        }
        if c.node >= tree.nodes.len() {
            return Err(StageError::Run {
                path: actions_path,
                message: format!("node {} is not in tree.json", c.node),
            });
        }
        let a = c.direction_deg.to_radians();
        let d = c.distance_m * DVec3::new(a.cos(), a.sin(), 0.0);
        let (pos, nrm, others, other_roots) = target_points(&points, &tree, c.node);
        if let Some(why) = outside_workspace(&plan, &pos, d) {
            tried.push(json!({"node": c.node, "direction_deg": c.direction_deg, "distance_m": c.distance_m, "q": c.q, "failure": why}));
            continue;
        }
        match pick_and_place(&pos, &nrm, &others, &other_roots, d, &base, settings) {
            Ok(p) => {
                done = Some((c, p));
                break;
            }
            Err(e) => {
                if e == PickPlaceError::NoGrasp {
                    ungraspable.insert(c.node);
                }
                tried.push(json!({"node": c.node, "direction_deg": c.direction_deg, "distance_m": c.distance_m, "q": c.q, "failure": e.to_string()}))
            }
        }
    }
    let mut json = json!({
        "success": false,
        "fallbacks": tried,
        "robot_base": base.w_axis.truncate().to_array(),
        "settings": {"lift_m": settings.lift_m, "approach_m": settings.approach_m, "speed": settings.speed, "dt_s": settings.dt},
    });
    let Some((c, p)) = done else {
        json["failure"] = json!(if tried.is_empty() {
            "no feasible action in actions.json".to_string()
        } else {
            format!(
                "none of the {} best actions has a reachable grasp and a collision-free plan",
                tried.len()
            )
        });
        super::write_json(&run.join("execution.json"), &json)?;
        return Ok(Execution {
            json,
            success: false,
        });
    };
    let a = c.direction_deg.to_radians();
    let d = c.distance_m * DVec3::new(a.cos(), a.sin(), 0.0);
    let q = p.grasp.orientation();
    json["success"] = json!(true);
    json["node"] = json!(c.node);
    json["direction_deg"] = json!(c.direction_deg);
    json["distance_m"] = json!(c.distance_m);
    json["displacement"] = json!([d.x, d.y, 0.0]);
    json["q"] = json!(c.q);
    json["grasp"] = json!({"position": p.grasp.position().to_array(), "orientation": [q.x, q.y, q.z, q.w], "width": p.grasp.width, "score": p.grasp.score, "grasps_tried": p.grasps_tried});
    json["planning_seconds"] = json!(p.planning_seconds);
    json["path_length_rad"] = json!(p.path_length_rad);
    json["duration_s"] = json!(p.trajectory.last().map_or(0.0, |s| s.point.t));
    json["tracking_error_max_rad"] = json!(p.tracking_error_max_rad);
    json["tracking_error_rms_rad"] = json!(p.tracking_error_rms_rad);
    if let Some(mut scene) = scene {
        let centre = p.grasp.position().as_vec3();
        let moved = match moved_objects(&scene, centre, 0.03) {
            Ok(m) => m,
            Err(message) => {
                json["success"] = json!(false);
                json["failure"] = json!(message);
                super::write_json(&run.join("execution.json"), &json)?;
                return Ok(Execution {
                    json,
                    success: false,
                });
            }
        };
        json["moved_object_ids"] = json!(
            moved
                .iter()
                .map(|&i| scene.objects[i].spec.id)
                .collect::<Vec<_>>()
        );
        apply_displacement(&mut scene, &moved, Vec3::new(d.x as f32, d.y as f32, 0.0));
        // the changed scene as a scene file, so that a next interaction can start from it
        super::write_json(
            &run.join("after_scene.json"),
            &scene.file_with_absolute_paths(),
        )?;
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
                        &scene,
                        b.frames.first().map_or(256, |f| f.camera.intrinsics.w),
                    );
                    SynthSettings {
                        seed: s.seed.wrapping_add(1).wrapping_add(seed),
                        ..s
                    }
                }
                None => SynthSettings {
                    seed,
                    ..SynthSettings::for_scene(&scene)
                },
            };
            render_dataset(&scene, &synth, out, false, &|_, _| {})?;
            json["after_dataset"] = json!(out.display().to_string());
        }
    }
    write_trajectory(&run.join("trajectory.csv"), &p)?;
    super::write_json(&run.join("execution.json"), &json)?;
    Ok(Execution {
        json,
        success: true,
    })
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
