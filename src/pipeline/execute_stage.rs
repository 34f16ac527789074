//! The execution stage: RUN/actions.json + the run's surface points and tree -> a grasp and a
//! pick-and-place trajectory (RUN/execution.json, RUN/trajectory.csv); with a scene file, the
//! simulated world is updated and rendered into an after-dataset. Obstacles are the run's own
//! surface points (what a real robot would know), never ground truth.

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3};

use super::simulated_world::SimulatedWorld;
use super::{Maker, Remedy, StageError};
use crate::action::ActionPlan;
use crate::artifact;
use crate::field::points::SurfacePoints;
use crate::robot::collision::Obstacles;
use crate::robot::execution::{
    ComponentExecution, ExecutionFile, ExecutionSettings, GraspRecord, Move, TriedAction,
};
use crate::robot::pick_place::{PickPlace, PickPlaceError, PickPlaceSettings, pick_and_place};
use crate::tree::Tree;

/// Actions tried, best first, before giving up.
pub const MAX_ACTIONS_TRIED: usize = 10;

/// One candidate action from actions.json.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    node: usize,
    direction_deg: f32,
    distance_m: f32,
    q: f32,
}

impl Candidate {
    fn displacement(&self) -> DVec3 {
        DVec3::from_array(ActionPlan::displacement(
            self.direction_deg,
            self.distance_m,
        ))
    }
}

/// Every feasible action of the plan, best first: one try per target first (the best action
/// of each), then the rest in order.
fn candidates(plan: &ActionPlan) -> Vec<Candidate> {
    let mut out = Vec::new();
    for (&node, table) in plan.leaves.iter().zip(&plan.q_table) {
        for (row, &direction_deg) in table.iter().zip(&plan.directions_deg) {
            for (q, &distance_m) in row.iter().zip(&plan.distances_m) {
                if let Some(q) = *q {
                    out.push(Candidate {
                        node,
                        direction_deg,
                        distance_m,
                        q,
                    });
                }
            }
        }
    }
    out.sort_by(|a, b| b.q.total_cmp(&a.q));
    let mut seen = std::collections::HashSet::new();
    let (firsts, rest): (Vec<Candidate>, Vec<Candidate>) =
        out.into_iter().partition(|c| seen.insert(c.node));
    firsts.into_iter().chain(rest).collect()
}

/// Why the target's points moved by `d` leave the plan's workspace (horizontally), if they do.
/// The sweep already rules such actions out; this guards hand-edited or foreign plans.
fn outside_workspace(plan: &ActionPlan, points: &[DVec3], d: DVec3) -> Option<String> {
    let corner = |c: [f32; 3]| DVec3::new(c[0].into(), c[1].into(), 0.0);
    let (lo, hi) = (corner(plan.workspace_min), corner(plan.workspace_max));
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
    pub file: ExecutionFile,
    pub success: bool,
}

/// The actions to try per connected component, in the order of their chosen actions' Q: the
/// component's choice of actions.json first, then its other targets' best actions, then the
/// rest.
fn component_groups(plan: &ActionPlan, tree: &Tree) -> Vec<(Vec<usize>, Vec<Candidate>)> {
    let all = candidates(plan);
    let mut groups: Vec<(f32, Vec<usize>, Vec<Candidate>)> = plan
        .components
        .iter()
        .filter(|c| c.feasible)
        .map(|c| {
            let mut mine: Vec<Candidate> = all
                .iter()
                .copied()
                .filter(|a| a.node < tree.nodes.len() && c.roots.contains(&tree.root_of(a.node)))
                .collect();
            if let Some(k) = mine.iter().position(|a| {
                c.node == Some(a.node)
                    && c.direction_deg == Some(a.direction_deg)
                    && c.distance_m == Some(a.distance_m)
            }) {
                let first = mine.remove(k);
                mine.insert(0, first);
            }
            (c.q.unwrap_or(f32::NEG_INFINITY), c.roots.clone(), mine)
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
    plan: &ActionPlan,
    points: &SurfacePoints,
    tree: &Tree,
    group: &[Candidate],
    base: &glam::DMat4,
    settings: &PickPlaceSettings,
) -> (Option<(Candidate, PickPlace)>, Vec<TriedAction>) {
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
        let d = c.displacement();
        let riders = plan.carried_with(c.node);
        let (pos, nrm, others, other_roots) = target_points(points, tree, c.node, &riders);
        let record = |failure: String| TriedAction {
            node: c.node,
            direction_deg: c.direction_deg,
            distance_m: c.distance_m,
            q: c.q,
            failure,
        };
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

/// What one planned action moves and how (an entry of execution.json).
fn planned_move(c: &Candidate, p: &PickPlace) -> Move {
    let d = c.displacement();
    let q = p.grasp.orientation();
    Move {
        node: c.node,
        direction_deg: c.direction_deg,
        distance_m: c.distance_m,
        displacement: [d.x, d.y, 0.0],
        q: c.q,
        grasp: Some(GraspRecord {
            position: p.grasp.position().to_array(),
            orientation: [q.x, q.y, q.z, q.w],
            width: p.grasp.width,
            score: p.grasp.score,
            grasps_tried: p.grasps_tried,
        }),
        planning_seconds: p.planning_seconds,
        path_length_rad: p.path_length_rad,
        duration_s: p.trajectory.last().map_or(0.0, |s| s.point.t),
        tracking_error_max_rad: p.tracking_error_max_rad,
        tracking_error_rms_rad: p.tracking_error_rms_rad,
        moved_object_ids: None,
    }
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
    if !settings.motion_in_range() {
        return Err(StageError::Settings(format!(
            "lift_m must lie in (0, 0.5] m and speed in (0, 1], got {} and {}",
            settings.lift_m, settings.speed
        )));
    }
    if out.is_some() && scene.is_none() {
        return Err(StageError::Settings(
            "--out needs --scene: without a simulated world there is nothing to render".into(),
        ));
    }
    if let Some(out) = out.filter(|o| o.exists() && !overwrite) {
        return Err(super::refused(
            out,
            "already exists (or choose a new folder for the after-dataset)",
            Remedy::Overwrite("replace it".into()),
        ));
    }
    let execution_path = run.join(artifact::EXECUTION);
    let previous = previous_execution(&execution_path, overwrite)?;
    // before the points, which a run without them would have extracted and written
    let actions_path = run.join(artifact::ACTIONS);
    if !actions_path.is_file() {
        return Err(super::refused(
            &actions_path,
            "missing",
            Remedy::RunFirst(Maker::Plan),
        ));
    }
    let mut scene = scene.map(SimulatedWorld::load).transpose()?;
    // the plan and, through its record, everything it was made from
    super::check_all_inputs(run, &[artifact::ACTIONS, artifact::POINTS, artifact::TREE])?;
    let (mut points, tree) = super::tree_stage::read_points_and_tree(run)?;
    let plan = super::Run::at(run).actions(&tree)?;
    let base = settings.base.world_from_base();
    let mut file = ExecutionFile {
        success: false,
        robot_base: settings.base.position_m,
        robot_base_yaw_deg: settings.base.yaw_deg,
        settings: ExecutionSettings {
            lift_m: settings.lift_m,
            approach_m: settings.approach_m,
            speed: settings.speed,
            dt_s: settings.dt,
        },
        fallbacks: Vec::new(),
        actions: Vec::new(),
        displacements: Vec::new(),
        failure: None,
        after_scene: None,
        after_dataset: None,
        first: None,
    };
    let mut actions: Vec<ComponentExecution> = Vec::new();
    let mut trajectories: Vec<PickPlace> = Vec::new();
    for (roots, group) in component_groups(&plan, &tree) {
        let (done, tried) = first_feasible(&plan, &points, &tree, &group, &base, settings);
        file.fallbacks.extend(tried.iter().cloned());
        let Some((c, p)) = done else {
            let failure = if tried.is_empty() {
                "no feasible action".to_string()
            } else {
                format!(
                    "none of the {} best actions has a reachable grasp and a collision-free plan",
                    tried.len()
                )
            };
            actions.push(ComponentExecution {
                success: false,
                roots,
                fallbacks: tried,
                failure: Some(failure),
                planned: None,
            });
            continue;
        };
        let mut entry = ComponentExecution {
            success: true,
            roots,
            fallbacks: tried,
            failure: None,
            planned: Some(planned_move(&c, &p)),
        };
        let d = c.displacement();
        if let Some(scene) = scene.as_mut() {
            let centre = p.grasp.position().as_vec3();
            match scene.move_grasped(centre, Vec3::new(d.x as f32, d.y as f32, 0.0)) {
                Ok(ids) => {
                    if let Some(m) = entry.planned.as_mut() {
                        m.moved_object_ids = Some(ids);
                    }
                }
                Err(nothing_held) => {
                    entry.success = false;
                    entry.failure = Some(nothing_held.to_string());
                    actions.push(entry);
                    continue;
                }
            }
        }
        // the next component is planned around where this target is now
        let mut moving = plan.carried_with(c.node);
        moving.push(c.node);
        let moved = subtrees_mask(&tree, &moving, points.positions.len());
        for (x, _) in points.positions.iter_mut().zip(&moved).filter(|(_, m)| **m) {
            *x += d.as_vec3();
        }
        file.displacements.push([d.x, d.y, 0.0]);
        actions.push(entry);
        trajectories.push(p);
    }
    file.first = actions
        .iter()
        .find(|a| a.success)
        .and_then(|a| a.planned.clone());
    file.success = file.first.is_some();
    file.actions = actions;
    if !file.success {
        let why = match file.actions.iter().find_map(|a| a.failure.as_deref()) {
            Some(why) => why.to_string(),
            None => "no feasible action in actions.json".to_string(),
        };
        file.failure = Some(why.clone());
        if previous == Previous::Succeeded {
            let failed = run.join(FAILED_EXECUTION);
            super::write_json(&failed, &file)?;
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
        super::write_json(&execution_path, &file)?;
        return Ok(Execution {
            file,
            success: false,
        });
    }
    if let Some(scene) = &scene {
        file.after_scene = Some(run.join(artifact::AFTER_SCENE).display().to_string());
        if let Some(out) = out {
            let before = super::eval_stage::before_dataset(run, None)?;
            scene.render_after(before.as_ref(), seed, out, overwrite)?;
            file.after_dataset = Some(out.display().to_string());
        }
    }
    // written only now that the execution (and its after-dataset) is complete
    remove_made_from_the_execution(run)?;
    if let Some(scene) = &scene {
        // the changed scene as a scene file, so that a next interaction can start from it
        scene.write(&run.join(artifact::AFTER_SCENE))?;
    }
    // trajectory.csv: the first action's; trajectory_2.csv, ...: the next components'
    for (k, p) in trajectories.iter().enumerate() {
        let name = if k == 0 {
            artifact::TRAJECTORY.to_string()
        } else {
            format!("trajectory_{}.csv", k + 1)
        };
        write_trajectory(&run.join(name), p)?;
    }
    super::write_json(&execution_path, &file)?;
    super::record_inputs(run, artifact::EXECUTION, &[artifact::ACTIONS])?;
    Ok(Execution {
        file,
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
        return Err(super::refused(
            path,
            "the run already holds an execution",
            Remedy::Overwrite(
                "replace it and what was made from it (instances.json, update/, eval.json, \
                 report.md)"
                    .into(),
            ),
        ));
    }
    // an unreadable record is no successful execution to protect
    let succeeded = crate::input::parse_json::<ExecutionFile>(&text).is_ok_and(|e| e.success);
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
pub const MADE_FROM_THE_EXECUTION: [&str; 12] = [
    artifact::EXECUTION,
    FAILED_EXECUTION,
    artifact::AFTER_SCENE,
    artifact::INSTANCES,
    artifact::INSTANCES_PLY,
    artifact::MESHES,
    artifact::UPDATE_DIR,
    ".update.partial",
    artifact::EVAL,
    artifact::REPORT,
    "report",
    artifact::TRAJECTORY,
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
