//! The robot (paper IV-B): a Franka Panda that grasps the chosen target and applies the
//! action's displacement. Kinematics (`panda`, `ik`), a capsule collision model (`collision`),
//! joint-space planning, timing and PD tracking (`planner`) and antipodal grasps (`grasp`)
//! so far; pick and place and the simulated world update follow (issue "The robot").

pub mod collision;
pub mod execution;
pub mod grasp;
pub mod ik;
pub mod panda;
pub mod pick_place;
pub mod planner;
pub mod world_update;

use glam::{DMat4, DVec3};

/// Where the robot stands by default: its base on the table plane, 0.5 m behind the workspace
/// centre along -x, facing +x.
pub fn default_base() -> DMat4 {
    DMat4::from_translation(DVec3::new(-0.5, 0.0, 0.0))
}

#[cfg(test)]
mod tests;
