//! The synthetic world: scenes, groupings, renderer geometry and the mask simulator.

mod common;

use std::collections::HashMap;

use glam::{Mat3, Vec3};
use ingrid::base::camera::{Camera, RigSettings};
use ingrid::world::Scene;
use ingrid::world::masks::{Groupings, MaskNoise, simulate_masks};
use ingrid::world::render::{Renderer, ViewRender};

const SCENES: [&str; 7] = [
    "single_mug",
    "stacked_cups",
    "touching_blocks",
    "mug_behind_box",
    "bowl_with_cube",
    "ycb_clutter",
    "nested_ycb_cups",
];

fn load(name: &str) -> Scene {
    Scene::load(&common::scene_path(name)).unwrap_or_else(|e| panic!("{e}"))
}

fn small_rig(scene: &Scene) -> RigSettings {
    let (lo, hi) = scene.workspace();
    RigSettings {
        size: 64,
        ..RigSettings::around(lo, hi)
    }
}

/// World point seen at pixel i of a view.
fn unproject(camera: &Camera, view: &ViewRender, i: usize) -> Vec3 {
    let (x, y) = (
        (i as u32 % view.width) as f32 + 0.5,
        (i as u32 / view.width) as f32 + 0.5,
    );
    camera
        .world_from_camera
        .transform_point3(camera.camera_dir(x, y) * view.depth[i])
}

#[test]
fn every_builtin_scene_loads_inside_its_workspace() {
    for name in SCENES {
        let scene = load(name);
        let (lo, hi) = scene.workspace();
        assert!(!scene.objects.is_empty(), "{name}");
        for o in &scene.objects {
            assert!(
                o.bbox_min.cmpge(lo - 1e-3).all() && o.bbox_max.cmple(hi + 1e-3).all(),
                "{name}/{}",
                o.spec.name
            );
            assert!(o.mesh.triangles.len() >= 12, "{name}/{}", o.spec.name);
        }
    }
}

#[test]
fn groupings_follow_touch_and_look_alike() {
    let blocks = Groupings::of(&load("touching_blocks"));
    assert_eq!(
        blocks.mid[&1], blocks.mid[&2],
        "look-alike touching blocks share a mid mask"
    );
    assert_ne!(blocks.mid[&1], blocks.mid[&3]);
    let cups = Groupings::of(&load("stacked_cups"));
    assert_eq!(
        cups.coarse[&1], cups.coarse[&2],
        "stacked cups share a coarse mask"
    );
    assert_ne!(
        cups.mid[&1], cups.mid[&2],
        "different-looking cups keep their own mid masks"
    );
    assert_ne!(cups.coarse[&1], cups.coarse[&3], "the can stands apart");
    let occluded = Groupings::of(&load("mug_behind_box"));
    assert_ne!(
        occluded.coarse[&1], occluded.coarse[&2],
        "the mug does not touch the box"
    );
    let bowl = Groupings::of(&load("bowl_with_cube"));
    assert_eq!(bowl.coarse[&1], bowl.coarse[&2]);
    let clutter = Groupings::of(&load("ycb_clutter"));
    assert_eq!(clutter.coarse[&1], clutter.coarse[&2]);
    assert_eq!(clutter.coarse[&5], clutter.coarse[&6]);
    assert_ne!(clutter.coarse[&3], clutter.coarse[&4]);
}

#[test]
fn renderer_depth_and_normals_agree_with_the_table_plane() {
    let scene = load("single_mug");
    let renderer = Renderer::new(&scene);
    let camera = small_rig(&scene).train_cameras()[7];
    let view = renderer.render(&camera);
    let camera_from_world = Mat3::from_mat4(camera.world_from_camera).transpose();
    let table_normal = camera_from_world * Vec3::Z;
    let mut table_pixels = 0;
    for i in 0..view.depth.len() {
        if view.hit[i] && view.object[i] == 0 {
            table_pixels += 1;
            assert!(
                unproject(&camera, &view, i).z.abs() < 1e-4,
                "table pixel {i} off the plane"
            );
            assert!(view.normal[i].distance(table_normal) < 1e-4);
        }
        if view.object[i] != 0 {
            assert!(
                view.normal[i].z > 0.0,
                "normals face the camera (+Z toward it in OpenGL axes)"
            );
        }
    }
    assert!(table_pixels > 500);
    assert!(
        view.object.iter().filter(|&&o| o == 1).count() > 50,
        "the mug is in view"
    );
}

#[test]
fn the_lower_cups_inside_is_never_seen() {
    let scene = load("stacked_cups");
    let renderer = Renderer::new(&scene);
    let mut lower_seen = 0;
    for camera in small_rig(&scene).train_cameras() {
        let view = renderer.render(&camera);
        for i in (0..view.depth.len()).filter(|&i| view.object[i] == 1) {
            lower_seen += 1;
            let p = unproject(&camera, &view, i);
            let inner_bottom = p.truncate().length() < 0.025 && p.z < 0.02;
            assert!(!inner_bottom, "lower cup's inner bottom visible at {p}");
        }
    }
    assert!(
        lower_seen > 100,
        "the lower cup's outside is visible ({lower_seen} px)"
    );
}

#[test]
fn the_mugs_side_facing_the_box_is_never_seen() {
    let scene = load("mug_behind_box");
    let renderer = Renderer::new(&scene);
    let (mut hidden_side, mut mug) = (0, 0);
    for camera in small_rig(&scene).train_cameras() {
        let view = renderer.render(&camera);
        for i in (0..view.depth.len()).filter(|&i| view.object[i] == 2) {
            mug += 1;
            let p = unproject(&camera, &view, i) - Vec3::new(-0.04, 0.0, 0.0);
            let outer = p.truncate().length() > 0.033;
            // Side views graze the silhouette; "seen" means seen at less than ~70 degrees.
            let facing = view.normal[i].z > 0.35;
            if outer && facing && p.y.atan2(p.x).abs() < 25f32.to_radians() && p.z < 0.08 {
                hidden_side += 1;
            }
        }
    }
    assert!(mug > 500, "the rest of the mug is visible ({mug} px)");
    assert!(hidden_side <= 3, "{hidden_side} px of the hidden side seen");
}

/// Majority label of `labels` over the pixels where `keep` holds.
fn majority(labels: &[u16], keep: impl Fn(usize) -> bool) -> Option<u16> {
    let mut votes: HashMap<u16, usize> = HashMap::new();
    for i in (0..labels.len()).filter(|&i| keep(i)) {
        *votes.entry(labels[i]).or_default() += 1;
    }
    votes.into_iter().max_by_key(|&(_, n)| n).map(|(l, _)| l)
}

#[test]
fn each_mask_level_is_wrong_somewhere() {
    let exact = MaskNoise { level: 0.0 };
    // touching_blocks: mid and coarse merge the blocks, fine separates them; fine splits the mug's handle.
    let scene = load("touching_blocks");
    let renderer = Renderer::new(&scene);
    let groups = Groupings::of(&scene);
    let camera = small_rig(&scene).train_cameras()[3];
    let view = renderer.render(&camera);
    let [coarse, mid, fine] = simulate_masks(&view, &renderer, &groups, exact, 1, 0);
    let of = |labels: &[u16], id: u16| majority(labels, |i| view.object[i] == id).unwrap();
    assert_eq!(of(&mid, 1), of(&mid, 2));
    assert_eq!(of(&coarse, 1), of(&coarse, 2));
    assert_ne!(of(&fine, 1), of(&fine, 2));
    let mut handle_split = false;
    for camera in small_rig(&scene).train_cameras().iter().step_by(5) {
        let view = renderer.render(camera);
        let [_, mid, fine] = simulate_masks(&view, &renderer, &groups, exact, 1, 0);
        let body = |i: usize| view.object[i] == 3 && renderer.part_owner(view.part[i]) == Some(3);
        let parts: std::collections::HashSet<u16> = (0..fine.len())
            .filter(|&i| body(i))
            .map(|i| view.part[i])
            .collect();
        if parts.len() == 2 {
            let fine_labels: std::collections::HashSet<u16> = (0..fine.len())
                .filter(|&i| body(i))
                .map(|i| fine[i])
                .collect();
            let mid_labels: std::collections::HashSet<u16> = (0..mid.len())
                .filter(|&i| body(i))
                .map(|i| mid[i])
                .collect();
            handle_split |= fine_labels.len() >= 2 && mid_labels.len() == 1;
        }
    }
    assert!(
        handle_split,
        "fine masks over-segment the mug (handle) while mid keeps it whole"
    );
}

#[test]
fn mask_noise_is_seeded_view_dependent_and_renumbered() {
    let scene = load("ycb_clutter");
    let renderer = Renderer::new(&scene);
    let groups = Groupings::of(&scene);
    let camera = small_rig(&scene).train_cameras()[0];
    let view = renderer.render(&camera);
    let noisy = MaskNoise { level: 1.0 };
    let a = simulate_masks(&view, &renderer, &groups, noisy, 5, 0);
    let b = simulate_masks(&view, &renderer, &groups, noisy, 5, 0);
    let c = simulate_masks(&view, &renderer, &groups, noisy, 5, 1);
    let exact = simulate_masks(&view, &renderer, &groups, MaskNoise { level: 0.0 }, 5, 0);
    assert_eq!(a, b, "same seed and view, same masks");
    assert_ne!(a, c, "another view index draws other noise");
    for level in 0..3 {
        let foreground = |m: &[u16]| m.iter().map(|&l| l > 0).collect::<Vec<_>>();
        let differ = foreground(&a[level])
            .iter()
            .zip(foreground(&exact[level]))
            .filter(|(x, y)| *x != y)
            .count();
        assert!(differ > 0, "level {level}: noise moves some boundary");
        assert!(
            differ < view.depth.len() / 10,
            "level {level}: noise stays near boundaries ({differ} px)"
        );
        let max = *a[level].iter().max().unwrap() as usize;
        let mut labels: Vec<u16> = a[level].iter().copied().filter(|&l| l > 0).collect();
        labels.sort();
        labels.dedup();
        assert_eq!(labels.len(), max, "labels are 1..=K without gaps");
    }
    // Labels are not consistent across views: the object-to-label map changes with the seed.
    let d = simulate_masks(&view, &renderer, &groups, MaskNoise { level: 0.0 }, 6, 0);
    assert_ne!(exact[1], d[1]);
}
