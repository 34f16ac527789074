//! Splits that the candidate tree alone does not offer. When a node is replaced by its
//! children, the parent's points that no child holds become an instance of their own (the
//! bowl whose only child is the cup standing in it). When a node has no children that explain
//! the new views, or its children do not, the new views themselves split it: each point goes
//! with the motion that puts it on the new foreground (the node's fitted motion, or the
//! executed displacement, against staying put), and the two groups become new nodes.

use glam::{IVec3, Mat4, Vec3};

use super::chamfer::ObservedView;
use crate::cluster::spatial::{CellMap, cell_of};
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
    let held = tree.points_of(n.children.iter().copied());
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

/// The distance (pixels) from `x`'s projection to the foreground in each view it falls in.
fn distances_in_view(x: Vec3, views: &[ObservedView]) -> impl Iterator<Item = f32> + '_ {
    views.iter().filter_map(move |view| {
        let k = view.camera.intrinsics;
        let (u, v, z) = view.camera.project(x);
        let inside = z > 1e-4 && u >= 0.0 && v >= 0.0 && u < k.w as f32 && v < k.h as f32;
        inside.then(|| view.distance.sample(u, v).0)
    })
}

/// Summed capped distance to the foreground of `x` over the views that see it, and how many.
fn foreground_distance(x: Vec3, views: &[ObservedView], cap_px: f32) -> (f32, usize) {
    distances_in_view(x, views).fold((0.0, 0), |(sum, seen), d| (sum + d.min(cap_px), seen + 1))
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

/// A moved point lands on the new views' foreground when it projects within this of it in
/// every view it falls in.
pub const ON_FOREGROUND_PX: f32 = 0.75;

/// Whether `x` projects onto (within `ON_FOREGROUND_PX` of) the foreground of every view it
/// falls in, and falls in at least one.
fn lands_on_foreground(x: Vec3, views: &[ObservedView]) -> bool {
    let mut inside = 0;
    for d in distances_in_view(x, views) {
        if d > ON_FOREGROUND_PX {
            return false;
        }
        inside += 1;
    }
    inside > 0
}

/// Points within this many voxels per axis are neighbours when a grasped body is grown.
pub const GRASP_CONNECT_VOXELS: i32 = 1;

/// The body the gripper held: the points of `members` connected (within
/// `GRASP_CONNECT_VOXELS`) to those between the fingers (within `seed_radius` of the grasp
/// centre) through points that the executed motion `moved` puts on the new views'
/// foreground, against the rest of `members`. The views alone cannot tell a cube lifted
/// out of a bowl from any other piece of the bowl's points that lands on the cube's new
/// silhouette (bowl_with_cube's rim, 49 points, fitted the views as well as the cube); where
/// the robot held it can. `None` when no point is between the fingers or either side has
/// fewer than `min_points`.
pub fn grasp_split(
    points: &SurfacePoints,
    members: &[u32],
    grasp: Vec3,
    seed_radius: f32,
    moved: Mat4,
    views: &[ObservedView],
    min_points: usize,
) -> Option<(Vec<u32>, Vec<u32>)> {
    if members.len() < 2 * min_points.max(1) {
        return None;
    }
    let lands = |x: Vec3| lands_on_foreground(moved.transform_point3(x), views);
    let position = |k: usize| points.positions[members[k] as usize];
    let side: Vec<bool> = (0..members.len()).map(|k| lands(position(k))).collect();
    let mut taken = vec![false; members.len()];
    let mut queue: Vec<usize> = (0..members.len())
        .filter(|&k| side[k] && position(k).distance(grasp) <= seed_radius)
        .collect();
    if queue.is_empty() {
        return None;
    }
    for &k in &queue {
        taken[k] = true;
    }
    let cell = points.voxel_size.max(f32::MIN_POSITIVE);
    let mut cells: CellMap<Vec<usize>> = CellMap::default();
    for k in 0..members.len() {
        cells.entry(cell_of(position(k), cell)).or_default().push(k);
    }
    let r = GRASP_CONNECT_VOXELS;
    while let Some(k) = queue.pop() {
        let c = cell_of(position(k), cell);
        for z in -r..=r {
            for y in -r..=r {
                for x in -r..=r {
                    for &j in cells.get(&(c + IVec3::new(x, y, z))).into_iter().flatten() {
                        if !taken[j] && side[j] {
                            taken[j] = true;
                            queue.push(j);
                        }
                    }
                }
            }
        }
    }
    let (mut follow, mut stay) = (Vec::new(), Vec::new());
    for (k, &i) in members.iter().enumerate() {
        if taken[k] { &mut follow } else { &mut stay }.push(i);
    }
    (follow.len() >= min_points && stay.len() >= min_points).then_some((follow, stay))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::camera::{Camera, Intrinsics};
    use crate::tree::build::node;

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

    /// A bowl (a disc of points 16 cm wide at 1 cm) and a 3 x 3 cm cube of points above its
    /// centre at 3 cm, and two views after the cube moved 20 cm along x: the points, how many
    /// are the bowl's (the first), the views and the shift.
    fn bowl_and_lifted_cube() -> (SurfacePoints, usize, Vec<ObservedView>, Vec3) {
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
        (points, bowl, views, shift)
    }

    #[test]
    fn the_body_between_the_fingers_is_grown_from_the_grasp_and_stops_at_the_bowl() {
        let (points, bowl, views, shift) = bowl_and_lifted_cube();
        let members: Vec<u32> = (0..points.positions.len() as u32).collect();
        let cube: Vec<u32> = (bowl as u32..points.positions.len() as u32).collect();
        let moved = Mat4::from_translation(shift);
        let grasp = Vec3::new(0.0, 0.0, 0.03);
        let (follow, stay) =
            grasp_split(&points, &members, grasp, 0.02, moved, &views, 20).expect("a split");
        assert!(cube.iter().all(|c| follow.contains(c)), "{follow:?}");
        // what joined the cube lies under it (it lands on the cube's new silhouette), never
        // the bowl's rim
        for &i in &follow {
            let p = points.positions[i as usize];
            assert!(
                p.truncate().length() < 0.03,
                "a bowl point far from the cube: {p}"
            );
        }
        assert_eq!(follow.len() + stay.len(), members.len());
        assert!(stay.len() > bowl / 2);
        // fingers closing on nothing, or a motion that explains nothing, split nothing
        let far = Vec3::new(0.5, 0.5, 0.5);
        assert!(grasp_split(&points, &members, far, 0.02, moved, &views, 20).is_none());
        let still = Mat4::IDENTITY;
        let all = grasp_split(&points, &members, grasp, 0.02, still, &views, 20);
        assert!(all.is_none(), "every point lands where it is: one body");
    }

    #[test]
    fn a_cube_lifted_out_of_a_bowl_splits_off_though_it_was_inside_the_bowls_silhouette() {
        // the bowl: a disc of points 16 cm wide; the cube: 3 x 3 cm of points above its
        // centre, moved 20 cm; where the cube was the new views see the bowl, so the cube's
        // points are undecided, and only the reading "the undecided follow" splits it off
        // (with the bowl's points right under the cube, as undecided from two silhouettes)
        let (points, bowl, views, shift) = bowl_and_lifted_cube();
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
