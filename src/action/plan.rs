//! The sweep over all actions and the choice per connected component -> `RUN/actions.json`.

use std::time::Instant;

use glam::Vec3;
use std::borrow::Cow;

use serde::{Deserialize, Serialize};

use super::ActionSettings;
use super::collision::CollisionMaps;
use super::scene::SweepScene;
use super::sweep::{
    GpuView, SweepKernel, SweepRender, WorkItem, base_items, screen_rect, sweep_cpu,
};
use crate::base::Camera;
use crate::base::camera::RigSettings;
use crate::field::FieldError;
use crate::gpu::GpuContext;
use crate::tree::Tree;

/// The chosen action of one connected component of the tree.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ComponentAction {
    /// The roots of the component.
    pub roots: Vec<usize>,
    pub feasible: bool,
    /// The leaf to move (tree node id); null when no action is feasible.
    pub node: Option<usize>,
    pub direction_deg: Option<f32>,
    pub distance_m: Option<f32>,
    /// [dx, dy, 0], metres.
    pub displacement: Option<[f32; 3]>,
    pub q: Option<f32>,
    /// q minus the value of the unmoved scene.
    pub gain: Option<f32>,
    /// The other targets that move with it (tree node ids: what rests on it, and its parts).
    #[serde(default)]
    pub carries: Vec<usize>,
    /// Why nothing was chosen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// `RUN/actions.json` (read back by `action::read_action_plan`, which checks it).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ActionPlan {
    /// One per connected component of the tree.
    pub components: Vec<ComponentAction>,
    /// Tree node ids of the leaves, in `q_table` order.
    pub leaves: Vec<usize>,
    /// Per leaf, the other leaves that move with it (node ids: what rests on it, its parts),
    /// as the sweep moved them; `execute` carries them too.
    #[serde(default)]
    pub carried: Vec<Vec<usize>>,
    pub directions_deg: Vec<f32>,
    pub distances_m: Vec<f32>,
    /// Q per leaf x direction x distance; null = -infinity (collision or outside the workspace).
    pub q_table: Vec<Vec<Vec<Option<f32>>>>,
    /// Why each infeasible action is, in the same layout (null where feasible).
    pub infeasible: Vec<Vec<Vec<Option<Cow<'static, str>>>>>,
    /// Q of the unmoved scene (the same sum with no leaf displaced).
    pub baseline_q: f32,
    pub actions: usize,
    pub feasible_actions: usize,
    /// Pixels rendered by the sweep (the screen rectangles of all feasible actions).
    pub work_pixels: usize,
    pub seconds: f64,
    /// Of which rendering (base images + actions), GPU or CPU twin.
    pub render_seconds: f64,
    pub device: String,
    pub settings: ActionSettings,
    pub formula: Cow<'static, str>,
    /// The workspace box (world, metres) that moved targets must stay in.
    pub workspace_min: [f32; 3],
    pub workspace_max: [f32; 3],
}

pub const FORMULA: &str = "Q(a) = sum over scoring views and pixels of sum over samples i along \
    the pixel ray (coarse-cell steps) of T_i * alpha_i * (1 - U~_i), with the leaf's density and \
    visibility moved by the displacement, its former cells emptied, U~ the density-weighted \
    visibility of a cell (non-object density counts as seen); -infinity (null) if the moved leaf \
    leaves the workspace or collides";

/// The scoring cameras: `views` on the `elevation_deg` circle around the workspace centre.
pub fn scoring_cameras(workspace: (Vec3, Vec3), s: &ActionSettings) -> Vec<Camera> {
    let rig = RigSettings {
        size: s.view_size,
        train_views: s.views,
        train_elevation_deg: s.elevation_deg,
        ..RigSettings::around(workspace.0, workspace.1)
    };
    rig.train_cameras()
}

/// Scores every action of every leaf (on the GPU when `ctx` is given, else with the CPU twin)
/// and picks the best per component.
pub fn plan_actions(
    ctx: Option<&GpuContext>,
    scene: &SweepScene,
    tree: &Tree,
    workspace: (Vec3, Vec3),
    s: &ActionSettings,
) -> Result<ActionPlan, FieldError> {
    let start = Instant::now();
    let cameras = scoring_cameras(workspace, s);
    let views: Vec<GpuView> = cameras.iter().map(GpuView::new).collect();
    let render = SweepRender {
        step: scene.grid.voxel_size,
        t_stop: s.t_stop,
        view_w: s.view_size,
        view_h: s.view_size,
    };
    let collisions = CollisionMaps::new(scene, s);
    let occupied = scene.occupied();
    let per_leaf = s.actions_per_leaf();
    let n_actions = scene.leaves.len() * per_leaf;
    let mut infeasible = vec![None; n_actions];
    let mut items = Vec::new();
    let mut item_action = Vec::new();
    for (k, leaf) in scene.leaves.iter().enumerate() {
        for i in 0..s.directions {
            for j in 0..s.distances {
                let a = k * per_leaf + (i * s.distances + j) as usize;
                let d = s.displacement(i, j);
                if leaf.voxels.is_empty() {
                    infeasible[a] = Some("the leaf has no voxels");
                    continue;
                }
                if let Err(why) = collisions.check(scene, k, d, s) {
                    infeasible[a] = Some(why.reason());
                    continue;
                }
                let bbox = scene.group_bbox(k);
                let moved = (bbox.0 + d, bbox.1 + d);
                // all density, moved or not, lies in this box: rays are marched inside it
                let (lo, hi) = (occupied.0.min(moved.0), occupied.1.max(moved.1));
                for (v, camera) in cameras.iter().enumerate() {
                    let item = |(x0, y0, w, h)| WorkItem {
                        view: v as u32,
                        leaf: k as u32,
                        x0,
                        y0,
                        w,
                        h,
                        lo: lo.to_array(),
                        hi: hi.to_array(),
                        dx: d.x,
                        dy: d.y,
                        ..Default::default()
                    };
                    // the rectangle of the boxes before the move, then after it without the
                    // pixels of the first (cheaper than one rectangle around both)
                    let before = screen_rect(camera, &[bbox]);
                    if let Some(r) = before {
                        items.push(item(r));
                        item_action.push(a);
                    }
                    if let Some(r) = screen_rect(camera, &[moved]) {
                        let (skip_x0, skip_y0, skip_w, skip_h) = before.unwrap_or((0, 0, 0, 0));
                        items.push(WorkItem {
                            skip_x0,
                            skip_y0,
                            skip_w,
                            skip_h,
                            ..item(r)
                        });
                        item_action.push(a);
                    }
                }
            }
        }
    }
    let render_start = Instant::now();
    let mut base_work = base_items(views.len(), s.view_size, s.view_size);
    for item in &mut base_work {
        (item.lo, item.hi) = (occupied.0.to_array(), occupied.1.to_array());
    }
    let (base, deltas, device) = match ctx {
        Some(ctx) => {
            let kernel = SweepKernel::new(ctx)?;
            let base = kernel.run(ctx, scene, &views, &base_work, None, &render)?;
            let deltas = kernel.run(ctx, scene, &views, &items, Some(&base), &render)?;
            (base, deltas, ctx.summary.name.clone())
        }
        None => {
            let base = sweep_cpu(scene, &views, &base_work, None, &render);
            let deltas = sweep_cpu(scene, &views, &items, Some(&base), &render);
            (base, deltas, "CPU twin".to_string())
        }
    };
    let render_seconds = render_start.elapsed().as_secs_f64();
    let baseline: f32 = base.iter().sum();
    let mut q: Vec<Option<f32>> = infeasible
        .iter()
        .map(|r| r.is_none().then_some(baseline))
        .collect();
    let mut offset = 0;
    for (item, &a) in items.iter().zip(&item_action) {
        let n = (item.w * item.h) as usize;
        let sum: f32 = deltas[offset..offset + n].iter().sum();
        if let Some(v) = q[a].as_mut() {
            *v += sum;
        }
        offset += n;
    }
    let layout = |k: usize| -> Vec<Vec<usize>> {
        (0..s.directions)
            .map(|i| {
                (0..s.distances)
                    .map(|j| k * per_leaf + (i * s.distances + j) as usize)
                    .collect()
            })
            .collect()
    };
    let q_table = (0..scene.leaves.len())
        .map(|k| {
            layout(k)
                .into_iter()
                .map(|row| row.into_iter().map(|a| q[a]).collect())
                .collect()
        })
        .collect();
    let infeasible_table = (0..scene.leaves.len())
        .map(|k| {
            layout(k)
                .into_iter()
                .map(|row| {
                    row.into_iter()
                        .map(|a| infeasible[a].map(Cow::Borrowed))
                        .collect()
                })
                .collect()
        })
        .collect();
    let components = choose(scene, tree, s, &q, &infeasible, baseline);
    Ok(ActionPlan {
        components,
        leaves: scene.leaves.iter().map(|l| l.node).collect(),
        carried: (0..scene.leaves.len())
            .map(|k| scene.carried_nodes(k))
            .collect(),
        directions_deg: (0..s.directions).map(|i| s.direction_deg(i)).collect(),
        distances_m: (0..s.distances).map(|j| s.distance_m(j)).collect(),
        q_table,
        infeasible: infeasible_table,
        baseline_q: baseline,
        actions: n_actions,
        feasible_actions: infeasible.iter().filter(|r| r.is_none()).count(),
        work_pixels: deltas.len(),
        seconds: start.elapsed().as_secs_f64(),
        render_seconds,
        device,
        settings: *s,
        formula: Cow::Borrowed(FORMULA),
        workspace_min: workspace.0.to_array(),
        workspace_max: workspace.1.to_array(),
    })
}

/// The best feasible action among the leaves under each component's roots.
fn choose(
    scene: &SweepScene,
    tree: &Tree,
    s: &ActionSettings,
    q: &[Option<f32>],
    infeasible: &[Option<&'static str>],
    baseline: f32,
) -> Vec<ComponentAction> {
    let per_leaf = s.actions_per_leaf();
    tree.components
        .iter()
        .map(|roots| {
            let under = |node: usize| roots.contains(&tree.root_of(node));
            let leaves: Vec<usize> = (0..scene.leaves.len()).filter(|&k| under(scene.leaves[k].node)).collect();
            let best = leaves
                .iter()
                .flat_map(|&k| (0..per_leaf).map(move |r| k * per_leaf + r))
                .filter_map(|a| q[a].map(|v| (a, v)))
                .max_by(|x, y| x.1.total_cmp(&y.1));
            match best {
                Some((a, v)) => {
                    let (k, r) = (a / per_leaf, (a % per_leaf) as u32);
                    let (i, j) = (r / s.distances, r % s.distances);
                    let d = s.displacement(i, j);
                    ComponentAction {
                        roots: roots.clone(),
                        feasible: true,
                        node: Some(scene.leaves[k].node),
                        direction_deg: Some(s.direction_deg(i)),
                        distance_m: Some(s.distance_m(j)),
                        displacement: Some([d.x, d.y, 0.0]),
                        q: Some(v),
                        gain: Some(v - baseline),
                        carries: scene.carried_nodes(k),
                        reason: None,
                    }
                }
                None => {
                    let reason = if leaves.is_empty() {
                        "no feasible action: the component has no leaf".to_string()
                    } else {
                        let why: Vec<&str> = leaves
                            .iter()
                            .flat_map(|&k| (0..per_leaf).filter_map(move |r| infeasible[k * per_leaf + r]))
                            .collect();
                        let collide = why.iter().filter(|w| w.contains("collides")).count();
                        format!(
                            "no feasible action: of {} actions, {collide} collide and {} leave the workspace or have no voxels",
                            why.len(),
                            why.len() - collide
                        )
                    };
                    ComponentAction {
                        roots: roots.clone(),
                        feasible: false,
                        node: None,
                        direction_deg: None,
                        distance_m: None,
                        displacement: None,
                        q: None,
                        gain: None,
                        carries: Vec::new(),
                        reason: Some(reason),
                    }
                }
            }
        })
        .collect()
}
