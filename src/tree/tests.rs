use std::collections::{HashMap, HashSet};
use std::path::Path;

use glam::Vec3;

use super::*;
use crate::cluster::{ClusterSettings, LevelClusters, cluster_points};
use crate::eval::box_iou;
use crate::field::points::SurfacePoints;
use crate::world::Scene;
use crate::world::masks::Groupings;
use crate::world::oracle::oracle_points;

fn scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/{name}.json"));
    Scene::load(&path).unwrap()
}

fn tree_of(scene: &Scene) -> (SurfacePoints, Vec<LevelClusters>, Tree) {
    let (points, _) = oracle_points(scene, 0.005, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default()).unwrap();
    let tree = build_tree(&points, &levels, &TreeSettings::default());
    (points, levels, tree)
}

/// Parents and children agree, children's points are subsets of their parent's, and no two
/// nodes are duplicates.
fn assert_invariants(tree: &Tree) {
    for n in &tree.nodes {
        let set: HashSet<u32> = n.points.iter().copied().collect();
        assert_eq!(n.point_count, n.points.len());
        for &c in &n.children {
            let child = &tree.nodes[c];
            assert_eq!(child.parent, Some(n.id));
            assert!(
                child.points.iter().all(|p| set.contains(p)),
                "node {c} is not a subset of its parent {}",
                n.id
            );
        }
        assert_eq!(n.parent.is_none(), tree.roots.contains(&n.id));
    }
    for a in &tree.nodes {
        for b in tree.nodes.iter().filter(|b| b.id > a.id) {
            let sa: HashSet<u32> = a.points.iter().copied().collect();
            let inter = b.points.iter().filter(|p| sa.contains(p)).count();
            let iou = inter as f32 / (a.points.len() + b.points.len() - inter) as f32;
            assert!(
                iou < 0.95,
                "nodes {} and {} are duplicates (IoU {iou})",
                a.id,
                b.id
            );
        }
    }
    let in_components: usize = tree.components.iter().map(Vec::len).sum();
    assert_eq!(in_components, tree.roots.len());
}

/// Objects that have a label of their own at some level: alone in their coarse or mid group,
/// or made of one part (fine).
fn separated_objects(scene: &Scene) -> Vec<u16> {
    let groups = Groupings::of(scene);
    let alone =
        |map: &HashMap<u16, u16>, id: u16| map.values().filter(|&&g| g == map[&id]).count() == 1;
    scene
        .objects
        .iter()
        .filter(|o| {
            let id = o.spec.id;
            let parts: HashSet<u16> = o.mesh.part.iter().copied().collect();
            alone(&groups.coarse, id) || alone(&groups.mid, id) || parts.len() == 1
        })
        .map(|o| o.spec.id)
        .collect()
}

fn best_box_iou(tree: &Tree, target: (Vec3, Vec3)) -> (f32, usize) {
    tree.nodes
        .iter()
        .map(|n| (box_iou(n.bbox(), target), n.id))
        .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
}

#[test]
fn every_object_some_level_separates_is_a_node() {
    for name in [
        "stacked_cups",
        "touching_blocks",
        "mug_behind_box",
        "bowl_with_cube",
        "ycb_clutter",
    ] {
        let scene = scene(name);
        let (_, _, tree) = tree_of(&scene);
        assert_invariants(&tree);
        for id in separated_objects(&scene) {
            let o = scene.objects.iter().find(|o| o.spec.id == id).unwrap();
            let (iou, node) = best_box_iou(&tree, (o.bbox_min, o.bbox_max));
            assert!(
                iou >= 0.5,
                "{name}: object {id} ({}) best node {node} box IoU {iou}\n{}",
                o.spec.name,
                tree.to_text()
            );
        }
    }
}

#[test]
fn touching_blocks_form_one_node_with_the_blocks_as_children() {
    let scene = scene("touching_blocks");
    let (_, _, tree) = tree_of(&scene);
    let block = |name: &str| {
        let o = scene.objects.iter().find(|o| o.spec.name == name).unwrap();
        (o.bbox_min, o.bbox_max)
    };
    let (left, right) = (block("block_left"), block("block_right"));
    let (iou, both) = best_box_iou(&tree, (left.0.min(right.0), left.1.max(right.1)));
    assert!(
        iou >= 0.7,
        "no node covers both blocks (best {iou})\n{}",
        tree.to_text()
    );
    let children = &tree.nodes[both].children;
    for b in [left, right] {
        let best = children
            .iter()
            .map(|&c| box_iou(tree.nodes[c].bbox(), b))
            .fold(0.0, f32::max);
        assert!(
            best >= 0.7,
            "a block is not a child of node {both} ({best})\n{}",
            tree.to_text()
        );
    }
    // the mug and the blocks do not touch: two components
    assert_eq!(tree.components.len(), 2, "{:?}", tree.components);
}

/// Clusters given by hand: point sets on a line of voxels.
fn clusters(level: &'static str, n: usize, sets: &[std::ops::Range<u32>]) -> LevelClusters {
    let mut labels = vec![-1; n];
    for (k, r) in sets.iter().enumerate() {
        for i in r.clone() {
            labels[i as usize] = k as i32;
        }
    }
    LevelClusters {
        level: crate::base::Level::from_name(level).unwrap(),
        labels,
        clusters: sets.len(),
        noise_points: 0,
        sampled_points: n,
        seconds: 0.0,
        note: None,
    }
}

fn line(n: usize) -> SurfacePoints {
    SurfacePoints {
        positions: (0..n)
            .map(|i| Vec3::new(i as f32 * 0.005, 0.0, 0.0))
            .collect(),
        normals: vec![Vec3::Z; n],
        voxels: (0..n as u32).collect(),
        voxel_size: 0.005,
        ..Default::default()
    }
}

#[test]
fn duplicates_merge_children_are_clipped_and_strangers_are_roots() {
    let points = line(400);
    let levels = [
        clusters("coarse", 400, &[0..200, 300..400]),
        clusters("mid", 400, &[0..196, 300..400]),
        clusters("fine", 400, &[90..210, 390..391]),
        // a second clustering of one level (levels are coarse, mid and fine only)
        clusters("fine", 400, &[0..60, 150..200]),
    ];
    let settings = TreeSettings {
        min_points: 10,
        ..Default::default()
    };
    let tree = build_tree(&points, &levels, &settings);
    assert_invariants(&tree);
    // mid's clusters are coarse's again; fine 90..210 is 92% inside 0..200: a child clipped
    // to 90..200; 150..200 goes under the clipped node (the smallest container), 0..60 under
    // the root
    assert_eq!(tree.nodes.len(), 5, "{}", tree.to_text());
    assert_eq!(tree.roots.len(), 2);
    let root = tree.nodes.iter().find(|n| n.points.len() == 200).unwrap();
    assert_eq!(root.also_levels, vec!["mid".to_string()]);
    let clipped = tree.nodes.iter().find(|n| n.points[0] == 90).unwrap();
    assert_eq!(clipped.level, "fine");
    assert_eq!(clipped.points, (90..200).collect::<Vec<u32>>());
    assert_eq!(clipped.parent, Some(root.id));
    let parent_of = |first: u32| {
        tree.nodes
            .iter()
            .find(|n| n.points[0] == first)
            .unwrap()
            .parent
    };
    assert_eq!(parent_of(150), Some(clipped.id));
    assert_eq!(parent_of(0), None);
    let small = tree.nodes.iter().find(|n| n.points.len() == 60).unwrap();
    assert_eq!(small.parent, Some(root.id));
    assert_eq!(
        tree.components.len(),
        2,
        "the two roots are 100 voxels apart"
    );
}

#[test]
fn tree_json_round_trips_and_broken_links_are_refused() {
    let (points, _, tree) = tree_of(&scene("stacked_cups"));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tree.json");
    write_tree(&path, &tree, None).unwrap();
    assert_eq!(read_tree(&path, points.positions.len()).unwrap(), tree);
    let err = read_tree(&path, 10).unwrap_err().to_string();
    assert!(err.contains("points") && err.contains("tree.json"), "{err}");
    let mut broken = tree.clone();
    broken.nodes[0].parent = Some(broken.nodes.len() + 3);
    write_tree(&path, &broken, None).unwrap();
    let err = read_tree(&path, points.positions.len())
        .unwrap_err()
        .to_string();
    assert!(err.contains("nodes[0].parent"), "{err}");
    // a cycle (two nodes each the other's parent and child) and a child holding a point its
    // parent does not: refused, naming the field
    let child = (0..tree.nodes.len())
        .find(|&i| tree.nodes[i].parent.is_some())
        .expect("a child");
    let parent = tree.nodes[child].parent.unwrap();
    let mut cycle = tree.clone();
    cycle.nodes[parent].parent = Some(child);
    cycle.nodes[child].children.push(parent);
    cycle.roots.retain(|&r| r != parent);
    write_tree(&path, &cycle, None).unwrap();
    let err = read_tree(&path, points.positions.len())
        .unwrap_err()
        .to_string();
    assert!(err.contains(&format!("nodes[{parent}].parent")), "{err}");
    let mut stray = tree.clone();
    let foreign = (0..points.positions.len() as u32)
        .find(|p| tree.nodes[parent].points.binary_search(p).is_err())
        .unwrap();
    stray.nodes[child].points.push(foreign);
    stray.nodes[child].points.sort_unstable();
    write_tree(&path, &stray, None).unwrap();
    let err = read_tree(&path, points.positions.len())
        .unwrap_err()
        .to_string();
    assert!(err.contains(&format!("nodes[{child}].points")), "{err}");
    // a level that is not a mask level
    let mut unknown = tree.clone();
    unknown.nodes[child].also_levels.push("ultra".into());
    write_tree(&path, &unknown, None).unwrap();
    let err = read_tree(&path, points.positions.len())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&format!("nodes[{child}].also_levels")) && err.contains("ultra"),
        "{err}"
    );
}
