//! Tests of `mask_split`: labels on hand-placed points, splits of rendered noisy masks, the
//! cached grouping against the scan of every pair.

use std::path::Path;

use glam::{Mat4, Vec3};

use super::*;
use crate::base::camera::{Intrinsics, RigSettings};
use crate::world::Scene;
use crate::world::masks::{Groupings, MaskNoise, simulate_masks};
use crate::world::oracle::oracle_points;
use crate::world::render::Renderer;

/// A scene's oracle points, their object ids and their labels in `views` noisy mid masks.
pub(in crate::identify) fn labelled(
    name: &str,
    views: usize,
) -> (SurfacePoints, Vec<u16>, PointLabels) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/{name}.json"));
    let scene = Scene::load(&path).unwrap();
    let (points, ids) = oracle_points(&scene, 0.005, 4, 0.05, 1);
    let rig = RigSettings {
        size: 96,
        ..RigSettings::around(Vec3::new(-0.25, -0.3, 0.0), Vec3::new(0.25, 0.3, 0.3))
    };
    let all = rig.train_cameras();
    let (renderer, groups) = (Renderer::new(&scene), Groupings::of(&scene));
    let per_view = (0..views)
        .map(|k| {
            let camera = all[k * all.len() / views];
            let view = renderer.render(&camera);
            let masks = simulate_masks(
                &view,
                &renderer,
                &groups,
                MaskNoise { level: 0.5 },
                7,
                k as u64,
            );
            labels_in_view(&camera, &masks[MASK_LEVEL], &points)
        })
        .collect();
    let n = points.positions.len();
    (points, ids, PointLabels::new(per_view, n))
}

/// The indices of the points whose object id (`ids`) is that of `scene`'s object `name`.
pub(in crate::identify) fn object_points(scene: &str, ids: &[u16], name: &str) -> Vec<u32> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/{scene}.json"));
    let scene = Scene::load(&path).unwrap();
    let id = scene
        .objects
        .iter()
        .find(|o| o.spec.name == name)
        .unwrap()
        .spec
        .id;
    (0..ids.len() as u32)
        .filter(|&p| ids[p as usize] == id)
        .collect()
}

/// An identification of `instances` from two views, with `added_nodes`, nothing else.
pub(in crate::identify) fn identification(
    instances: Vec<super::super::Instance>,
    added_nodes: Vec<crate::tree::Node>,
) -> Identification {
    Identification {
        instances,
        history: vec![],
        converged: true,
        chamfer_px: 1.0,
        views: vec![0, 1],
        settings: Default::default(),
        seconds: 0.0,
        added_nodes,
        executed: vec![],
        mask_splits: None,
        mask_joins: None,
    }
}

/// The share of `part` that is `object`'s.
fn share(part: &[u32], ids: &[u16], object: u16) -> f32 {
    part.iter().filter(|&&p| ids[p as usize] == object).count() as f32 / part.len() as f32
}

/// `agreeing_groups` by scanning every pair at every merge (the definition).
fn agreeing_groups_by_scan(labels: &PointLabels, samples: &[u32]) -> Vec<Vec<usize>> {
    let mut a = Agreement::of(labels, samples);
    let mut groups: Vec<Vec<usize>> = (0..samples.len()).map(|i| vec![i]).collect();
    loop {
        let alive: Vec<usize> = (0..groups.len())
            .filter(|&g| !groups[g].is_empty())
            .collect();
        let best = alive
            .iter()
            .enumerate()
            .flat_map(|(k, &i)| alive[k + 1..].iter().map(move |&j| (i, j)))
            .filter_map(|(i, j)| a.ratio(i, j).map(|r| (i, j, r)))
            .max_by(|x, y| x.2.total_cmp(&y.2).then(y.0.cmp(&x.0)).then(y.1.cmp(&x.1)));
        let Some((i, j, _)) = best.filter(|b| b.2 >= 0.5) else {
            break;
        };
        a.merge(i, j);
        let moved = std::mem::take(&mut groups[j]);
        groups[i].extend(moved);
    }
    groups.retain(|g| !g.is_empty());
    groups.sort_by_key(|g| std::cmp::Reverse(g.len()));
    groups
}

#[test]
fn cached_partners_group_as_scanning_every_pair_does() {
    let mut rng = crate::rng::Rng::new(11);
    for (points, views, regions, blank) in [(60, 12, 3, 0.3), (120, 30, 2, 0.6), (40, 5, 6, 0.1)] {
        let per_view = (0..views)
            .map(|_| {
                (0..points)
                    .map(|p| {
                        if rng.f32() < blank {
                            0
                        } else if rng.f32() < 0.8 {
                            1 + (p * regions / points) as u16
                        } else {
                            1 + (rng.f32() * regions as f32) as u16
                        }
                    })
                    .collect()
            })
            .collect();
        let labels = PointLabels::new(per_view, points);
        let samples: Vec<u32> = (0..points as u32).collect();
        let (cached, scanned) = (
            agreeing_groups(&labels, &samples),
            agreeing_groups_by_scan(&labels, &samples),
        );
        assert_eq!(cached, scanned);
        assert!(
            cached.len() >= regions && cached.len() < points / 2,
            "{} groups",
            cached.len()
        );
    }
}

#[test]
fn the_front_point_takes_the_label_and_what_hides_or_faces_away_does_not() {
    let k = Intrinsics {
        fl_x: 50.0,
        fl_y: 50.0,
        cx: 8.0,
        cy: 8.0,
        w: 16,
        h: 16,
    };
    let camera = Camera::look_at(k, Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO);
    let mut points = SurfacePoints::bare(
        vec![
            Vec3::ZERO,                  // front, facing the camera (+Z)
            Vec3::new(0.0, 0.0, -0.1),   // straight behind it: hidden
            Vec3::new(0.0, 0.0, -0.001), // behind by less than the tolerance
            Vec3::new(0.05, 0.0, 0.0),   // beside it, facing away
            Vec3::new(5.0, 0.0, 0.0),    // outside the image
        ],
        0.002,
    );
    points.normals[3] = -Vec3::Z;
    let mut mask = vec![0u16; 256];
    mask[8 * 16 + 8] = 7;
    mask[8 * 16 + 10] = 9;
    let labels = labels_in_view(&camera, &mask, &points);
    assert_eq!(labels, vec![7, 0, 7, 0, 0]);
}

#[test]
fn noisy_masks_split_a_mug_from_the_box_it_touches() {
    let (points, ids, labels) = labelled("mug_behind_box", 16);
    let all: Vec<u32> = (0..ids.len() as u32).collect();
    let parts = mask_parts(&points, &labels, &all, 40);
    assert_eq!(
        parts.len(),
        2,
        "{:?}",
        parts.iter().map(Vec::len).collect::<Vec<_>>()
    );
    let mut objects: Vec<u16> = ids.clone();
    objects.sort_unstable();
    objects.dedup();
    for part in &parts {
        let best = objects
            .iter()
            .map(|&o| share(part, &ids, o))
            .fold(0.0, f32::max);
        assert!(best > 0.9, "a part {best:.2} one object");
    }
    // every member lands in exactly one part
    let mut union: Vec<u32> = parts.concat();
    union.sort_unstable();
    assert_eq!(union, all);
}

#[test]
fn one_object_or_touching_look_alikes_stay_whole() {
    // the mid masks merge touching look-alikes, so the masks cannot tell the two blocks
    // apart (the interaction must); and one object stays one through the masks' splits
    let (points, ids, labels) = labelled("touching_blocks", 16);
    let by_name = |name: &str| object_points("touching_blocks", &ids, name);
    let blocks: Vec<u32> = [by_name("block_left"), by_name("block_right")].concat();
    assert_eq!(mask_parts(&points, &labels, &blocks, 40).len(), 1);
    let mug = by_name("mug");
    assert_eq!(mask_parts(&points, &labels, &mug, 40), vec![mug.clone()]);
    // parts under the minimum rejoin: with a minimum above the smaller object, no split
    let (points, ids, labels) = labelled("mug_behind_box", 16);
    let all: Vec<u32> = (0..ids.len() as u32).collect();
    let smaller = {
        let parts = mask_parts(&points, &labels, &all, 40);
        parts.iter().map(Vec::len).min().unwrap()
    };
    assert_eq!(mask_parts(&points, &labels, &all, smaller + 1).len(), 1);
}

#[test]
fn a_split_instance_keeps_its_motion_and_its_component_is_not_resolved_by_it() {
    let (points, ids, labels) = labelled("mug_behind_box", 16);
    let all: Vec<u32> = (0..ids.len() as u32).collect();
    let tree = Tree {
        nodes: vec![crate::tree::build::node(&points, 0, None, "coarse", all)],
        roots: vec![0],
        components: vec![vec![0]],
        settings: Default::default(),
    };
    let still = super::super::Instance {
        node: 0,
        new_from_old: Mat4::IDENTITY,
        error_px: 0.4,
        forward_px: 0.3,
        backward_px: 0.5,
    };
    let mut id = identification(vec![still.clone()], vec![]);
    let splits = split_instances(&mut id, &tree, &points, &labels, 40);
    assert_eq!(
        splits,
        vec![MaskSplit {
            node: 0,
            parts: vec![1, 2]
        }]
    );
    assert_eq!(
        id.instances.iter().map(|i| i.node).collect::<Vec<_>>(),
        vec![1, 2]
    );
    for (i, n) in id.instances.iter().zip(&id.added_nodes) {
        assert_eq!(
            (i.new_from_old, i.error_px),
            (still.new_from_old, still.error_px)
        );
        assert_eq!((n.parent, n.level.as_str()), (Some(0), "masks"));
        assert!(
            n.provenance
                .as_deref()
                .is_some_and(|p| p.contains("node 0"))
        );
        assert_eq!(id.identified_node(&tree, n.id), 0);
    }
    // nothing moved, so the masks alone did not resolve the component: the passive guess
    let answer = super::super::answer(&tree, &id);
    assert!(!answer[0].resolved);
    assert_eq!(answer[0].nodes, vec![0]);
}

/// Points of a `w` x `h` patch at 1 cm spacing from `corner`, in the plane z = corner.z.
fn patch(corner: Vec3, w: usize, h: usize) -> Vec<Vec3> {
    (0..w * h)
        .map(|k| corner + 0.01 * Vec3::new((k % w) as f32, (k / w) as f32, 0.0))
        .collect()
}

#[test]
fn a_detached_island_goes_to_the_part_it_touches_and_one_near_its_part_stays() {
    let absorbed = |pieces: Vec<(Vec<Vec3>, usize)>| {
        let mut p = Vec::new();
        let mut part = Vec::new();
        for (points, owner) in pieces {
            part.extend(vec![Some(owner); points.len()]);
            p.extend(points);
        }
        let points = SurfacePoints::bare(p, 0.01);
        let members: Vec<u32> = (0..points.positions.len() as u32).collect();
        absorb_islands(&points, &members, &mut part);
        part
    };
    // part 0 on the table, part 1 a layer 10 cm above, and an island of part 0 just under
    // part 1: 9 voxels from its part, so it goes to the part it touches
    let part = absorbed(vec![
        (patch(Vec3::ZERO, 6, 6), 0),
        (patch(Vec3::new(0.0, 0.0, 0.10), 6, 6), 1),
        (patch(Vec3::new(0.01, 0.01, 0.09), 3, 3), 0),
    ]);
    let expected: Vec<Option<usize>> = [vec![Some(0); 36], vec![Some(1); 45]].concat();
    assert_eq!(part, expected);
    // the same island 3 voxels beside its part, touching part 1: it stays
    let part = absorbed(vec![
        (patch(Vec3::ZERO, 6, 6), 0),
        (patch(Vec3::new(0.08, 0.0, 0.0), 1, 3), 0),
        (patch(Vec3::new(0.09, 0.0, 0.0), 6, 6), 1),
    ]);
    let expected: Vec<Option<usize>> = [vec![Some(0); 39], vec![Some(1); 36]].concat();
    assert_eq!(part, expected);
}
