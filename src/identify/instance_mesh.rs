//! `RUN/meshes/instance_K.obj`: a triangle mesh per instance of INGRID's answer, for a grasp
//! planner or a simulator, where the object is after the interaction. The field's voxels are
//! shared out among the instances by a breadth-first flood from the voxels of their surface
//! points through the solid voxels (and a shell of `SHELL_VOXELS` around them, so that the
//! surface is inside each share): a voxel belongs to the instance whose surface reaches it
//! first, and two touching objects part where their floods meet. Each share is meshed at the
//! surface points' alpha (`field::isosurface`, surface nets) and moved by its instance's
//! `new_from_old` (identity for a passive guess), in metres in the world frame.

use std::collections::VecDeque;

use glam::{Mat4, UVec3, Vec3};

use super::Identification;
use super::labelled_ply::PointLabel;
use crate::field::GeometryField;
use crate::field::grid::GridParams;
use crate::field::isosurface::{TriangleMesh, surface_nets};
use crate::field::points::{SurfacePoints, raw_density_at_alpha};
use crate::tree::Tree;

/// Voxels outside the solid that a share still takes, so that the level crossing lies in it.
pub const SHELL_VOXELS: u8 = 2;

/// Per voxel of `field`, the instance (index into the answer) whose flood reached it; `None`
/// for voxels no flood reached or that the points in no instance reached first.
pub fn voxel_shares(
    field: &GeometryField,
    shift: f32,
    alpha: f32,
    points: &SurfacePoints,
    labels: &[Option<PointLabel>],
) -> Vec<Option<u32>> {
    let g = &field.grid;
    let solid = field.solid(shift, alpha);
    let n = g.voxel_count();
    // (owner, steps outside the solid); the unlabelled points flood too, as nobody's
    let mut owner: Vec<Option<Option<u32>>> = vec![None; n];
    let mut outside = vec![0u8; n];
    let mut queue = VecDeque::new();
    for (i, &v) in points.voxels.iter().enumerate() {
        let v = v as usize;
        if v < n && owner[v].is_none() {
            owner[v] = Some(labels.get(i).copied().flatten().map(|l| l.instance as u32));
            queue.push_back(v);
        }
    }
    let dims = UVec3::from(g.dims);
    while let Some(v) = queue.pop_front() {
        for q in neighbours(voxel_of(v, dims), dims) {
            let w = g.index(q.x, q.y, q.z);
            if owner[w].is_some() {
                continue;
            }
            let steps = if solid[w] { 0 } else { outside[v] + 1 };
            if steps > SHELL_VOXELS {
                continue;
            }
            owner[w] = owner[v];
            outside[w] = steps;
            queue.push_back(w);
        }
    }
    owner.into_iter().map(Option::flatten).collect()
}

/// The mesh of each instance of the answer (`motions.len()` of them), moved by its motion.
/// Each share is meshed on its own box of the grid with one empty voxel all round (so that an
/// object on the grid's floor, the table, closes there) with its enclosed cavities filled: the
/// field need not be solid inside an object, and a grasp planner wants one outer surface. A
/// cavity is enclosed in the box exactly when it is in the whole grid, since the box's margin
/// is empty and everything beyond it is; the box keeps the flood to the instance's size.
pub fn instance_meshes(
    field: &GeometryField,
    shift: f32,
    alpha: f32,
    shares: &[Option<u32>],
    motions: &[Mat4],
) -> Vec<TriangleMesh> {
    let g = &field.grid;
    let level = raw_density_at_alpha(alpha, shift);
    let density = field.density();
    let empty = level - 1.0e3;
    let dims = UVec3::from(g.dims);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); motions.len()];
    for (v, share) in shares.iter().enumerate() {
        if let Some(list) = share.and_then(|k| members.get_mut(k as usize)) {
            list.push(v);
        }
    }
    motions
        .iter()
        .zip(&members)
        .map(|(motion, voxels)| {
            let Some((lo, hi)) = voxels
                .iter()
                .map(|&v| voxel_of(v, dims))
                .fold(None, |b, p| {
                    Some(b.map_or((p, p), |(lo, hi): (UVec3, UVec3)| (lo.min(p), hi.max(p))))
                })
            else {
                return TriangleMesh::default();
            };
            // the box lo - 1 ..= hi + 1 of the grid (the margin may lie outside the grid)
            let sub = GridParams {
                origin: (g.min() + (lo.as_vec3() - Vec3::ONE) * g.voxel_size).to_array(),
                dims: (hi - lo + 3).to_array(),
                ..*g
            };
            let mut values = vec![empty; sub.voxel_count()];
            for &v in voxels {
                let p = voxel_of(v, dims) - lo + 1;
                values[sub.index(p.x, p.y, p.z)] = density[v];
            }
            fill_cavities(&sub, &mut values, level);
            surface_nets(&sub, &values, level, UVec3::ZERO, UVec3::from(sub.dims) - 1)
                .mapped(|p| motion.transform_point3(p))
        })
        .collect()
}

/// The voxel coordinates of index `v` in a grid of `dims` (x fastest).
fn voxel_of(v: usize, dims: UVec3) -> UVec3 {
    let v = v as u32;
    UVec3::new(v % dims.x, (v / dims.x) % dims.y, v / (dims.x * dims.y))
}

/// Raises every voxel below `level` that no path of such voxels joins to the grid's border
/// to just above it.
fn fill_cavities(grid: &GridParams, values: &mut [f32], level: f32) {
    let dims = UVec3::from(grid.dims);
    let mut outside = vec![false; values.len()];
    let mut queue = VecDeque::new();
    for (v, &value) in values.iter().enumerate() {
        let p = voxel_of(v, dims);
        let border = p.cmpeq(UVec3::ZERO).any() || p.cmpeq(dims - 1).any();
        if border && value < level {
            outside[v] = true;
            queue.push_back(p);
        }
    }
    while let Some(p) = queue.pop_front() {
        for q in neighbours(p, dims) {
            let w = grid.index(q.x, q.y, q.z);
            if !outside[w] && values[w] < level {
                outside[w] = true;
                queue.push_back(q);
            }
        }
    }
    for (value, out) in values.iter_mut().zip(outside) {
        if !out && *value < level {
            *value = level + 1.0;
        }
    }
}

/// The 6-connected neighbours of `p` inside a grid of `dims`.
fn neighbours(p: UVec3, dims: UVec3) -> impl Iterator<Item = UVec3> {
    (0..3).flat_map(move |axis| {
        let step = UVec3::AXES[axis];
        let down = (p[axis] > 0).then(|| p - step);
        let up = (p[axis] + 1 < dims[axis]).then(|| p + step);
        down.into_iter().chain(up)
    })
}

/// The motion of each instance of the answer: its node's identified instance, or the nearest
/// ancestor's (the parts of a mask split keep their instance's); identity where none moved it.
pub fn answer_motions(
    tree: &Tree,
    id: &Identification,
    answer: &[super::ComponentAnswer],
) -> Vec<Mat4> {
    let extended = id.extended_tree(tree);
    answer
        .iter()
        .flat_map(|a| a.nodes.iter().copied())
        .map(|node| {
            let mut at = Some(node);
            while let Some(n) = at {
                if let Some(i) = id.instances.iter().find(|i| i.node == n) {
                    return i.new_from_old;
                }
                at = extended.nodes.get(n).and_then(|n| n.parent);
            }
            Mat4::IDENTITY
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two hollow boxes side by side, touching (walls at x = 0 and 1 cm), standing on the grid's floor, on a
    /// 1 cm grid: only their faces are dense (a field need not be solid inside an object),
    /// and the outer faces are the surface points.
    fn two_cubes() -> (GeometryField, SurfacePoints, Vec<Option<PointLabel>>) {
        let grid = GridParams {
            origin: [-0.1, -0.05, -0.02],
            voxel_size: 0.01,
            dims: [21, 11, 9],
            _pad: 0,
        };
        let mut field = GeometryField::new(grid, -10.0);
        let e = 1e-4;
        let inside = |p: Vec3| p.x.abs() <= 0.05 + e && p.y.abs() <= 0.02 + e && p.z <= 0.02 + e;
        let mut points = SurfacePoints::bare(Vec::new(), 0.01);
        let mut labels = Vec::new();
        for z in 0..9 {
            for y in 0..11 {
                for x in 0..21 {
                    let p = grid.min() + UVec3::new(x, y, z).as_vec3() * 0.01;
                    let v = grid.index(x, y, z);
                    let face = p.x.abs() >= 0.05 - e
                        || p.x.abs() < e
                        || (p.x - 0.01).abs() < e
                        || p.y.abs() >= 0.02 - e
                        || p.z >= 0.02 - e
                        || z == 0;
                    if inside(p) && face {
                        field.values[v] = 10.0;
                        points.positions.push(p);
                        points.normals.push(Vec3::Z);
                        points.voxels.push(v as u32);
                        labels.push(Some(PointLabel {
                            instance: (p.x > e) as usize,
                            node: 0,
                            component: 0,
                            resolved: true,
                        }));
                    }
                }
            }
        }
        (field, points, labels)
    }

    /// The volume of a mesh's vertices' box.
    fn box_volume(m: &TriangleMesh) -> f32 {
        let (lo, hi) = m.positions.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        (hi - lo).element_product()
    }

    #[test]
    fn touching_cubes_part_where_their_floods_meet_and_each_mesh_moves_with_its_instance() {
        let (field, points, labels) = two_cubes();
        let shares = voxel_shares(&field, 0.0, 0.5, &points, &labels);
        let left = field.grid.index(5, 5, 2);
        let right = field.grid.index(15, 5, 2);
        assert_eq!((shares[left], shares[right]), (Some(0), Some(1)));
        let far = field.grid.index(0, 0, 0);
        assert_eq!(shares[far], None, "beyond the shell: nobody's");
        let lift = Mat4::from_translation(Vec3::new(0.0, 0.0, 0.2));
        let meshes = instance_meshes(&field, 0.0, 0.5, &shares, &[Mat4::IDENTITY, lift]);
        assert_eq!(meshes.len(), 2);
        for (k, m) in meshes.iter().enumerate() {
            assert!(!m.triangles.is_empty(), "instance {k} has a mesh");
            let xs = m.positions.iter().map(|p| p.x);
            let (lo, hi) = xs.fold((f32::MAX, f32::MIN), |(a, b), x| (a.min(x), b.max(x)));
            assert!(
                m.is_closed(),
                "instance {k}: closed, on the grid's floor too"
            );
            let (volume, bbox) = (m.signed_volume(), box_volume(m));
            assert!(
                volume > 0.85 * bbox,
                "instance {k}: filled, one outer surface: {volume} of a {bbox} box"
            );
            if k == 0 {
                assert!(lo < -0.05 && hi <= 0.01, "the left cube: x {lo}..{hi}");
            } else {
                assert!(lo >= -0.01 && hi > 0.05, "the right cube: x {lo}..{hi}");
                assert!(
                    m.positions.iter().all(|p| p.z > 0.1),
                    "lifted by its motion"
                );
            }
        }
        let none = instance_meshes(
            &field,
            0.0,
            0.5,
            &vec![None; shares.len()],
            &[Mat4::IDENTITY],
        );
        assert!(none[0].triangles.is_empty());
    }
}
