//! The CPU ground-truth renderer: a BVH (obvhs) over every triangle of the scene and the table,
//! one ray per pixel (rayon over rows). Produces RGB, planar z-depth, camera-frame normals,
//! object ids and part ids.

use std::time::Duration;

use glam::{Mat3, Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::builder::build_bvh2_from_tris;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use rayon::prelude::*;

use super::scene::Scene;
use crate::base::camera::Camera;

/// Light direction (towards the light) for the simple Lambert shading.
const LIGHT_DIR: Vec3 = Vec3::new(0.35, 0.25, 0.9);
const BACKGROUND: [u8; 3] = [235, 238, 242];

/// What a ray hit: 0 = table.
#[derive(Debug, Clone, Copy)]
struct Owner {
    object: u16,
    /// Scene-wide part label (1-based), 0 for the table.
    part: u16,
    color: Vec3,
}

/// One rendered view. Pixels are row-major from the top-left.
#[derive(Debug, Clone)]
pub struct ViewRender {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[u8; 3]>,
    /// Planar depth (metres along the camera's -Z); 0 where nothing was hit.
    pub depth: Vec<f32>,
    /// Unit normals in the camera frame, facing the camera; zero where nothing was hit.
    pub normal: Vec<Vec3>,
    /// Ground-truth object id; 0 for the table and background.
    pub object: Vec<u16>,
    /// Scene-wide part label (see `Renderer::part_owner`); 0 for the table and background.
    pub part: Vec<u16>,
    /// True where the ray hit anything, the table included.
    pub hit: Vec<bool>,
}

pub struct Renderer {
    bvh: Bvh2,
    triangles: Vec<Triangle>,
    owners: Vec<Owner>,
    /// Object id of each scene-wide part label (index = label - 1).
    part_objects: Vec<u16>,
}

impl Renderer {
    pub fn new(scene: &Scene) -> Self {
        let mut triangles = Vec::new();
        let mut owners = Vec::new();
        let mut part_objects = Vec::new();
        let [sx, sy] = scene.file.table.size.map(|s| 0.5 * s);
        let corners = [
            Vec3A::new(-sx, -sy, 0.0),
            Vec3A::new(sx, -sy, 0.0),
            Vec3A::new(sx, sy, 0.0),
            Vec3A::new(-sx, sy, 0.0),
        ];
        let table = Owner {
            object: 0,
            part: 0,
            color: Vec3::from(scene.file.table.color),
        };
        for [a, b, c] in [[0, 1, 2], [0, 2, 3]] {
            triangles.push(Triangle {
                v0: corners[a],
                v1: corners[b],
                v2: corners[c],
            });
            owners.push(table);
        }
        for obj in &scene.objects {
            let first_label = part_objects.len() as u16 + 1;
            part_objects.extend(std::iter::repeat_n(obj.spec.id, obj.part_names.len()));
            for (t, tri) in obj.mesh.triangles.iter().enumerate() {
                let [a, b, c] = tri.map(|i| Vec3A::from(obj.mesh.positions[i as usize]));
                triangles.push(Triangle {
                    v0: a,
                    v1: b,
                    v2: c,
                });
                let color =
                    Vec3::from(obj.spec.color) * if obj.mesh.part[t] > 0 { 0.75 } else { 1.0 };
                owners.push(Owner {
                    object: obj.spec.id,
                    part: first_label + obj.mesh.part[t],
                    color,
                });
            }
        }
        let bvh = build_bvh2_from_tris(
            &triangles,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        Self {
            bvh,
            triangles,
            owners,
            part_objects,
        }
    }

    /// The object id that owns scene-wide part label `part` (>= 1).
    pub fn part_owner(&self, part: u16) -> Option<u16> {
        self.part_objects
            .get(part.checked_sub(1)? as usize)
            .copied()
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    pub fn render(&self, camera: &Camera) -> ViewRender {
        let (w, h) = (camera.intrinsics.w, camera.intrinsics.h);
        let camera_from_world = Mat3::from_mat4(camera.world_from_camera).transpose();
        let light = LIGHT_DIR.normalize();
        let rows: Vec<Vec<Pixel>> = (0..h)
            .into_par_iter()
            .map(|y| {
                (0..w)
                    .map(|x| self.shade(camera, camera_from_world, light, x, y))
                    .collect()
            })
            .collect();
        let n = (w * h) as usize;
        let mut view = ViewRender {
            width: w,
            height: h,
            rgb: Vec::with_capacity(n),
            depth: Vec::with_capacity(n),
            normal: Vec::with_capacity(n),
            object: Vec::with_capacity(n),
            part: Vec::with_capacity(n),
            hit: Vec::with_capacity(n),
        };
        for p in rows.into_iter().flatten() {
            view.rgb.push(p.rgb);
            view.depth.push(p.depth);
            view.normal.push(p.normal);
            view.object.push(p.object);
            view.part.push(p.part);
            view.hit.push(p.hit);
        }
        view
    }

    /// Casts one ray; returns (distance, triangle index).
    pub fn cast(&self, origin: Vec3, dir: Vec3) -> Option<(f32, usize)> {
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), 0.0, f32::INFINITY);
        let mut hit = RayHit::none();
        self.bvh
            .ray_traverse(ray, &mut hit, |r, id| {
                self.triangles[self.bvh.primitive_indices[id] as usize].intersect(r)
            })
            .then(|| {
                (
                    hit.t,
                    self.bvh.primitive_indices[hit.primitive_id as usize] as usize,
                )
            })
    }

    fn shade(
        &self,
        camera: &Camera,
        camera_from_world: Mat3,
        light: Vec3,
        x: u32,
        y: u32,
    ) -> Pixel {
        let (origin, dir) = camera.pixel_ray(x, y);
        let Some((t, tri)) = self.cast(origin, dir) else {
            return Pixel {
                rgb: BACKGROUND,
                depth: 0.0,
                normal: Vec3::ZERO,
                object: 0,
                part: 0,
                hit: false,
            };
        };
        let mut n = Vec3::from(self.triangles[tri].compute_normal()).normalize_or_zero();
        if n.dot(dir) > 0.0 {
            n = -n; // meshes need not be consistently wound: face the camera
        }
        let owner = self.owners[tri];
        let lambert = 0.35 + 0.65 * n.dot(light).max(0.0);
        let rgb = (owner.color * lambert * 255.0).clamp(Vec3::ZERO, Vec3::splat(255.0));
        let p_cam = camera_from_world * (dir * t);
        Pixel {
            rgb: [rgb.x as u8, rgb.y as u8, rgb.z as u8],
            depth: -p_cam.z,
            normal: (camera_from_world * n).normalize(),
            object: owner.object,
            part: owner.part,
            hit: true,
        }
    }
}

struct Pixel {
    rgb: [u8; 3],
    depth: f32,
    normal: Vec3,
    object: u16,
    part: u16,
    hit: bool,
}
