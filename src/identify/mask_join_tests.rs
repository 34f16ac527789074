//! Tests of `mask_join` on mug_behind_box's oracle points and noisy mid masks: a side of the
//! box that went with the mug rejoins the box in place; two halves of the box become one; what
//! the masks may not regroup stays apart.

use glam::{Mat4, Vec3};

use super::*;
use crate::base::camera::{Camera, Intrinsics};
use crate::identify::mask_split::split_instances;
use crate::identify::mask_split::tests::{identification, labelled, object_points};

/// mug_behind_box's points, labels, and the mug's and the box's point indices.
fn mug_and_box() -> (SurfacePoints, PointLabels, Vec<u32>, Vec<u32>) {
    let (points, ids, labels) = labelled("mug_behind_box", 16);
    let of = |name: &str| object_points("mug_behind_box", &ids, name);
    let (mug, boxed) = (of("mug"), of("box"));
    (points, labels, mug, boxed)
}

/// The box's points at y < 0 and the rest.
fn halves(points: &SurfacePoints, boxed: &[u32]) -> (Vec<u32>, Vec<u32>) {
    boxed
        .iter()
        .partition(|&&p| points.positions[p as usize].y < 0.0)
}

/// Two 128-pixel views of `after` from 0.6 m out, 0.4 m up.
fn views_of(after: &[Vec3]) -> Vec<ObservedView> {
    let k = Intrinsics::from_fov(128, 128, 60.0);
    [0.3f32, 2.2]
        .iter()
        .enumerate()
        .map(|(f, &a)| {
            let eye = Vec3::new(0.6 * a.cos(), 0.6 * a.sin(), 0.4);
            ObservedView::of_points(f, Camera::look_at(k, eye, Vec3::ZERO), after)
        })
        .collect()
}

/// A tree of one root (every point) and the given children of it, identified as `motions`.
fn identified(
    points: &SurfacePoints,
    children: Vec<Vec<u32>>,
    motions: &[Mat4],
) -> (Tree, Identification) {
    let all: Vec<u32> = (0..points.positions.len() as u32).collect();
    let tree = Tree {
        nodes: vec![crate::tree::build::node(points, 0, None, "coarse", all)],
        roots: vec![0],
        components: vec![vec![0]],
        settings: Default::default(),
    };
    let added: Vec<_> = children
        .into_iter()
        .enumerate()
        .map(|(k, m)| crate::tree::build::node(points, k + 1, Some(0), "motion", m))
        .collect();
    let instances = motions
        .iter()
        .enumerate()
        .map(|(k, &m)| Instance {
            node: k + 1,
            new_from_old: m,
            error_px: 1.0,
            forward_px: 1.0,
            backward_px: 1.0,
        })
        .collect();
    (tree, identification(instances, added))
}

#[test]
fn a_side_of_the_box_that_went_with_the_mug_rejoins_the_box_in_place() {
    let (points, labels, mug, boxed) = mug_and_box();
    let shift = Vec3::new(-0.15, 0.0, 0.0);
    // the mug moved; the views see it where it went and the whole box in place
    let mut after: Vec<Vec3> = mug
        .iter()
        .map(|&p| points.positions[p as usize] + shift)
        .collect();
    after.extend(boxed.iter().map(|&p| points.positions[p as usize]));
    let views = views_of(&after);
    // identification gave the mug the box's near side (y < -0.04: its points are not the
    // mug's, which spans |y| <= 0.035 m), and the rest of the box stayed
    let (side, rest): (Vec<u32>, Vec<u32>) = boxed
        .iter()
        .partition(|&&p| points.positions[p as usize].y < -0.04);
    assert!(
        side.len() >= 60 && rest.len() >= 60,
        "{} / {}",
        side.len(),
        rest.len()
    );
    let mut moved: Vec<u32> = mug.iter().chain(&side).copied().collect();
    moved.sort_unstable();
    let motions = [Mat4::from_translation(shift), Mat4::IDENTITY];
    let (tree, mut id) = identified(&points, vec![moved, rest.clone()], &motions);
    let splits = split_instances(&mut id, &tree, &points, &labels, 40);
    assert_eq!(splits.len(), 1, "{splits:?}");
    assert_eq!(splits[0].node, 1);
    let joins = join_instances(&mut id, &tree, &points, &labels, &views);
    assert_eq!(joins.len(), 1, "{joins:?}");
    let j = &joins[0];
    assert!(!j.moved, "the box's side went back in place");
    assert!(j.nodes.contains(&2), "{j:?}");
    let extended = id.extended_tree(&tree);
    let joined = &extended.nodes[j.joined];
    assert_eq!(joined.level, "masks");
    assert!(
        joined
            .provenance
            .as_deref()
            .is_some_and(|p| p.contains("one object"))
    );
    // the joined box holds the box's points and not the mug's, and stays; the mug moves
    let box_share = joined.points.iter().filter(|p| boxed.contains(p)).count() as f32
        / joined.points.len() as f32;
    assert!(box_share > 0.95, "{box_share}");
    assert!(joined.points.len() as f32 > 0.95 * boxed.len() as f32);
    assert_eq!(id.instances.len(), 2);
    for i in &id.instances {
        let n = &extended.nodes[i.node];
        let mugs = n.points.iter().filter(|p| mug.contains(p)).count();
        assert_eq!(i.moved(), mugs * 2 > n.points.len(), "node {}", i.node);
        assert!(i.error_px.is_finite() && i.error_px < 1.0, "{}", i.error_px);
    }
}

#[test]
fn two_halves_of_the_box_with_one_motion_become_one_instance_and_the_mug_stays_apart() {
    let (points, labels, mug, boxed) = mug_and_box();
    let views = views_of(&points.positions);
    let (a, b) = halves(&points, &boxed);
    let still = [Mat4::IDENTITY; 3];
    let (tree, mut id) = identified(&points, vec![mug.clone(), a, b], &still);
    let joins = join_instances(&mut id, &tree, &points, &labels, &views);
    assert_eq!(joins.len(), 1, "{joins:?}");
    let mut nodes = joins[0].nodes.clone();
    nodes.sort_unstable();
    assert_eq!((nodes, joins[0].moved), (vec![2, 3], false));
    let kept: Vec<usize> = id.instances.iter().map(|i| i.node).collect();
    assert_eq!(kept, vec![1, joins[0].joined]);
}

#[test]
fn roots_alone_and_instances_of_other_components_are_not_joined() {
    let (points, labels, _, boxed) = mug_and_box();
    let views = views_of(&points.positions);
    let (a, b) = halves(&points, &boxed);
    let node = |id: usize, parent: Option<usize>, m: &[u32]| {
        crate::tree::build::node(&points, id, parent, "coarse", m.to_vec())
    };
    let still = |node: usize| Instance {
        node,
        new_from_old: Mat4::IDENTITY,
        error_px: 1.0,
        forward_px: 1.0,
        backward_px: 1.0,
    };
    let mut id = identification(vec![still(0), still(1)], vec![]);
    // the two halves as two roots of one component: a passive grouping, left alone
    let roots = Tree {
        nodes: vec![node(0, None, &a), node(1, None, &b)],
        roots: vec![0, 1],
        components: vec![vec![0, 1]],
        settings: Default::default(),
    };
    assert!(join_instances(&mut id.clone(), &roots, &points, &labels, &views).is_empty());
    // children of roots in two components: never one object
    let apart = Tree {
        nodes: vec![
            node(0, None, &a),
            node(1, None, &b),
            node(2, Some(0), &a),
            node(3, Some(1), &b),
        ],
        roots: vec![0, 1],
        components: vec![vec![0], vec![1]],
        settings: Default::default(),
    };
    id.instances = vec![still(2), still(3)];
    assert!(join_instances(&mut id, &apart, &points, &labels, &views).is_empty());
    // the same children in one component are joined
    let together = Tree {
        components: vec![vec![0, 1]],
        ..apart
    };
    id.instances = vec![still(2), still(3)];
    assert_eq!(
        join_instances(&mut id, &together, &points, &labels, &views).len(),
        1
    );
}

#[test]
fn one_object_to_the_masks_that_the_new_views_show_apart_stays_apart() {
    // the masks see one box; the new views see its half at y < 0 moved 12 cm away (as the
    // robot moves one of two touching blocks that the mid masks merge)
    let (points, labels, mug, boxed) = mug_and_box();
    let shift = Vec3::new(0.12, 0.0, 0.0);
    let (a, b) = halves(&points, &boxed);
    let mut after: Vec<Vec3> = a
        .iter()
        .map(|&p| points.positions[p as usize] + shift)
        .collect();
    after.extend(b.iter().chain(&mug).map(|&p| points.positions[p as usize]));
    let views = views_of(&after);
    let motions = [
        Mat4::IDENTITY,
        Mat4::from_translation(shift),
        Mat4::IDENTITY,
    ];
    let (tree, mut id) = identified(&points, vec![mug, a, b], &motions);
    let before: Vec<(usize, Mat4)> = id
        .instances
        .iter()
        .map(|i| (i.node, i.new_from_old))
        .collect();
    assert!(join_instances(&mut id, &tree, &points, &labels, &views).is_empty());
    let after: Vec<(usize, Mat4)> = id
        .instances
        .iter()
        .map(|i| (i.node, i.new_from_old))
        .collect();
    assert_eq!(after, before);
    assert!(id.added_nodes.len() == 3, "no node was added");
}
