//! Splits that the candidate tree alone does not offer. When a node is replaced by its
//! children, the parent's points that no child holds become an instance of their own (the
//! bowl whose only child is the cup standing in it). When a node has no children that explain
//! the new views, or its children do not, the new views themselves split it: each point goes
//! with the motion that puts it on the new foreground (the node's fitted motion, or the
//! executed displacement, against staying put), and the two groups become new nodes.

use glam::{Mat4, Vec3};

use super::chamfer::ObservedView;
use crate::field::points::SurfacePoints;
use crate::tree::Tree;

/// A remainder smaller than this share of its parent is the clusters' boundary, not an object.
pub const MIN_REMAINDER_SHARE: f32 = 0.15;
/// A point goes with one motion when its summed distance over the views is lower by this
/// many pixels per view; closer calls take the side of the nearest decided point.
pub const MOTION_MARGIN_PX: f32 = 1.0;

/// The points of `node` that none of its children hold, when it has children and they are at
/// least `min_points` and `MIN_REMAINDER_SHARE` of the node.
pub fn remainder(tree: &Tree, node: usize, min_points: usize) -> Option<Vec<u32>> {
    let n = &tree.nodes[node];
    if n.children.is_empty() {
        return None;
    }
    let mut held: Vec<u32> = n
        .children
        .iter()
        .flat_map(|&c| tree.nodes[c].points.iter().copied())
        .collect();
    held.sort_unstable();
    held.dedup();
    let rest: Vec<u32> = n
        .points
        .iter()
        .copied()
        .filter(|p| held.binary_search(p).is_err())
        .collect();
    let enough = rest.len() >= min_points.max(1)
        && rest.len() as f32 >= MIN_REMAINDER_SHARE * n.points.len() as f32;
    enough.then_some(rest)
}

/// Summed capped distance to the foreground of `x` over the views that see it, and how many.
fn foreground_distance(x: Vec3, views: &[ObservedView], cap_px: f32) -> (f32, usize) {
    let mut sum = 0.0;
    let mut seen = 0;
    for view in views {
        let k = view.camera.intrinsics;
        let (u, v, z) = view.camera.project(x);
        if z > 1e-4 && u >= 0.0 && v >= 0.0 && u < k.w as f32 && v < k.h as f32 {
            sum += view.distance.sample(u, v).0.min(cap_px);
            seen += 1;
        }
    }
    (sum, seen)
}

/// The ways to split a node's members into those that follow `moved` and those that stay
/// (identity), each group with at least `min_points`. A point is decided where both its
/// positions are inside every view it is checked in and one is closer to the foreground by
/// `MOTION_MARGIN_PX` per view. The undecided take the side of the nearest decided point, or
/// all follow: a cube lifted out of a bowl projects into the bowl's silhouette where it was
/// and onto its own where it went, so only the views' pixels left unexplained tell.
pub fn motion_splits(
    points: &SurfacePoints,
    members: &[u32],
    moved: Mat4,
    views: &[ObservedView],
    cap_px: f32,
    min_points: usize,
) -> Vec<(Vec<u32>, Vec<u32>)> {
    if members.len() < 2 * min_points.max(1) {
        return Vec::new();
    }
    // Some(true): follows the motion, Some(false): stays
    let side: Vec<Option<bool>> = members
        .iter()
        .map(|&i| {
            let x = points.positions[i as usize];
            let (d_stay, n_stay) = foreground_distance(x, views, cap_px);
            let (d_move, n_move) = foreground_distance(moved.transform_point3(x), views, cap_px);
            let n = n_stay.min(n_move);
            if n == 0 || n_stay != n_move {
                return None;
            }
            let margin = MOTION_MARGIN_PX * n as f32;
            if d_move + margin < d_stay {
                Some(true)
            } else if d_stay + margin < d_move {
                Some(false)
            } else {
                None
            }
        })
        .collect();
    let enough = |(follow, stay): &(Vec<u32>, Vec<u32>)| {
        follow.len() >= min_points && stay.len() >= min_points
    };
    let mut out = Vec::new();
    // the undecided all follow
    let (mut follow, mut stay) = (Vec::new(), Vec::new());
    for (k, &i) in members.iter().enumerate() {
        if side[k] == Some(false) {
            &mut stay
        } else {
            &mut follow
        }
        .push(i);
    }
    if enough(&(follow.clone(), stay.clone())) {
        out.push((follow, stay));
    }
    // the undecided take the side of the nearest decided point (a subsample of them)
    let decided: Vec<usize> = (0..members.len()).filter(|&k| side[k].is_some()).collect();
    if decided.is_empty() {
        return out;
    }
    let stride = decided.len().div_ceil(2000).max(1);
    let anchors: Vec<(Vec3, bool)> = decided
        .iter()
        .step_by(stride)
        .map(|&k| (points.positions[members[k] as usize], side[k] == Some(true)))
        .collect();
    let (mut follow, mut stay) = (Vec::new(), Vec::new());
    for (k, &i) in members.iter().enumerate() {
        let goes = side[k].unwrap_or_else(|| {
            let x = points.positions[i as usize];
            anchors
                .iter()
                .min_by(|a, b| a.0.distance_squared(x).total_cmp(&b.0.distance_squared(x)))
                .is_some_and(|a| a.1)
        });
        if goes { &mut follow } else { &mut stay }.push(i);
    }
    let by_nearest = (follow, stay);
    if enough(&by_nearest) && !out.contains(&by_nearest) {
        out.push(by_nearest);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::build::node;
    use crate::world::camera::{Camera, Intrinsics};

    fn cloud(positions: Vec<Vec3>) -> SurfacePoints {
        SurfacePoints::bare(positions, 0.005)
    }

    /// Points on the top face of a 4 cm block centred at `c` (5 mm spacing).
    fn block(c: Vec3) -> Vec<Vec3> {
        (0..81)
            .map(|k| {
                c + Vec3::new(
                    0.005 * (k % 9) as f32 - 0.02,
                    0.005 * (k / 9) as f32 - 0.02,
                    0.02,
                )
            })
            .collect()
    }

    #[test]
    fn the_parents_points_no_child_holds_are_a_remainder() {
        let points = cloud(block(Vec3::ZERO));
        let mut parent = node(&points, 0, None, "coarse", (0..81).collect());
        parent.children = vec![1];
        let child = node(&points, 1, Some(0), "mid", (0..30).collect());
        let tree = Tree {
            nodes: vec![parent, child],
            roots: vec![0],
            components: vec![vec![0]],
            settings: Default::default(),
        };
        assert_eq!(remainder(&tree, 0, 40), Some((30..81).collect()));
        // a remainder below min_points or the share is the clusters' boundary
        assert_eq!(remainder(&tree, 0, 60), None);
        assert_eq!(remainder(&tree, 1, 1), None);
    }

    /// Two 128-pixel views of `after` (densified along x so the foreground has no holes), from
    /// 0.5 m out at the azimuths `azimuths` (radians) and height `z`, looking at `target`.
    fn views_of(after: &[Vec3], azimuths: [f32; 2], z: f32, target: Vec3) -> Vec<ObservedView> {
        let k = Intrinsics::from_fov(128, 128, 60.0);
        let dense: Vec<Vec3> = after
            .iter()
            .flat_map(|&x| (0..4).map(move |d| x + Vec3::new(0.00125 * d as f32, 0.0, 0.0)))
            .collect();
        azimuths
            .iter()
            .enumerate()
            .map(|(f, &a)| {
                let eye = Vec3::new(0.5 * a.cos(), 0.5 * a.sin(), z);
                ObservedView::of_points(f, Camera::look_at(k, eye, target), &dense)
            })
            .collect()
    }

    #[test]
    fn a_node_whose_halves_moved_differently_splits_by_the_new_views() {
        // two blocks 6 cm apart are one node; the left one moved 10 cm along y, the right one
        // stayed; the new views see the left block where it went and the right one in place
        let (left, right) = (Vec3::new(-0.03, 0.0, 0.0), Vec3::new(0.03, 0.0, 0.0));
        let shift = Vec3::new(0.0, 0.10, 0.0);
        let mut p = block(left);
        p.extend(block(right));
        let points = cloud(p);
        let mut after = block(left + shift);
        after.extend(block(right));
        let views = views_of(&after, [0.0, 2.0], 0.4, Vec3::new(0.0, 0.05, 0.0));
        let members: Vec<u32> = (0..162).collect();
        let splits = motion_splits(
            &points,
            &members,
            Mat4::from_translation(shift),
            &views,
            20.0,
            40,
        );
        // every point is decided here, so both readings of the undecided agree
        assert_eq!(splits.len(), 1, "{splits:?}");
        let (follow, stay) = &splits[0];
        assert_eq!(follow, &(0..81).collect::<Vec<u32>>());
        assert_eq!(stay, &(81..162).collect::<Vec<u32>>());
        // no motion explains nothing: no split
        assert!(motion_splits(&points, &members, Mat4::IDENTITY, &views, 20.0, 40).is_empty());
    }

    #[test]
    fn a_cube_lifted_out_of_a_bowl_splits_off_though_it_was_inside_the_bowls_silhouette() {
        // the bowl: a disc of points 16 cm wide; the cube: 3 x 3 cm of points above its
        // centre, moved 20 cm; where the cube was the new views see the bowl, so the cube's
        // points are undecided, and only the reading "the undecided follow" splits it off
        // (with the bowl's points right under the cube, as undecided from two silhouettes)
        let mut p: Vec<Vec3> = Vec::new();
        for i in -16..=16 {
            for j in -16..=16 {
                let q = Vec3::new(0.005 * i as f32, 0.005 * j as f32, 0.01);
                if q.truncate().length() < 0.08 {
                    p.push(q);
                }
            }
        }
        let bowl = p.len();
        for i in -3..=3 {
            for j in -3..=3 {
                p.push(Vec3::new(0.005 * i as f32, 0.005 * j as f32, 0.03));
            }
        }
        let points = cloud(p);
        let shift = Vec3::new(0.2, 0.0, 0.0);
        let after: Vec<Vec3> = (0..points.positions.len())
            .map(|i| points.positions[i] + if i >= bowl { shift } else { Vec3::ZERO })
            .collect();
        let views = views_of(&after, [0.5, 2.5], 0.5, Vec3::new(0.1, 0.0, 0.0));
        let members: Vec<u32> = (0..points.positions.len() as u32).collect();
        let splits = motion_splits(
            &points,
            &members,
            Mat4::from_translation(shift),
            &views,
            20.0,
            20,
        );
        let cube: Vec<u32> = (bowl as u32..points.positions.len() as u32).collect();
        assert!(
            splits
                .iter()
                .any(|(follow, _)| cube.iter().all(|c| follow.contains(c))
                    && follow.len() < 3 * cube.len()),
            "no split takes the cube: {:?}",
            splits
                .iter()
                .map(|(f, s)| (f.len(), s.len()))
                .collect::<Vec<_>>()
        );
    }
}
