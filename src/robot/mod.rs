//! The robot (paper IV-B): a Franka Panda that grasps the chosen target and applies the
//! action's displacement. Kinematics (`panda`, `ik`) so far; grasps, planning, control and
//! the simulated world update follow (issue "The robot").

pub mod ik;
pub mod panda;

#[cfg(test)]
mod tests;
