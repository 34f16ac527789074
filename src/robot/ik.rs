//! Inverse kinematics: damped least squares on the 6-D pose error of the TCP, joints clamped
//! to their limits after every step, restarted from several seeds; reports failure with the
//! best residual instead of returning a wrong pose.

use glam::{DMat3, DMat4, DVec3};

use super::panda::{JOINTS, Joints, Q_MAX, Q_MIN, READY, clamp_to_limits, frames, tcp};
use crate::rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSettings {
    /// Accept when the position error is below this (metres) ...
    pub position_tolerance: f64,
    /// ... and the orientation error below this (radians).
    pub angle_tolerance: f64,
    pub max_iterations: u32,
    /// Damping of the least-squares step.
    pub damping: f64,
    /// Seeds tried: `READY`, the caller's, then random ones.
    pub seeds: u32,
}

impl Default for IkSettings {
    fn default() -> Self {
        Self {
            position_tolerance: 1e-4,
            angle_tolerance: 1e-3,
            max_iterations: 200,
            damping: 0.05,
            seeds: 12,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "no joint configuration within the limits reaches the pose: best residual {position_m:.4} m, {angle_rad:.4} rad over {seeds} seeds"
)]
pub struct IkFailure {
    pub position_m: f64,
    pub angle_rad: f64,
    pub seeds: u32,
}

/// Position and rotation-vector error of `current` against `target` (both base_from_tcp).
fn pose_error(current: &DMat4, target: &DMat4) -> (DVec3, DVec3) {
    let dp = target.w_axis.truncate() - current.w_axis.truncate();
    let r_cur = DMat3::from_mat4(*current);
    let r_tar = DMat3::from_mat4(*target);
    let (axis, angle) = glam::DQuat::from_mat3(&(r_tar * r_cur.transpose())).to_axis_angle();
    let angle = if angle > std::f64::consts::PI {
        angle - std::f64::consts::TAU
    } else {
        angle
    };
    (dp, axis * angle)
}

/// The 6 x 7 geometric Jacobian of the TCP (linear rows first), columns per joint.
fn jacobian(q: &Joints) -> [[f64; JOINTS]; 6] {
    let f = frames(q);
    let p = f[JOINTS + 2].w_axis.truncate();
    let mut j = [[0.0; JOINTS]; 6];
    for i in 0..JOINTS {
        let z = f[i].z_axis.truncate();
        let o = f[i].w_axis.truncate();
        let lin = z.cross(p - o);
        for r in 0..3 {
            j[r][i] = lin[r];
            j[r + 3][i] = z[r];
        }
    }
    j
}

/// Solves (J J^T + lambda^2 I) y = e, returns J^T y (the damped least-squares step).
fn dls_step(j: &[[f64; JOINTS]; 6], e: &[f64; 6], damping: f64) -> Joints {
    let mut a = [[0.0f64; 6]; 6];
    for r in 0..6 {
        for c in 0..6 {
            a[r][c] = (0..JOINTS).map(|k| j[r][k] * j[c][k]).sum::<f64>();
        }
        a[r][r] += damping * damping;
    }
    let y = solve6(a, *e);
    let mut dq = [0.0; JOINTS];
    for (k, v) in dq.iter_mut().enumerate() {
        *v = (0..6).map(|r| j[r][k] * y[r]).sum();
    }
    dq
}

/// Gaussian elimination with partial pivoting on a small symmetric positive definite system.
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> [f64; 6] {
    for c in 0..6 {
        let p = (c..6)
            .max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs()))
            .unwrap_or(c);
        a.swap(c, p);
        b.swap(c, p);
        let pivot = if a[c][c].abs() < 1e-15 {
            1e-15
        } else {
            a[c][c]
        };
        for r in c + 1..6 {
            let f = a[r][c] / pivot;
            let row_c = a[c];
            for (x, y) in a[r][c..].iter_mut().zip(&row_c[c..]) {
                *x -= f * y;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 6];
    for r in (0..6).rev() {
        let s: f64 = (r + 1..6).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s)
            / if a[r][r].abs() < 1e-15 {
                1e-15
            } else {
                a[r][r]
            };
    }
    x
}

/// Joints that put the TCP at `target` (base_from_tcp), starting from `seed` first.
pub fn solve(
    target: &DMat4,
    seed: &Joints,
    s: &IkSettings,
    rng_seed: u64,
) -> Result<Joints, IkFailure> {
    let mut rng = Rng::new(rng_seed);
    let mut best = (f64::INFINITY, f64::INFINITY);
    for attempt in 0..s.seeds.max(1) {
        let mut q = match attempt {
            0 => *seed,
            1 => READY,
            _ => std::array::from_fn(|i| Q_MIN[i] + (Q_MAX[i] - Q_MIN[i]) * rng.f32() as f64),
        };
        clamp_to_limits(&mut q);
        for _ in 0..s.max_iterations {
            let (dp, dr) = pose_error(&tcp(&q), target);
            if dp.length() < s.position_tolerance && dr.length() < s.angle_tolerance {
                return Ok(q);
            }
            let e = [dp.x, dp.y, dp.z, dr.x, dr.y, dr.z];
            let dq = dls_step(&jacobian(&q), &e, s.damping);
            for i in 0..JOINTS {
                q[i] += dq[i];
            }
            clamp_to_limits(&mut q);
        }
        let (dp, dr) = pose_error(&tcp(&q), target);
        if dp.length() < best.0 {
            best = (dp.length(), dr.length());
        }
    }
    Err(IkFailure {
        position_m: best.0,
        angle_rad: best.1,
        seeds: s.seeds.max(1),
    })
}
