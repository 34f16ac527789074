//! Where to interact (paper IV-B): every leaf of the tree moved by 12 directions x 20
//! distances in the table plane; each action's value is the unseen surface it brings into the
//! scoring views (docs/actions.md):
//!
//!   Q(a) = sum over views v, pixels p of sum over samples i of T_i alpha_i (1 - U~_i),
//!
//! rendered through the coarse cells of `scene::SweepScene` with the leaf displaced, and
//! -infinity for actions that collide or leave the workspace. The best feasible action of each
//! connected component of the tree is chosen.

pub mod collision;
mod file;
pub mod plan;
pub mod scene;
pub mod sweep;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use file::{ActionPlanFileError, read_action_plan};
pub use plan::{ActionPlan, ComponentAction, plan_actions};
pub use scene::SweepScene;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ActionSettings {
    /// Directions in the table plane, evenly spaced from +x counter-clockwise.
    pub directions: u32,
    /// Distances, evenly spaced from `min_distance_m` to `max_distance_m`.
    pub distances: u32,
    pub min_distance_m: f32,
    pub max_distance_m: f32,
    /// Scoring views on the `elevation_deg` circle around the workspace centre.
    pub views: u32,
    pub view_size: u32,
    pub elevation_deg: f32,
    /// Edge of the coarse cells the sweep renders, in field voxels.
    pub cell_voxels: u32,
    /// A moved voxel closer than this many voxels to another object's voxel collides.
    pub clearance_voxels: u32,
    /// ... unless at most this fraction of the leaf's voxels do (noisy fields have floaters).
    pub max_overlap_fraction: f32,
    /// Early ray termination of the sweep's renders.
    pub t_stop: f32,
}

impl Default for ActionSettings {
    fn default() -> Self {
        Self {
            directions: 12,
            distances: 20,
            min_distance_m: 0.01,
            max_distance_m: 0.40,
            views: 8,
            view_size: 64,
            elevation_deg: 45.0,
            cell_voxels: 2,
            clearance_voxels: 1,
            max_overlap_fraction: 0.01,
            t_stop: 1e-3,
        }
    }
}

impl ActionSettings {
    pub fn direction_deg(&self, i: u32) -> f32 {
        360.0 * i as f32 / self.directions.max(1) as f32
    }

    pub fn distance_m(&self, j: u32) -> f32 {
        if self.distances <= 1 {
            return self.min_distance_m;
        }
        let f = j as f32 / (self.distances - 1) as f32;
        self.min_distance_m + f * (self.max_distance_m - self.min_distance_m)
    }

    /// The displacement (dx, dy, 0) of direction `i`, distance `j`, metres.
    pub fn displacement(&self, i: u32, j: u32) -> Vec3 {
        let a = self.direction_deg(i).to_radians();
        self.distance_m(j) * Vec3::new(a.cos(), a.sin(), 0.0)
    }

    pub fn actions_per_leaf(&self) -> usize {
        (self.directions * self.distances) as usize
    }

    pub fn problem(&self) -> Option<String> {
        if self.directions == 0 || self.distances == 0 || self.views == 0 || self.view_size < 8 {
            return Some("directions, distances and views must be positive, view_size >= 8".into());
        }
        let ok = self.min_distance_m > 0.0 && self.max_distance_m >= self.min_distance_m;
        if !ok || !self.max_distance_m.is_finite() {
            return Some(format!(
                "distances {} .. {} m: need 0 < min <= max",
                self.min_distance_m, self.max_distance_m
            ));
        }
        if self.cell_voxels == 0 || !(0.0..=1.0).contains(&self.max_overlap_fraction) {
            return Some("cell_voxels >= 1 and max_overlap_fraction in [0, 1]".into());
        }
        None
    }
}

#[cfg(test)]
mod tests;
