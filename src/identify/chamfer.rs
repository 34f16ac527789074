//! The 2D Chamfer objective of paper Eq. 5 for a set of instances, and its Gauss-Newton
//! system. Per view: the forward term is the mean distance from each instance point's
//! projection to the nearest foreground pixel of the new masks (a distance image sampled
//! bilinearly); the backward term is the mean distance from each foreground pixel to the
//! nearest projected point (any instance's; the pixel's error is charged to that instance).
//! Distances are capped at `cap_px` (outliers stop pulling). Motions are perturbed on the left
//! about each instance's current centroid: X' = exp(omega) (X - c) + c + v, so rotation and
//! translation stay decoupled.

use glam::{Mat3, Mat4, Vec3};

use super::distance::{DistanceImage, distance_transform};
use crate::base::camera::Camera;

/// One new view as identification sees it: the camera at the working resolution and the
/// distance image of its foreground.
#[derive(Debug, Clone)]
pub struct ObservedView {
    /// The dataset frame index.
    pub frame: usize,
    pub camera: Camera,
    pub foreground: Vec<bool>,
    pub distance: DistanceImage,
    /// Foreground pixel indices.
    pub foreground_pixels: Vec<u32>,
}

impl ObservedView {
    pub fn new(frame: usize, camera: Camera, foreground: Vec<bool>) -> Self {
        let k = camera.intrinsics;
        let distance = distance_transform(&foreground, k.w as usize, k.h as usize);
        let foreground_pixels = (0..foreground.len() as u32)
            .filter(|&i| foreground[i as usize])
            .collect();
        Self {
            frame,
            camera,
            foreground,
            distance,
            foreground_pixels,
        }
    }
}

impl ObservedView {
    /// A view whose foreground is the projection of `points` (synthetic views for tests and
    /// benchmarks, or observations that come as point clouds).
    pub fn of_points(frame: usize, camera: Camera, points: &[Vec3]) -> Self {
        let k = camera.intrinsics;
        let (w, h) = (k.w as usize, k.h as usize);
        let mut fg = vec![false; w * h];
        for &p in points {
            let (u, v, z) = camera.project(p);
            if z > 0.0 && u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h {
                fg[v as usize * w + u as usize] = true;
            }
        }
        Self::new(frame, camera, fg)
    }
}

/// Errors (pixel distances, capped) charged to one instance, summed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InstanceCost {
    pub forward_sum: f64,
    pub forward_n: usize,
    pub backward_sum: f64,
    pub backward_n: usize,
    /// The weighted sum of squared residuals that Gauss-Newton minimises.
    pub squared: f64,
}

impl InstanceCost {
    /// Mean capped distance over the instance's forward and backward residuals, pixels.
    pub fn error_px(&self) -> f64 {
        (self.forward_sum + self.backward_sum) / (self.forward_n + self.backward_n).max(1) as f64
    }

    /// Mean capped distance of the forward residuals (the instance's points), pixels.
    pub fn forward_px(&self) -> f64 {
        self.forward_sum / self.forward_n.max(1) as f64
    }

    /// Mean capped distance of the backward residuals (the foreground charged to it), pixels.
    pub fn backward_px(&self) -> f64 {
        self.backward_sum / self.backward_n.max(1) as f64
    }

    /// The costs of several instances as one (their residuals pooled).
    pub fn pooled(&self, other: &Self) -> Self {
        Self {
            forward_sum: self.forward_sum + other.forward_sum,
            forward_n: self.forward_n + other.forward_n,
            backward_sum: self.backward_sum + other.backward_sum,
            backward_n: self.backward_n + other.backward_n,
            squared: self.squared + other.squared,
        }
    }
}

/// The Gauss-Newton normal equations of one instance: H = sum w J^T J, g = sum w J^T r over
/// its residuals, parameters (omega, v).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NormalEquations {
    pub h: [[f64; 6]; 6],
    pub g: [f64; 6],
}

impl NormalEquations {
    fn add(&mut self, j: &[f64; 6], r: f64, w: f64) {
        for a in 0..6 {
            self.g[a] += w * j[a] * r;
            for b in 0..6 {
                self.h[a][b] += w * j[a] * j[b];
            }
        }
    }
}

/// The objective's value for every instance and the symmetric Chamfer distance summed over
/// views (mean forward + mean backward per view), averaged over views.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub instances: Vec<InstanceCost>,
    pub chamfer_px: f64,
    /// Sum of `squared` over instances (the Gauss-Newton cost).
    pub squared: f64,
    /// Per instance; empty unless asked for.
    pub systems: Vec<NormalEquations>,
}

/// Pixel coordinates of world point `x` and d(u, v)/dX (rows), or None behind the camera.
pub fn project_with_jacobian(camera: &Camera, x: Vec3) -> Option<((f32, f32), [Vec3; 2])> {
    let camera_from_world = camera.world_from_camera.inverse();
    let q = camera_from_world.transform_point3(x);
    let z = -q.z;
    if z <= 1e-4 {
        return None;
    }
    let k = camera.intrinsics;
    let (u, v) = (k.cx + k.fl_x * q.x / z, k.cy - k.fl_y * q.y / z);
    let du_dq = Vec3::new(k.fl_x / z, 0.0, k.fl_x * q.x / (z * z));
    let dv_dq = Vec3::new(0.0, -k.fl_y / z, -k.fl_y * q.y / (z * z));
    let r = Mat3::from_mat4(camera_from_world).transpose();
    Some(((u, v), [r * du_dq, r * dv_dq]))
}

/// d(pixel coordinate)/d(omega, v) given its d/dX `a`, at point `x` of an instance centred at `c`.
fn motion_jacobian(a: Vec3, x: Vec3, c: Vec3) -> [f64; 6] {
    let w = (x - c).cross(a);
    [w.x, w.y, w.z, a.x, a.y, a.z].map(f64::from)
}

/// The objective of `points[i]` moved by `transforms[i]` against `views`; with `systems`, also
/// each instance's normal equations.
pub fn objective(
    points: &[Vec<Vec3>],
    transforms: &[Mat4],
    views: &[ObservedView],
    cap_px: f32,
    systems: bool,
) -> Objective {
    let n = points.len();
    let mut costs = vec![InstanceCost::default(); n];
    let mut eqs = vec![NormalEquations::default(); if systems { n } else { 0 }];
    let moved: Vec<Vec<Vec3>> = points
        .iter()
        .zip(transforms)
        .map(|(p, t)| p.iter().map(|&x| t.transform_point3(x)).collect())
        .collect();
    let centres: Vec<Vec3> = moved
        .iter()
        .map(|m| m.iter().copied().sum::<Vec3>() / m.len().max(1) as f32)
        .collect();
    let mut chamfer = 0.0f64;
    for view in views {
        let k = view.camera.intrinsics;
        let (w, h) = (k.w as usize, k.h as usize);
        // (instance, u, v, d(u,v)/dX, X) per projected point
        let mut projected = Vec::new();
        for (i, m) in moved.iter().enumerate() {
            for &x in m {
                if let Some((uv, a)) = project_with_jacobian(&view.camera, x) {
                    projected.push((i, uv, a, x));
                }
            }
        }
        if projected.is_empty() {
            continue;
        }
        // forward: every projected point to the nearest foreground pixel
        let wf = 1.0 / projected.len() as f64;
        let mut forward = 0.0;
        for &(i, (u, v), a, x) in &projected {
            let (d, grad) = view.distance.sample(u, v);
            let d = d.min(cap_px);
            forward += d as f64;
            let c = &mut costs[i];
            c.forward_sum += d as f64;
            c.forward_n += 1;
            c.squared += wf * (d as f64).powi(2);
            if systems && d < cap_px {
                let (ju, jv) = (
                    motion_jacobian(a[0], x, centres[i]),
                    motion_jacobian(a[1], x, centres[i]),
                );
                let j: [f64; 6] =
                    std::array::from_fn(|t| grad[0] as f64 * ju[t] + grad[1] as f64 * jv[t]);
                eqs[i].add(&j, d as f64, wf);
            }
        }
        // backward: every foreground pixel to the nearest projected point
        let mut sites = vec![false; w * h];
        let mut owner = vec![u32::MAX; w * h];
        for (p, &(_, (u, v), _, _)) in projected.iter().enumerate() {
            if u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h {
                let j = v as usize * w + u as usize;
                sites[j] = true;
                owner[j] = p as u32;
            }
        }
        let near = distance_transform(&sites, w, h);
        let wb = 1.0 / view.foreground_pixels.len().max(1) as f64;
        let mut backward = 0.0;
        for &q in &view.foreground_pixels {
            let s = near.nearest[q as usize];
            if s == u32::MAX {
                backward += cap_px as f64;
                continue;
            }
            let (i, (u, v), a, x) = projected[owner[s as usize] as usize];
            let (qx, qy) = ((q as usize % w) as f32 + 0.5, (q as usize / w) as f32 + 0.5);
            let e = [u - qx, v - qy];
            let d = (e[0] * e[0] + e[1] * e[1]).sqrt().min(cap_px);
            backward += d as f64;
            let c = &mut costs[i];
            c.backward_sum += d as f64;
            c.backward_n += 1;
            c.squared += wb * (d as f64).powi(2);
            if systems && d < cap_px {
                for (axis, &r) in e.iter().enumerate() {
                    let j = motion_jacobian(a[axis], x, centres[i]);
                    eqs[i].add(&j, r as f64, wb);
                }
            }
        }
        chamfer += forward * wf + backward * wb;
    }
    let squared = costs.iter().map(|c| c.squared).sum();
    Objective {
        instances: costs,
        chamfer_px: chamfer / views.len().max(1) as f64,
        squared,
        systems: eqs,
    }
}

/// The left perturbation exp(omega, v) about `c` applied to `t`.
pub fn perturb(t: &Mat4, delta: &[f64; 6], c: Vec3) -> Mat4 {
    let omega = Vec3::new(delta[0] as f32, delta[1] as f32, delta[2] as f32);
    let v = Vec3::new(delta[3] as f32, delta[4] as f32, delta[5] as f32);
    let r = Mat4::from_quat(glam::Quat::from_scaled_axis(omega));
    Mat4::from_translation(c + v) * r * Mat4::from_translation(-c) * *t
}

/// Solves (H + lambda diag(H) + ridge) x = -g by Gaussian elimination with partial pivoting.
pub fn damped_step(eq: &NormalEquations, lambda: f64) -> Option<[f64; 6]> {
    let mut a = eq.h;
    let mut b = eq.g.map(|g| -g);
    for (i, row) in a.iter_mut().enumerate() {
        row[i] += lambda * row[i] + 1e-9;
    }
    for col in 0..6 {
        let pivot = (col..6).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[pivot][col].abs() < 1e-15 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        let (pivot_row, pivot_b) = (a[col], b[col]);
        for row in col + 1..6 {
            let f = a[row][col] / pivot_row[col];
            for (x, p) in a[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *x -= f * p;
            }
            b[row] -= f * pivot_b;
        }
    }
    let mut x = [0.0; 6];
    for row in (0..6).rev() {
        let s: f64 = (row + 1..6).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}
