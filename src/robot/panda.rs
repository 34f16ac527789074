//! The Franka Emika Panda: modified (Craig) Denavit-Hartenberg chain, official joint and
//! velocity limits, flange, hand and tool-centre-point offsets, and the 0-8 cm gripper.
//! World frame = robot base frame here; `Robot::base` places the base in the scene.

use glam::{DMat4, DVec3};

/// Joints of the arm.
pub const JOINTS: usize = 7;

/// Modified DH per joint i: (a_{i}, d_{i}, alpha_{i}) as in Franka's documentation, each link
/// transform RotX(alpha) * TransX(a) * RotZ(q) * TransZ(d).
pub const DH: [(f64, f64, f64); JOINTS] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.316, std::f64::consts::FRAC_PI_2),
    (0.0825, 0.0, std::f64::consts::FRAC_PI_2),
    (-0.0825, 0.384, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.0, std::f64::consts::FRAC_PI_2),
    (0.088, 0.0, std::f64::consts::FRAC_PI_2),
];

/// Flange offset along the last joint axis, metres.
pub const FLANGE_D: f64 = 0.107;
/// The hand is mounted rotated -45 degrees about the flange's z axis.
pub const HAND_YAW: f64 = -std::f64::consts::FRAC_PI_4;
/// Tool centre point (between the fingertips) beyond the flange, metres.
pub const TCP_D: f64 = 0.1034;

/// Joint limits (franka_ros), radians.
pub const Q_MIN: [f64; JOINTS] = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
pub const Q_MAX: [f64; JOINTS] = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
/// Joint velocity limits, rad/s.
pub const QD_MAX: [f64; JOINTS] = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
/// Gripper opening (both fingers), metres.
pub const GRIPPER_MAX: f64 = 0.08;

/// A joint configuration.
pub type Joints = [f64; JOINTS];

/// A comfortable start: the arm folded above its base, hand pointing down.
pub const READY: Joints = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

fn link(a: f64, d: f64, alpha: f64, q: f64) -> DMat4 {
    DMat4::from_rotation_x(alpha)
        * DMat4::from_translation(DVec3::new(a, 0.0, 0.0))
        * DMat4::from_rotation_z(q)
        * DMat4::from_translation(DVec3::new(0.0, 0.0, d))
}

/// The frames of joints 1..7 (their z axes are the joint axes) and then the flange, the hand
/// and the TCP, all base_from_frame.
pub fn frames(q: &Joints) -> [DMat4; JOINTS + 3] {
    let mut out = [DMat4::IDENTITY; JOINTS + 3];
    let mut t = DMat4::IDENTITY;
    for (i, &(a, d, alpha)) in DH.iter().enumerate() {
        t *= link(a, d, alpha, q[i]);
        out[i] = t;
    }
    let flange = t * DMat4::from_translation(DVec3::new(0.0, 0.0, FLANGE_D));
    let hand = flange * DMat4::from_rotation_z(HAND_YAW);
    out[JOINTS] = flange;
    out[JOINTS + 1] = hand;
    out[JOINTS + 2] = hand * DMat4::from_translation(DVec3::new(0.0, 0.0, TCP_D));
    out
}

/// base_from_tcp.
pub fn tcp(q: &Joints) -> DMat4 {
    frames(q)[JOINTS + 2]
}

pub fn within_limits(q: &Joints) -> bool {
    (0..JOINTS).all(|i| (Q_MIN[i]..=Q_MAX[i]).contains(&q[i]))
}

pub fn clamp_to_limits(q: &mut Joints) {
    for i in 0..JOINTS {
        q[i] = q[i].clamp(Q_MIN[i], Q_MAX[i]);
    }
}
