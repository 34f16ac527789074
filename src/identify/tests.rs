use std::path::Path;

use glam::{Mat4, Vec3};

use super::chamfer::{ObservedView, objective, perturb};
use super::distance::distance_transform;
use super::*;
use crate::base::camera::{Camera, RigSettings};
use crate::cluster::{ClusterSettings, cluster_points};
use crate::rng::Rng;
use crate::tree::build::build_tree;
use crate::tree::{Tree, TreeSettings};
use crate::world::Scene;
use crate::world::oracle::oracle_points;

#[test]
fn distance_transform_matches_brute_force() {
    let mut rng = Rng::new(3);
    for (w, h, density) in [(17, 11, 0.05), (32, 32, 0.01), (9, 23, 0.3), (8, 8, 0.0)] {
        let sites: Vec<bool> = (0..w * h).map(|_| rng.f32() < density).collect();
        let dt = distance_transform(&sites, w, h);
        for i in 0..w * h {
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            let best = (0..w * h)
                .filter(|&j| sites[j])
                .map(|j| ((j % w) as f32 - x).hypot((j / w) as f32 - y))
                .fold(f32::INFINITY, f32::min);
            if best.is_infinite() {
                assert_eq!(dt.nearest[i], u32::MAX);
                continue;
            }
            assert!((dt.distance[i] - best).abs() < 1e-4, "{w}x{h} pixel {i}");
            let s = dt.nearest[i] as usize;
            assert!(sites[s]);
            assert!((((s % w) as f32 - x).hypot((s / w) as f32 - y) - best).abs() < 1e-4);
        }
    }
}

#[test]
fn distance_image_gradient_matches_finite_differences() {
    let (w, h) = (24, 20);
    let sites: Vec<bool> = (0..w * h)
        .map(|i| i == 5 * w + 7 || i == 14 * w + 18)
        .collect();
    let dt = distance_transform(&sites, w, h);
    let mut rng = Rng::new(9);
    for _ in 0..50 {
        let (u, v) = (
            rng.range(-3.0, w as f32 + 3.0),
            rng.range(-3.0, h as f32 + 3.0),
        );
        let (_, g) = dt.sample(u, v);
        let e = 1e-3;
        let du = (dt.sample(u + e, v).0 - dt.sample(u - e, v).0) / (2.0 * e);
        let dv = (dt.sample(u, v + e).0 - dt.sample(u, v - e).0) / (2.0 * e);
        assert!(
            (du - g[0]).abs() < 2e-2 && (dv - g[1]).abs() < 2e-2,
            "({u}, {v}): {g:?} vs ({du}, {dv})"
        );
    }
}

#[test]
fn foreground_cut_by_the_border_does_not_pull_points_in() {
    // a foreground band along the left edge: outside there the distance stays the border's
    // (0), elsewhere outside it grows with the distance to the border
    let (w, h) = (20, 16);
    let sites: Vec<bool> = (0..w * h).map(|i| i % w < 3).collect();
    let dt = distance_transform(&sites, w, h);
    let (d, g) = dt.sample(-4.0, 8.0);
    assert_eq!((d, g), (0.0, [0.0, 0.0]), "beside the cut foreground");
    let (d, g) = dt.sample(25.0, 8.0);
    assert!(
        d > 17.0 + 5.0 - 0.6,
        "right of the image, far from the band: {d}"
    );
    assert!((g[0] - 1.0).abs() < 1e-4, "pulled back in: {g:?}");
}

fn cameras(size: u32, count: usize) -> Vec<Camera> {
    let rig = RigSettings {
        size,
        ..RigSettings::around(Vec3::new(-0.25, -0.3, 0.0), Vec3::new(0.25, 0.3, 0.3))
    };
    let all = rig.train_cameras();
    (0..count).map(|k| all[k * all.len() / count]).collect()
}

/// Foreground = the points' projections (optionally dilated).
fn view_of(
    frame: usize,
    camera: Camera,
    points: &[Vec3],
    offset_px: (i64, i64),
    radius: i64,
) -> ObservedView {
    let k = camera.intrinsics;
    let (w, h) = (k.w as i64, k.h as i64);
    let mut fg = vec![false; (w * h) as usize];
    for &p in points {
        let (u, v, z) = camera.project(p);
        if z <= 0.0 {
            continue;
        }
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                let (x, y) = (u as i64 + dx + offset_px.0, v as i64 + dy + offset_px.1);
                if (0..w).contains(&x) && (0..h).contains(&y) {
                    fg[(y * w + x) as usize] = true;
                }
            }
        }
    }
    ObservedView::new(frame, camera, fg)
}

#[test]
fn normal_equations_match_finite_differences_of_the_objective() {
    // two instances of a few points far apart in the image, foreground blobs a little off
    // them: every distance is below the cap and every pixel's nearest point stays the same
    let a: Vec<Vec3> = (0..3)
        .map(|i| Vec3::new(-0.12 + 0.12 * i as f32, 0.0, 0.05))
        .collect();
    let b: Vec<Vec3> = (0..3)
        .map(|i| Vec3::new(-0.12 + 0.12 * i as f32, 0.12, 0.12))
        .collect();
    let all: Vec<Vec3> = a.iter().chain(&b).copied().collect();
    let views: Vec<ObservedView> = cameras(64, 2)
        .into_iter()
        .enumerate()
        .map(|(i, c)| view_of(i, c, &all, (2, -1), 1))
        .collect();
    let points = vec![a, b];
    let start = [
        Mat4::from_rotation_z(0.02),
        Mat4::from_translation(Vec3::new(0.004, -0.003, 0.002)),
    ];
    let o = objective(&points, &start, &views, 20.0, true);
    assert!(o.squared > 0.1, "the test needs residuals: {}", o.squared);
    for i in 0..2 {
        let c = points[i]
            .iter()
            .map(|&x| start[i].transform_point3(x))
            .sum::<Vec3>()
            / 3.0;
        for p in 0..6 {
            let e = 1e-4;
            let at = |sign: f64| {
                let mut d = [0.0; 6];
                d[p] = sign * e;
                let mut t = start;
                t[i] = perturb(&start[i], &d, c);
                objective(&points, &t, &views, 20.0, false).squared
            };
            let fd = (at(1.0) - at(-1.0)) / (2.0 * e);
            let analytic = 2.0 * o.systems[i].g[p];
            assert!(
                (fd - analytic).abs() < 0.03 * analytic.abs().max(fd.abs()) + 0.05,
                "instance {i} parameter {p}: finite differences {fd}, analytic {analytic}"
            );
        }
    }
}

/// Four 96-pixel views of `points` with those of object `moved` displaced by `d`.
fn views_after_moving(
    points: &SurfacePoints,
    ids: &[u16],
    moved: u16,
    d: Vec3,
) -> Vec<ObservedView> {
    let after: Vec<Vec3> = points
        .positions
        .iter()
        .zip(ids)
        .map(|(&p, &id)| if id == moved { p + d } else { p })
        .collect();
    cameras(96, 4)
        .into_iter()
        .enumerate()
        .map(|(i, c)| ObservedView::of_points(i, c, &after))
        .collect()
}

fn scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/{name}.json"));
    Scene::load(&path).unwrap()
}

#[test]
fn the_moved_block_is_split_off_and_found_where_it_went() {
    let scene = scene("touching_blocks");
    let (points, ids) = oracle_points(&scene, 0.005, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default()).unwrap();
    let tree = build_tree(&points, &levels, &TreeSettings::default());
    let upper = scene
        .objects
        .iter()
        .find(|o| o.spec.name == "block_left")
        .unwrap()
        .spec
        .id;
    let d = Vec3::new(-0.12, -0.1, 0.0);
    let views = views_after_moving(&points, &ids, upper, d);
    let id = identify(
        &points,
        &tree,
        &views,
        &[Executed::moved_by(d)],
        &IdentifySettings::default(),
    )
    .unwrap();
    assert!(id.converged, "{:?}", id.history);
    // the instance that holds the upper cup's points moved by d; the lower cup's did not
    let share = |node: usize, object: u16| {
        let m = &tree.nodes[node].points;
        m.iter().filter(|&&p| ids[p as usize] == object).count() as f32 / m.len() as f32
    };
    let lower = scene
        .objects
        .iter()
        .find(|o| o.spec.name == "block_right")
        .unwrap()
        .spec
        .id;
    let cup_of = |object: u16| {
        id.instances
            .iter()
            .max_by(|a, b| share(a.node, object).total_cmp(&share(b.node, object)))
            .unwrap()
    };
    let (moved, still) = (cup_of(upper), cup_of(lower));
    assert_ne!(
        moved.node, still.node,
        "the pair was not split: {:?}",
        id.history
    );
    let t = moved.new_from_old.w_axis.truncate();
    assert!(
        t.distance(d) < 0.01,
        "the left block moved by {t}, truth {d}"
    );
    assert!(!still.moved(), "the right block: {:?}", still.new_from_old);
    assert!(id.history.len() > 1 && id.history[0].split.is_some());
}

#[test]
fn a_touching_pair_with_no_children_is_split_by_the_new_views() {
    // the tree the noisy fits give: one root for both blocks and no children (and the mug)
    let scene = scene("touching_blocks");
    let (points, ids) = oracle_points(&scene, 0.005, 8, 0.05, 1);
    let object = |name: &str| {
        scene
            .objects
            .iter()
            .find(|o| o.spec.name == name)
            .unwrap()
            .spec
            .id
    };
    let (left, right) = (object("block_left"), object("block_right"));
    let pair: Vec<u32> = (0..ids.len() as u32)
        .filter(|&i| ids[i as usize] == left || ids[i as usize] == right)
        .collect();
    let rest: Vec<u32> = (0..ids.len() as u32)
        .filter(|&i| ids[i as usize] != left && ids[i as usize] != right)
        .collect();
    let tree = Tree {
        nodes: vec![
            crate::tree::build::node(&points, 0, None, "coarse", pair),
            crate::tree::build::node(&points, 1, None, "coarse", rest),
        ],
        roots: vec![0, 1],
        components: vec![vec![0], vec![1]],
        settings: TreeSettings::default(),
    };
    let d = Vec3::new(-0.12, -0.1, 0.0);
    let views = views_after_moving(&points, &ids, left, d);
    let id = identify(
        &points,
        &tree,
        &views,
        &[Executed::moved_by(d)],
        &IdentifySettings::default(),
    )
    .unwrap();
    let extended = id.extended_tree(&tree);
    let share = |node: usize, object: u16| {
        let m = &extended.nodes[node].points;
        m.iter().filter(|&&p| ids[p as usize] == object).count() as f32 / m.len() as f32
    };
    let holder = |object: u16| {
        id.instances
            .iter()
            .max_by(|a, b| share(a.node, object).total_cmp(&share(b.node, object)))
            .unwrap()
    };
    let (moved, still) = (holder(left), holder(right));
    assert_ne!(moved.node, still.node, "not split: {:?}", id.history);
    assert!(share(moved.node, left) > 0.9 && share(still.node, right) > 0.9);
    let t = moved.new_from_old.w_axis.truncate();
    assert!(
        t.distance(d) < 0.01,
        "the left block moved by {t}, truth {d}"
    );
    assert!(!still.moved(), "the right block: {:?}", still.new_from_old);
    // the new nodes are recorded with their parent and how they were made
    assert_eq!(id.added_nodes.len(), 2);
    for n in &id.added_nodes {
        assert_eq!(n.parent, Some(0));
        assert!(
            n.provenance
                .as_deref()
                .is_some_and(|p| p.contains("node 0"))
        );
    }
    assert_eq!(
        id.history
            .iter()
            .find_map(|h| h.split_kind.clone())
            .as_deref(),
        Some("motion")
    );
    // INGRID's answer: the pair's component is resolved, the mug's stays its root
    let answer = crate::identify::answer(&tree, &id);
    assert!(answer[0].resolved && !answer[1].resolved);
    assert_eq!(answer[1].nodes, vec![1]);
}

#[test]
fn a_still_scene_stays_put_and_no_views_is_an_error() {
    let scene = scene("touching_blocks");
    let (points, _) = oracle_points(&scene, 0.005, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default()).unwrap();
    let tree = build_tree(&points, &levels, &TreeSettings::default());
    let views: Vec<ObservedView> = cameras(64, 2)
        .into_iter()
        .enumerate()
        .map(|(i, c)| ObservedView::of_points(i, c, &points.positions))
        .collect();
    let id = identify(&points, &tree, &views, &[], &IdentifySettings::default()).unwrap();
    assert!(
        id.instances.iter().all(|i| !i.moved()),
        "{:?}",
        id.instances
    );
    assert_eq!(id.instances.len(), tree.roots.len());
    assert!(matches!(
        identify(&points, &tree, &[], &[], &IdentifySettings::default()),
        Err(IdentifyError::NoViews)
    ));
}

#[test]
fn a_cube_lifted_out_of_a_bowl_is_found_where_the_robot_held_it() {
    // the tree the noisy fits give bowl_with_cube: one node for the bowl and the cube in it;
    // the robot held the cube and moved it 20 cm. The cube's old place is inside the bowl's
    // silhouette, so any piece of the bowl that lands on the cube's new silhouette fits the
    // views as well; where the fingers closed says which points went.
    let scene = scene("bowl_with_cube");
    let (points, ids) = oracle_points(&scene, 0.005, 8, 0.05, 1);
    let object = |name: &str| {
        let o = scene.objects.iter().find(|o| o.spec.name == name).unwrap();
        o.spec.id
    };
    let cube = object("cube");
    let all: Vec<u32> = (0..ids.len() as u32).collect();
    let tree = Tree {
        nodes: vec![crate::tree::build::node(&points, 0, None, "coarse", all)],
        roots: vec![0],
        components: vec![vec![0]],
        settings: TreeSettings::default(),
    };
    let d = Vec3::new(-0.17, 0.1, 0.0);
    let views = views_after_moving(&points, &ids, cube, d);
    let centre = {
        let c: Vec<Vec3> = (0..ids.len())
            .filter(|&i| ids[i] == cube)
            .map(|i| points.positions[i])
            .collect();
        c.iter().copied().sum::<Vec3>() / c.len() as f32
    };
    let executed = Executed {
        displacement: d,
        grasp: Some(Grasped {
            position: centre,
            width: 0.045,
        }),
    };
    let id = identify(&points, &tree, &views, &[executed], &Default::default()).unwrap();
    let extended = id.extended_tree(&tree);
    let moved = id
        .instances
        .iter()
        .find(|i| i.moved())
        .unwrap_or_else(|| panic!("nothing moved: {:?}", id.history));
    let members = &extended.nodes[moved.node].points;
    let of_cube = members.iter().filter(|&&p| ids[p as usize] == cube).count();
    let cube_points = ids.iter().filter(|&&i| i == cube).count();
    assert!(
        of_cube as f32 >= 0.9 * cube_points as f32,
        "the moved instance holds {of_cube} of the cube's {cube_points} points"
    );
    // what went with the cube lies under it (the bowl's floor it stood on, hidden from every
    // view), not elsewhere in the bowl
    for &p in members {
        let x = points.positions[p as usize];
        let off = (x - centre).truncate().length();
        assert!(
            off < 0.035,
            "a point {off} m from the cube's axis went with it"
        );
    }
    // fitted near what the robot did, the motion is what the robot did
    let t = moved.new_from_old.w_axis.truncate();
    assert!(t.distance(d) < 1e-4, "the cube moved by {t}, truth {d}");
    let kinds: Vec<_> = id
        .history
        .iter()
        .filter_map(|h| h.split_kind.clone())
        .collect();
    assert_eq!(
        kinds.first().map(String::as_str),
        Some("grasp"),
        "{kinds:?}"
    );
}
