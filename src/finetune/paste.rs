//! Cut and paste (paper IV-D): every voxel of a moved instance is resampled by the instance's
//! motion into the updated grids (density, normals rotated with it, features, visibility);
//! the space it vacated and nothing was pasted into is emptied. An instance's voxels are its
//! points' voxels grown through the solid voxels they touch (the object's inside), plus one
//! voxel around (the density's ramp); a voxel goes to the nearest instance.

use std::collections::VecDeque;

use glam::{Mat3, Mat4, Vec3};

use crate::field::FeatureField;
use crate::field::GeometryField;
use crate::field::grid::GridParams;
use crate::field::points::SurfacePoints;
use crate::identify::Instance;
use crate::tree::Tree;
use crate::visibility::{NOT_OBJECT, VisibilityField};

/// Raw density of emptied voxels (the fit's carved value: alpha ~ 0).
pub const EMPTY_DENSITY: f32 = -8.0;
/// Voxels that belong to no instance.
pub const NO_INSTANCE: u32 = u32::MAX;

/// The grids after cut and paste, and which instance each voxel now holds.
#[derive(Debug, Clone)]
pub struct Pasted {
    pub geometry: GeometryField,
    pub features: Option<FeatureField>,
    pub visibility: VisibilityField,
    /// Per voxel of the updated grid: the instance (index into the instance list) or NO_INSTANCE.
    pub owner: Vec<u32>,
    /// Voxels emptied because their instance moved away.
    pub vacated: usize,
    pub pasted: usize,
}

fn neighbours(grid: &GridParams, v: usize) -> impl Iterator<Item = usize> + '_ {
    let [nx, ny, nz] = grid.dims.map(|d| d as i64);
    let (x, y, z) = (v as i64 % nx, (v as i64 / nx) % ny, v as i64 / (nx * ny));
    (-1..=1i64).flat_map(move |dz| {
        (-1..=1i64).flat_map(move |dy| {
            (-1..=1i64).filter_map(move |dx| {
                let (a, b, c) = (x + dx, y + dy, z + dz);
                ((dx, dy, dz) != (0, 0, 0)
                    && (0..nx).contains(&a)
                    && (0..ny).contains(&b)
                    && (0..nz).contains(&c))
                .then(|| ((c * ny + b) * nx + a) as usize)
            })
        })
    })
}

/// Per voxel of `grid`: the instance owning it (see the module comment).
pub fn instance_voxels(
    grid: &GridParams,
    solid: &[bool],
    points: &SurfacePoints,
    tree: &Tree,
    instances: &[Instance],
) -> Vec<u32> {
    let mut owner = vec![NO_INSTANCE; grid.voxel_count()];
    let mut queue = VecDeque::new();
    for (i, inst) in instances.iter().enumerate() {
        for &p in &tree.nodes[inst.node].points {
            // the point's own shell voxel (its position sits on the sub-voxel surface, which
            // may be nearest to an empty voxel)
            let v = points
                .voxels
                .get(p as usize)
                .map(|&v| v as usize)
                .filter(|&v| v < owner.len())
                .unwrap_or_else(|| grid.nearest_index(points.positions[p as usize]));
            if owner[v] == NO_INSTANCE {
                owner[v] = i as u32;
                queue.push_back(v);
            }
        }
    }
    // breadth first through solid voxels: the nearest instance (in voxel steps) wins
    while let Some(v) = queue.pop_front() {
        for u in neighbours(grid, v) {
            if owner[u] == NO_INSTANCE && solid[u] {
                owner[u] = owner[v];
                queue.push_back(u);
            }
        }
    }
    let labelled: Vec<usize> = (0..owner.len())
        .filter(|&v| owner[v] != NO_INSTANCE)
        .collect();
    for v in labelled {
        for u in neighbours(grid, v).collect::<Vec<_>>() {
            if owner[u] == NO_INSTANCE {
                owner[u] = owner[v];
            }
        }
    }
    owner
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Raw normal channels rotated by `r` (decoded n = 2 sigmoid(k) - 1, rotated, re-encoded).
fn rotate_normal(raw: [f32; 3], r: &Mat3) -> [f32; 3] {
    let n = Vec3::from(raw.map(|k| 2.0 * sigmoid(k) - 1.0));
    let m = *r * n;
    m.to_array().map(|c| {
        let s = (0.5 * (c + 1.0)).clamp(1e-4, 1.0 - 1e-4);
        (s / (1.0 - s)).ln()
    })
}

/// Cuts every moved instance out of the grids and pastes it where its motion puts it.
pub fn cut_and_paste(
    geometry: &GeometryField,
    features: Option<&FeatureField>,
    visibility: &VisibilityField,
    owner_before: &[u32],
    instances: &[Instance],
) -> Pasted {
    let grid = geometry.grid;
    let v_count = grid.voxel_count();
    let mut out = geometry.clone();
    let mut feats = features.cloned();
    let mut vis = visibility.clone();
    let mut owner = owner_before.to_vec();
    let moved: Vec<bool> = instances.iter().map(Instance::moved).collect();
    let mut vacated = 0;
    for v in 0..v_count {
        let o = owner_before[v];
        if o != NO_INSTANCE && moved[o as usize] {
            out.values[v] = EMPTY_DENSITY;
            vis.values[v] = NOT_OBJECT;
            owner[v] = NO_INSTANCE;
            vacated += 1;
        }
    }
    let mut pasted = 0;
    for (i, inst) in instances.iter().enumerate().filter(|(i, _)| moved[*i]) {
        let old_from_new: Mat4 = inst.new_from_old.inverse();
        let rotation = Mat3::from_mat4(inst.new_from_old);
        // the target box: the instance's voxels' box moved by its motion
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for v in (0..v_count).filter(|&v| owner_before[v] == i as u32) {
            let p = inst.new_from_old.transform_point3(grid.centre(v));
            lo = lo.min(p);
            hi = hi.max(p);
        }
        if !lo.is_finite() {
            continue;
        }
        let pad = grid.voxel_size;
        for (v, slot) in owner.iter_mut().enumerate() {
            let p = grid.centre(v);
            if p.cmplt(lo - pad).any() || p.cmpgt(hi + pad).any() {
                continue;
            }
            let src = old_from_new.transform_point3(p);
            let half = 0.5 * grid.voxel_size;
            if src.cmplt(grid.min() - half).any() || src.cmpge(grid.max() + half).any() {
                continue;
            }
            let s = grid.nearest_index(src);
            if owner_before[s] != i as u32 {
                continue;
            }
            out.values[v] = geometry.values[s];
            let n = |u: usize| -> [f32; 3] {
                std::array::from_fn(|j| geometry.values[v_count + 3 * u + j])
            };
            let rotated = rotate_normal(n(s), &rotation);
            out.values[v_count + 3 * v..v_count + 3 * v + 3].copy_from_slice(&rotated);
            vis.values[v] = visibility.values[s];
            if let (Some(f), Some(src_f)) = (feats.as_mut(), features) {
                for level in 0..crate::gpu::constants::LEVELS as usize {
                    for c in 0..f.dim {
                        let (a, b) = (f.index(v, level, c), src_f.index(s, level, c));
                        f.values[a] = src_f.values[b];
                    }
                }
            }
            *slot = i as u32;
            pasted += 1;
        }
    }
    Pasted {
        geometry: out,
        features: feats,
        visibility: vis,
        owner,
        vacated,
        pasted,
    }
}
