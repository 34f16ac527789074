//! Pinhole cameras in nerfstudio's (OpenGL) convention: +X right, +Y up, looking along -Z;
//! `world_from_camera` maps camera coordinates to world coordinates (metres, +Z up).
//! Pixel (0, 0) is the top-left corner of the image; pixel centres sit at +0.5.

use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fl_x: f32,
    pub fl_y: f32,
    pub cx: f32,
    pub cy: f32,
    pub w: u32,
    pub h: u32,
}

impl Intrinsics {
    /// Square pixels, principal point at the centre, horizontal field of view `fov_deg`.
    pub fn from_fov(w: u32, h: u32, fov_deg: f32) -> Self {
        let f = 0.5 * w as f32 / (0.5 * fov_deg.to_radians()).tan();
        Self {
            fl_x: f,
            fl_y: f,
            cx: 0.5 * w as f32,
            cy: 0.5 * h as f32,
            w,
            h,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    pub world_from_camera: Mat4,
}

impl Camera {
    /// A camera at `eye` looking at `target` with world +Z up.
    pub fn look_at(intrinsics: Intrinsics, eye: Vec3, target: Vec3) -> Self {
        let back = (eye - target).normalize(); // camera +Z points away from the target
        let up_hint = if back.cross(Vec3::Z).length() < 1e-6 {
            Vec3::Y
        } else {
            Vec3::Z
        };
        let right = up_hint.cross(back).normalize();
        let up = back.cross(right);
        let world_from_camera = Mat4::from_cols(
            right.extend(0.0),
            up.extend(0.0),
            back.extend(0.0),
            eye.extend(1.0),
        );
        Self {
            intrinsics,
            world_from_camera,
        }
    }

    pub fn eye(&self) -> Vec3 {
        self.world_from_camera.w_axis.truncate()
    }

    /// Direction of pixel (u, v) (continuous coordinates) in the camera frame, z = -1.
    pub fn camera_dir(&self, u: f32, v: f32) -> Vec3 {
        let k = &self.intrinsics;
        Vec3::new((u - k.cx) / k.fl_x, -(v - k.cy) / k.fl_y, -1.0)
    }

    /// The world ray (origin, unit direction) through the centre of pixel (x, y).
    pub fn pixel_ray(&self, x: u32, y: u32) -> (Vec3, Vec3) {
        let d = self.camera_dir(x as f32 + 0.5, y as f32 + 0.5);
        (
            self.eye(),
            self.world_from_camera.transform_vector3(d).normalize(),
        )
    }

    /// Projects a world point to continuous pixel coordinates and its planar depth (> 0 in front).
    pub fn project(&self, p: Vec3) -> (f32, f32, f32) {
        let q = self.world_from_camera.inverse().transform_point3(p);
        let k = &self.intrinsics;
        let depth = -q.z;
        (
            k.cx + k.fl_x * q.x / depth,
            k.cy - k.fl_y * q.y / depth,
            depth,
        )
    }
}

/// Camera placement for synthetic datasets (the paper's rigs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigSettings {
    pub size: u32,
    pub fov_deg: f32,
    /// Distance from the target, metres.
    pub radius: f32,
    pub target: Vec3,
    pub train_views: u32,
    pub train_elevation_deg: f32,
    pub eval_views: u32,
}

impl RigSettings {
    /// 50 training views on the 45-degree circle, 33 evaluation views at 30/45/60 degrees,
    /// 256 x 256, looking at the workspace centre.
    pub fn around(workspace_min: Vec3, workspace_max: Vec3) -> Self {
        Self {
            size: 256,
            fov_deg: 50.0,
            radius: 0.6,
            target: 0.5 * (workspace_min + workspace_max),
            train_views: 50,
            train_elevation_deg: 45.0,
            eval_views: 33,
        }
    }

    fn camera(&self, azimuth_deg: f32, elevation_deg: f32) -> Camera {
        let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        let eye = self.target
            + self.radius * Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        Camera::look_at(
            Intrinsics::from_fov(self.size, self.size, self.fov_deg),
            eye,
            self.target,
        )
    }

    /// Training views evenly spaced in azimuth on one elevation circle.
    pub fn train_cameras(&self) -> Vec<Camera> {
        let n = self.train_views.max(1);
        (0..n)
            .map(|i| self.camera(360.0 * i as f32 / n as f32, self.train_elevation_deg))
            .collect()
    }

    /// Evaluation views split over elevations 30, 45 and 60 degrees; on the training circle
    /// they sit half-way between training azimuths, elsewhere at azimuths offset per ring.
    pub fn eval_cameras(&self) -> Vec<Camera> {
        let train_step = 360.0 / self.train_views.max(1) as f32;
        let rings = [30.0f32, 45.0, 60.0];
        let mut out = Vec::new();
        for (r, elevation) in rings.iter().enumerate() {
            let n = self.eval_views / 3 + u32::from((r as u32) < self.eval_views % 3);
            for j in 0..n {
                let azimuth = if (*elevation - self.train_elevation_deg).abs() < 1e-3 {
                    let k = (j as f32 * self.train_views as f32 / n as f32).round();
                    k * train_step + 0.5 * train_step
                } else {
                    360.0 * j as f32 / n as f32 + 10.0 * (r as f32 + 1.0)
                };
                out.push(self.camera(azimuth, *elevation));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat3;

    #[test]
    fn look_at_is_rigid_and_projects_the_target_to_the_centre() {
        let k = Intrinsics::from_fov(64, 48, 60.0);
        let cam = Camera::look_at(k, Vec3::new(0.5, -0.3, 0.6), Vec3::new(0.0, 0.0, 0.1));
        let r = Mat3::from_mat4(cam.world_from_camera);
        assert!((r.transpose() * r - Mat3::IDENTITY).abs_diff_eq(Mat3::ZERO, 1e-5));
        assert!((r.determinant() - 1.0).abs() < 1e-5);
        let (u, v, depth) = cam.project(Vec3::new(0.0, 0.0, 0.1));
        assert!((u - 32.0).abs() < 1e-3 && (v - 24.0).abs() < 1e-3 && depth > 0.0);
        // camera +Y is up: a point above the target projects above the centre (smaller v)
        assert!(cam.project(Vec3::new(0.0, 0.0, 0.2)).1 < 24.0);
        let (o, d) = cam.pixel_ray(10, 40);
        let (u, v, _) = cam.project(o + 0.7 * d);
        assert!((u - 10.5).abs() < 1e-3 && (v - 40.5).abs() < 1e-3);
    }

    #[test]
    fn rigs_have_the_paper_counts_and_eval_views_avoid_train_views() {
        let rig = RigSettings::around(Vec3::new(-0.25, -0.3, 0.0), Vec3::new(0.25, 0.3, 0.3));
        let (train, eval) = (rig.train_cameras(), rig.eval_cameras());
        assert_eq!((train.len(), eval.len()), (50, 33));
        for e in &eval {
            let nearest = train
                .iter()
                .map(|t| t.eye().distance(e.eye()))
                .fold(f32::MAX, f32::min);
            assert!(
                nearest > 0.02,
                "eval view {:?} repeats a train view",
                e.eye()
            );
        }
    }
}
