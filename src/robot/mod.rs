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
#[cfg(feature = "sim")]
pub mod world_update;

use glam::{DMat4, DVec3};
use serde::{Deserialize, Serialize};

/// Where the arm's base stands in the world (metres, +Z up, the table at z = 0): the origin of
/// the Panda's link-0 frame, and its heading, a rotation about +Z from facing +x. A real arm's
/// base is measured in the capture's world frame (docs/robot.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotBase {
    pub position_m: [f64; 3],
    pub yaw_deg: f64,
}

impl Default for RobotBase {
    /// On the table plane, 0.5 m behind the workspace centre along -x, facing +x.
    fn default() -> Self {
        Self {
            position_m: [-0.5, 0.0, 0.0],
            yaw_deg: 0.0,
        }
    }
}

/// No object of the scene is between the fingers: the scene file disagrees with the run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "no object of the scene lies within {:.0} mm of the grasp at {grasp_centre} (nearest: {}): the scene file disagrees with the run",
    1000.0 * max_distance_m,
    nearest_m.map_or("none".to_string(), |d| format!("{:.0} mm", 1000.0 * d))
)]
pub struct NothingHeld {
    pub grasp_centre: glam::Vec3,
    pub max_distance_m: f32,
    /// The distance to the nearest object's surface, if the scene has any object.
    pub nearest_m: Option<f32>,
}

/// A robot base pose that cannot be used: the text as given and why.
#[derive(Debug, thiserror::Error)]
#[error("{text:?}: {problem}")]
pub struct RobotBaseError {
    pub text: String,
    pub problem: String,
}

/// The forms a robot base takes.
const EXPECTED_BASE: &str = "expected X,Y,Z or X,Y,Z,YAW_DEG";

impl RobotBase {
    /// `world_from_base`.
    pub fn world_from_base(&self) -> DMat4 {
        DMat4::from_translation(DVec3::from(self.position_m))
            * DMat4::from_rotation_z(self.yaw_deg.to_radians())
    }

    /// Parses `X,Y,Z` or `X,Y,Z,YAW_DEG` (metres and degrees).
    pub fn parse(text: &str) -> Result<Self, RobotBaseError> {
        let fail = |problem: String| RobotBaseError {
            text: text.into(),
            problem,
        };
        let numbers: Vec<f64> = text
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| fail(format!("{e}; {EXPECTED_BASE}")))?;
        Self::from_values(&numbers).map_err(fail)
    }

    /// The base from `[x, y, z]` or `[x, y, z, yaw_deg]` (metres and degrees), or why not.
    pub fn from_values(numbers: &[f64]) -> Result<Self, String> {
        let &([x, y, z] | [x, y, z, _]) = numbers else {
            return Err(format!("{} numbers; {EXPECTED_BASE}", numbers.len()));
        };
        let base = Self {
            position_m: [x, y, z],
            yaw_deg: numbers.get(3).copied().unwrap_or(0.0),
        };
        match base.problem() {
            Some(problem) => Err(problem),
            None => Ok(base),
        }
    }

    /// Why the base cannot be used, if it cannot.
    pub fn problem(&self) -> Option<String> {
        let finite = self.position_m.iter().all(|v| v.is_finite()) && self.yaw_deg.is_finite();
        (!finite).then(|| "the base's position and yaw must be finite".into())
    }
}

/// Where the robot stands by default (`RobotBase::default`).
pub fn default_base() -> DMat4 {
    RobotBase::default().world_from_base()
}

#[cfg(test)]
mod tests;
