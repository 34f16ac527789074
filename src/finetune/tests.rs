use std::path::Path;

use glam::{Mat3, Mat4, Vec3};

use super::paste::*;
use super::*;
use crate::cluster::{ClusterSettings, cluster_points};
use crate::identify::Instance;
use crate::tree::TreeSettings;
use crate::tree::build::build_tree;
use crate::visibility::NOT_OBJECT;
use crate::world::Scene;
use crate::world::oracle::{oracle_field, oracle_points};

fn instance(node: usize, new_from_old: Mat4) -> Instance {
    Instance {
        node,
        new_from_old,
        error_px: 0.0,
        forward_px: 0.0,
        backward_px: 0.0,
    }
}

#[test]
fn a_moved_block_is_cut_out_and_pasted_where_it_went() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/touching_blocks.json");
    let scene = Scene::load(&path).unwrap();
    let voxel = 0.01;
    let field = oracle_field(&scene, voxel);
    let (points, ids) = oracle_points(&scene, voxel, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default()).unwrap();
    let tree = build_tree(&points, &levels, &TreeSettings::default());
    let by_name = |name: &str| scene.objects.iter().find(|o| o.spec.name == name).unwrap();
    let (left, right) = (by_name("block_left"), by_name("block_right"));
    // the leaf holding most of the left block's points moves; every other leaf stays
    let share = |n: usize, id: u16| {
        let m = &tree.nodes[n].points;
        m.iter().filter(|&&p| ids[p as usize] == id).count() as f32 / m.len() as f32
    };
    let leaves: Vec<usize> = tree.leaves().map(|n| n.id).collect();
    let moved_leaf = *leaves
        .iter()
        .max_by(|&&a, &&b| share(a, left.spec.id).total_cmp(&share(b, left.spec.id)))
        .unwrap();
    let d = Vec3::new(0.0, -0.15, 0.0);
    let instances: Vec<Instance> = leaves
        .iter()
        .map(|&n| {
            instance(
                n,
                if n == moved_leaf {
                    Mat4::from_translation(d)
                } else {
                    Mat4::IDENTITY
                },
            )
        })
        .collect();
    let solid = field.solid(0.0, 0.5);
    let owner = instance_voxels(&field.grid, &solid, &points, &tree, &instances);
    let mut vis = crate::visibility::VisibilityField {
        grid: field.grid,
        values: solid
            .iter()
            .map(|&s| if s { 0.7 } else { NOT_OBJECT })
            .collect(),
    };
    vis.values[field
        .grid
        .nearest_index(0.5 * (left.bbox_min + left.bbox_max))] = 0.2;
    let pasted = cut_and_paste(&field, None, &vis, &owner, &instances);
    assert!(pasted.vacated > 0 && pasted.pasted > 0);
    let g = field.grid;
    let density_at = |f: &crate::field::GeometryField, p: Vec3| f.values[g.nearest_index(p)];
    // the left block's surface moved by d with its visibility; its old place is empty
    let mut checked = 0;
    for p in crate::world::scene::surface_samples(&left.mesh, 0.01) {
        let (v_old, v_new) = (g.nearest_index(p), g.nearest_index(p + d));
        if owner[v_old] == instances.iter().position(|i| i.node == moved_leaf).unwrap() as u32 {
            assert_eq!(density_at(&pasted.geometry, p + d), field.values[v_old]);
            assert_eq!(pasted.visibility.values[v_new], vis.values[v_old]);
            checked += 1;
        }
    }
    assert!(
        checked > 50,
        "{checked} surface samples of the left block checked"
    );
    // where it was and nothing was pasted is empty now
    let moved_index = instances.iter().position(|i| i.node == moved_leaf).unwrap() as u32;
    let vacated = (0..g.voxel_count())
        .filter(|&v| owner[v] == moved_index && pasted.owner[v] == NO_INSTANCE)
        .inspect(|&v| {
            assert_eq!(pasted.geometry.values[v], EMPTY_DENSITY);
            assert_eq!(pasted.visibility.values[v], NOT_OBJECT);
        })
        .count();
    assert!(vacated > 20, "{vacated} vacated voxels");
    // the right block did not move at all
    for p in crate::world::scene::surface_samples(&right.mesh, 0.01) {
        let v = g.nearest_index(p);
        if owner[v] != NO_INSTANCE && instances[owner[v] as usize].node != moved_leaf {
            assert_eq!(pasted.geometry.values[v], field.values[v]);
        }
    }
}

#[test]
fn pasted_normals_turn_with_the_instance() {
    let grid = crate::field::grid::GridParams::covering(Vec3::ZERO, Vec3::splat(0.1), 0.01);
    let mut field = crate::field::GeometryField::new(grid, -10.0);
    let v = grid.voxel_count();
    // one solid voxel whose normal points along +x (raw channels: logit((n + 1) / 2))
    let c = grid.nearest_index(Vec3::splat(0.04));
    field.values[c] = 10.0;
    let logit = |x: f32| (x / (1.0 - x)).ln();
    let n = [logit(0.999), 0.0, 0.0];
    field.values[v + 3 * c..v + 3 * c + 3].copy_from_slice(&n);
    let owner: Vec<u32> = (0..v)
        .map(|i| if i == c { 0 } else { NO_INSTANCE })
        .collect();
    let vis = crate::visibility::VisibilityField {
        grid,
        values: vec![NOT_OBJECT; v],
    };
    // a quarter turn about z through the voxel's centre
    let centre = grid.min() + Vec3::splat(0.04);
    let turn = Mat4::from_translation(centre)
        * Mat4::from_mat3(Mat3::from_rotation_z(std::f32::consts::FRAC_PI_2))
        * Mat4::from_translation(-centre);
    let pasted = cut_and_paste(&field, None, &vis, &owner, &[instance(0, turn)]);
    let sig = |x: f32| 2.0 / (1.0 + (-x).exp()) - 1.0;
    let got: Vec<f32> = pasted.geometry.values[v + 3 * c..v + 3 * c + 3]
        .iter()
        .map(|&k| sig(k))
        .collect();
    assert!(got[0].abs() < 0.01 && got[1] > 0.99, "{got:?}");
    assert_eq!(pasted.geometry.values[c], 10.0);
}

/// A pasted field of empty space over `grid` with the given owners and visibility.
fn pasted_over(grid: crate::field::grid::GridParams, owner: Vec<u32>, values: Vec<f32>) -> Pasted {
    Pasted {
        geometry: crate::field::GeometryField::new(grid, 0.0),
        features: None,
        visibility: crate::visibility::VisibilityField { grid, values },
        owner,
        vacated: 0,
        pasted: 0,
    }
}

#[test]
fn trainable_voxels_skip_well_seen_and_other_instances() {
    let grid = crate::field::grid::GridParams::covering(Vec3::ZERO, Vec3::splat(0.1), 0.01);
    let v = grid.voxel_count();
    let a = grid.nearest_index(Vec3::splat(0.025));
    let b = grid.nearest_index(Vec3::new(0.035, 0.025, 0.025));
    let far = grid.nearest_index(Vec3::splat(0.095));
    let mut owner = vec![NO_INSTANCE; v];
    owner[a] = 0;
    owner[b] = 1;
    let mut values = vec![NOT_OBJECT; v];
    values[a] = 0.9;
    values[b] = 0.1;
    let pasted = pasted_over(grid, owner, values);
    let s = FinetuneSettings::default();
    let t = trainable_voxels(&pasted, &[true, false], &s);
    assert_eq!(t[a], 0, "a well-seen voxel of a finetuned instance stays");
    assert_eq!(t[b], 0, "another instance's voxel stays");
    let empty_near = grid.nearest_index(Vec3::new(0.025, 0.035, 0.025));
    assert_eq!(
        t[empty_near], 1,
        "empty space around the instance may fill in"
    );
    assert_eq!(t[far], 0, "space far from it stays");
}

#[test]
fn unknown_space_reopens_only_trainable_voxels_it_is_asked_to() {
    let grid = crate::field::grid::GridParams::covering(Vec3::ZERO, Vec3::splat(0.05), 0.01);
    let v = grid.voxel_count();
    let mut field = crate::field::GeometryField::new(grid, 0.0);
    // densities on both sides of the floor, normals that must not move
    for (i, x) in field.values.iter_mut().enumerate() {
        *x = ((i * 37 % 23) as f32 - 11.0) * 0.75;
    }
    let trainable: Vec<u32> = (0..v).map(|i| (i % 3 != 0) as u32).collect();
    let reopen: Vec<bool> = (0..v).map(|i| i % 5 != 0).collect();
    let floor = INITIAL_DENSITY;
    let start = reopen_unknown_space(&field, &trainable, &reopen, floor);
    let mut raised = 0;
    for i in 0..field.values.len() {
        let (before, after) = (field.values[i], start.values[i]);
        let reopens = i < v && trainable[i] != 0 && reopen[i] && before < floor;
        if reopens {
            assert_eq!(after, floor, "voxel {i}");
            raised += 1;
        } else {
            assert_eq!(before.to_bits(), after.to_bits(), "entry {i} must not move");
        }
    }
    assert!(raised > v / 10, "{raised} of {v} voxels reopened");
    // a floor at or below every density keeps the pasted field
    let lowest = field.values[..v]
        .iter()
        .fold(f32::INFINITY, |a, &b| a.min(b));
    let kept = reopen_unknown_space(&field, &trainable, &reopen, lowest);
    assert!(
        field
            .values
            .iter()
            .zip(&kept.values)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
}

#[test]
fn stale_space_is_what_the_cut_emptied_and_where_a_moved_instance_stands() {
    let grid = crate::field::grid::GridParams::covering(Vec3::ZERO, Vec3::splat(0.2), 0.01);
    let v = grid.voxel_count();
    let at = |x: f32, y: f32, z: f32| grid.nearest_index(Vec3::new(x, y, z));
    // instance 0 moved from x = 0.03 to x = 0.13; instance 1 stayed at y = 0.15
    let (old_place, new_place, still) = (
        at(0.03, 0.03, 0.03),
        at(0.13, 0.03, 0.03),
        at(0.03, 0.15, 0.03),
    );
    let mut owner_before = vec![NO_INSTANCE; v];
    owner_before[old_place] = 0;
    owner_before[still] = 1;
    let mut owner = vec![NO_INSTANCE; v];
    owner[new_place] = 0;
    owner[still] = 1;
    let pasted = pasted_over(grid, owner, vec![NOT_OBJECT; v]);
    let moved = Mat4::from_translation(Vec3::new(0.1, 0.0, 0.0));
    let instances = [instance(0, moved), instance(1, Mat4::IDENTITY)];
    let s = FinetuneSettings::default();
    let stale = stale_space(&pasted, &owner_before, &instances, &[true, true], &s);
    assert!(stale[old_place], "what the cut emptied");
    assert!(stale[new_place], "the moved instance's voxel");
    assert!(
        stale[at(0.13, 0.03, 0.045)],
        "empty space around where it now stands"
    );
    assert!(!stale[still], "the instance that stayed");
    assert!(
        !stale[at(0.03, 0.15, 0.045)],
        "empty space around the instance that stayed"
    );
    assert!(!stale[at(0.13, 0.15, 0.15)], "space far from both");
    // an instance that is not finetuned leaves its new surroundings as they were
    let stale = stale_space(&pasted, &owner_before, &instances, &[false, true], &s);
    assert!(stale[old_place] && !stale[at(0.13, 0.03, 0.045)]);
}
