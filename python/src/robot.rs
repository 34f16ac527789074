//! The Panda's forward kinematics for Python: where the arm is along a trajectory (a
//! recording, a user's own collision check), in the world frame.

use ingrid::robot::RobotBase;
use ingrid::robot::panda::{JOINTS, Joints, frames};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use super::bad_argument;

/// The arm's base from (x, y, z) or (x, y, z, yaw_deg), metres and degrees.
pub fn robot_base_of(values: &[f64]) -> PyResult<RobotBase> {
    RobotBase::from_values(values)
        .map_err(|problem| bad_argument("robot_base", format!("{values:?}: {problem}")))
}

/// The world positions of the arm's base, its 7 joint frames, the flange, the hand and the
/// TCP (11 points, metres) at each joint vector of `joints` (radians), for the base at
/// `robot_base` (x, y, z[, yaw_deg]); little-endian float64 bytes, 11 x 3 per sample.
#[pyfunction]
pub fn arm_points<'py>(
    py: Python<'py>,
    joints: Vec<Vec<f64>>,
    robot_base: Vec<f64>,
) -> PyResult<Bound<'py, PyBytes>> {
    let base = robot_base_of(&robot_base)?;
    let world_from_base = base.world_from_base();
    let mut bytes = Vec::with_capacity(joints.len() * 11 * 3 * 8);
    for (k, q) in joints.iter().enumerate() {
        let q: Joints = q
            .as_slice()
            .try_into()
            .ok()
            .filter(|q: &Joints| q.iter().all(|v| v.is_finite()))
            .ok_or_else(|| {
                bad_argument(
                    &format!("joints[{k}]"),
                    format!("expected {JOINTS} finite angles"),
                )
            })?;
        let points = std::iter::once(glam::DMat4::IDENTITY).chain(frames(&q));
        for base_from_frame in points {
            let p = (world_from_base * base_from_frame).w_axis.truncate();
            bytes.extend(p.to_array().iter().flat_map(|v| v.to_le_bytes()));
        }
    }
    Ok(PyBytes::new(py, &bytes))
}
