//! Feasibility of an action: the leaf's moved voxels must stay inside the workspace (the
//! field's grid; the table plane is its floor and actions keep z, so nothing sinks below it)
//! and must not come within `clearance_voxels` of another object's voxels, allowing
//! `max_overlap_fraction` of the leaf's voxels for floaters of a noisy field.

use glam::{IVec3, Vec3};

use super::ActionSettings;
use super::scene::SweepScene;

/// Why an action is infeasible.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Infeasible {
    LeavesWorkspace,
    Collides,
}

impl Infeasible {
    pub fn reason(&self) -> &'static str {
        match self {
            Self::LeavesWorkspace => "leaves the workspace",
            Self::Collides => "collides with another object",
        }
    }
}

/// Per leaf: the voxels that do not move with it, dilated by the clearance.
pub struct CollisionMaps {
    blocked: Vec<Vec<bool>>,
}

impl CollisionMaps {
    pub fn new(scene: &SweepScene, settings: &ActionSettings) -> Self {
        let blocked = (0..scene.leaves.len())
            .map(|k| {
                let others: Vec<bool> = scene
                    .solid
                    .iter()
                    .zip(&scene.owner)
                    .map(|(&s, &o)| s && !scene.moves(k, o))
                    .collect();
                dilate(&scene.fine.dims, others, settings.clearance_voxels as i64)
            })
            .collect();
        Self { blocked }
    }

    /// Whether moving leaf `k` by `d` is feasible.
    pub fn check(
        &self,
        scene: &SweepScene,
        k: usize,
        d: Vec3,
        settings: &ActionSettings,
    ) -> Result<(), Infeasible> {
        let g = &scene.fine;
        let shift = (d / g.voxel_size).round().as_ivec3();
        let dims = IVec3::from_array(g.dims.map(|x| x as i32));
        let [nx, ny, _] = g.dims;
        let voxels = scene.groups[k]
            .iter()
            .flat_map(|&m| &scene.leaves[m].voxels);
        let count: usize = scene.groups[k]
            .iter()
            .map(|&m| scene.leaves[m].voxels.len())
            .sum();
        let allowed = (settings.max_overlap_fraction * count as f32) as usize;
        let mut overlap = 0;
        for &v in voxels {
            let p = IVec3::new(
                (v % nx) as i32,
                ((v / nx) % ny) as i32,
                (v / (nx * ny)) as i32,
            ) + shift;
            if p.cmplt(IVec3::ZERO).any() || p.cmpge(dims).any() {
                return Err(Infeasible::LeavesWorkspace);
            }
            if self.blocked[k][g.index(p.x as u32, p.y as u32, p.z as u32)] {
                overlap += 1;
                if overlap > allowed {
                    return Err(Infeasible::Collides);
                }
            }
        }
        Ok(())
    }
}

/// `mask` dilated by a box of radius `r` voxels (separable: one pass per axis).
fn dilate(dims: &[u32; 3], mut mask: Vec<bool>, r: i64) -> Vec<bool> {
    if r <= 0 {
        return mask;
    }
    let [nx, ny, nz] = dims.map(|d| d as i64);
    let strides = [1, nx, nx * ny];
    let lens = [nx, ny, nz];
    for axis in 0..3 {
        let src = mask.clone();
        for i in 0..src.len() as i64 {
            if src[i as usize] {
                continue;
            }
            let coord = (i / strides[axis]) % lens[axis];
            let lo = (coord - r).max(0);
            let hi = (coord + r).min(lens[axis] - 1);
            mask[i as usize] = (lo..=hi).any(|c| src[(i + (c - coord) * strides[axis]) as usize]);
        }
    }
    mask
}
