use std::path::Path;

use glam::Vec3;

use super::plan::plan_actions;
use super::*;

use crate::world::oracle::{OracleSweep as Oracle, oracle_sweep};

fn oracle(name: &str, cell_voxels: u32) -> Oracle {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/{name}.json"));
    oracle_sweep(&path, cell_voxels).unwrap()
}

/// The ground-truth object most of a node's points belong to.
fn object_of(o: &Oracle, node: usize) -> String {
    let mut counts = std::collections::HashMap::new();
    for &p in &o.tree.nodes[node].points {
        *counts.entry(o.ids[p as usize]).or_insert(0) += 1;
    }
    let id = counts.into_iter().max_by_key(|c| c.1).unwrap().0;
    o.scene
        .objects
        .iter()
        .find(|x| x.spec.id == id)
        .unwrap()
        .spec
        .name
        .clone()
}

fn settings() -> ActionSettings {
    ActionSettings {
        view_size: 32,
        ..Default::default()
    }
}

#[test]
fn stacked_cups_move_the_top_cup() {
    let o = oracle("stacked_cups", 2);
    let plan = plan_actions(None, &o.sweep, &o.tree, o.scene.workspace(), &settings()).unwrap();
    let cups = plan
        .components
        .iter()
        .find(|c| c.node.is_some_and(|n| object_of(&o, n).contains("cup")))
        .unwrap_or_else(|| panic!("no cup component: {:?}", plan.components));
    let node = cups.node.unwrap();
    assert_eq!(
        object_of(&o, node),
        "upper_cup",
        "{cups:?}\n{}",
        o.tree.to_text()
    );
    assert!(cups.gain.unwrap() > 0.0, "{cups:?}");
}

#[test]
fn mug_behind_box_uncovers_the_hidden_side() {
    let o = oracle("mug_behind_box", 2);
    let s = settings();
    let plan = plan_actions(None, &o.sweep, &o.tree, o.scene.workspace(), &s).unwrap();
    // the mug and the box stand 1.5 cm apart: two components; the mug's hides its side
    let best = plan
        .components
        .iter()
        .find(|c| c.node.is_some_and(|n| object_of(&o, n) == "mug"))
        .unwrap_or_else(|| {
            panic!(
                "no component moves the mug: {:?}\n{}",
                plan.components,
                o.tree.to_text()
            )
        });
    let moved = object_of(&o, best.node.unwrap());
    assert!(best.gain.unwrap() > 0.0, "{best:?}");
    // Score the chosen action again counting only the mug's unseen surface (every other
    // cell counts as seen): the mug's hidden side, facing the box, must come into view.
    let mug = o
        .scene
        .objects
        .iter()
        .find(|x| x.spec.name == "mug")
        .unwrap();
    let (lo, hi) = (mug.bbox_min - 0.01, mug.bbox_max + 0.01);
    let mut mug_only = o.sweep.clone();
    let g = mug_only.grid;
    let [nx, ny, _] = g.dims;
    for (i, c) in mug_only.cells.iter_mut().enumerate() {
        let i = i as u32;
        let p = g.min()
            + Vec3::new(
                (i % nx) as f32,
                ((i / nx) % ny) as f32,
                (i / (nx * ny)) as f32,
            ) * g.voxel_size;
        if !(p.cmpge(lo).all() && p.cmple(hi).all()) {
            (c.u_a, c.u_b, c.u_rest) = (1.0, 1.0, 1.0);
        }
    }
    let again = plan_actions(None, &mug_only, &o.tree, o.scene.workspace(), &s).unwrap();
    let k = plan
        .leaves
        .iter()
        .position(|&n| Some(n) == best.node)
        .unwrap();
    let i = plan
        .directions_deg
        .iter()
        .position(|&a| Some(a) == best.direction_deg)
        .unwrap();
    let j = plan
        .distances_m
        .iter()
        .position(|&d| Some(d) == best.distance_m)
        .unwrap();
    let revealed = again.q_table[k][i][j].unwrap() - again.baseline_q;
    assert!(
        revealed > 0.0,
        "moving the {moved} by {:?} reveals {revealed} of the mug",
        best.displacement
    );
}

#[test]
fn colliding_and_escaping_actions_score_minus_infinity() {
    let o = oracle("touching_blocks", 2);
    let s = settings();
    let plan = plan_actions(None, &o.sweep, &o.tree, o.scene.workspace(), &s).unwrap();
    let leaf = |name: &str| {
        plan.leaves
            .iter()
            .position(|&n| object_of(&o, n) == name)
            .unwrap_or_else(|| panic!("no leaf for {name}: {:?}", plan.leaves))
    };
    let (left, right) = (leaf("block_left"), leaf("block_right"));
    // direction 0 is +x: the left block runs into the right one at 1 cm
    assert_eq!(plan.q_table[left][0][0], None);
    assert_eq!(
        plan.infeasible[left][0][0].as_deref(),
        Some("collides with another object")
    );
    // direction 6 is -x: the right block runs into the left one
    assert_eq!(plan.q_table[right][6][0], None);
    // 40 cm towards -y from y = 0 leaves the 60 cm deep workspace (|y| <= 0.3)
    assert_eq!(
        plan.infeasible[left][9][19].as_deref(),
        Some("leaves the workspace")
    );
    // and moving away is feasible
    assert!(plan.q_table[left][6][5].is_some());
    assert!(plan.feasible_actions < plan.actions);
}

#[test]
fn the_sum_over_rectangles_equals_full_renders() {
    use super::sweep::{GpuView, SweepRender, WorkItem, base_items, sweep_cpu};
    let o = oracle("mug_behind_box", 2);
    let s = settings();
    let cameras = super::plan::scoring_cameras(o.scene.workspace(), &s);
    let views: Vec<GpuView> = cameras.iter().map(GpuView::new).collect();
    let r = SweepRender {
        step: o.sweep.grid.voxel_size,
        t_stop: s.t_stop,
        view_w: 32,
        view_h: 32,
    };
    let plan = plan_actions(None, &o.sweep, &o.tree, o.scene.workspace(), &s).unwrap();
    // Q of one feasible action by rendering every pixel of every view with the leaf moved
    let k = 0usize;
    let (i, j) = (0..s.directions)
        .flat_map(|i| (0..s.distances).map(move |j| (i, j)))
        .filter(|&(i, j)| plan.q_table[k][i as usize][j as usize].is_some())
        .nth(7)
        .expect("a feasible action");
    let q = plan.q_table[k][i as usize][j as usize].unwrap();
    let d = s.displacement(i, j);
    let mut full = base_items(views.len(), 32, 32);
    for item in &mut full {
        *item = WorkItem {
            leaf: k as u32,
            dx: d.x,
            dy: d.y,
            ..*item
        };
    }
    let total: f32 = sweep_cpu(&o.sweep, &views, &full, None, &r).iter().sum();
    assert!(
        (total - q).abs() <= 1e-3 * q.abs().max(1.0),
        "full render {total} vs sweep {q}"
    );
}
