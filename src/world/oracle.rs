//! Oracle surface points of a scene: its meshes' surfaces voxelised at the field's voxel size,
//! each point with the feature vectors a perfect contrastive field would give it (one random
//! vector per mask label of each level, plus noise). The clustering and tree stages are
//! tested and benchmarked on these without waiting for a fit.

use std::collections::HashMap;

use glam::IVec3;

use super::masks::Groupings;
use super::scene::{Scene, surface_samples};
use crate::field::points::SurfacePoints;
use crate::rng::Rng;

/// Surface points of `scene` on a `voxel` lattice with `dim` feature channels per level and
/// uniform feature noise of amplitude `noise`; also the ground-truth object id of each point.
pub fn oracle_points(
    scene: &Scene,
    voxel: f32,
    dim: usize,
    noise: f32,
    seed: u64,
) -> (SurfacePoints, Vec<u16>) {
    let groups = Groupings::of(scene);
    let mut rng = Rng::new(seed);
    let mut means: HashMap<(usize, u32), Vec<f32>> = HashMap::new();
    let mut seen: HashMap<IVec3, ()> = HashMap::new();
    let mut out = SurfacePoints {
        dim,
        voxel_size: voxel,
        ..Default::default()
    };
    let mut ids = Vec::new();
    for object in &scene.objects {
        let id = object.spec.id;
        let mesh = &object.mesh;
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let one = super::mesh::TriMesh {
                positions: tri.iter().map(|&i| mesh.positions[i as usize]).collect(),
                triangles: vec![[0, 1, 2]],
                part: vec![mesh.part[t]],
            };
            let [a, b, c] = [0, 1, 2].map(|k| one.positions[k]);
            let normal = (b - a).cross(c - a).normalize_or_zero();
            for p in surface_samples(&one, 0.5 * voxel) {
                let cell = (p / voxel).round().as_ivec3();
                if seen.insert(cell, ()).is_some() {
                    continue;
                }
                let labels = [
                    groups.coarse.get(&id).copied().unwrap_or(id) as u32,
                    groups.mid.get(&id).copied().unwrap_or(id) as u32,
                    ((id as u32) << 16) | mesh.part[t] as u32,
                ];
                out.positions.push(cell.as_vec3() * voxel);
                out.normals.push(normal);
                out.voxels.push(out.voxels.len() as u32);
                for (level, &label) in labels.iter().enumerate() {
                    let mean = means.entry((level, label)).or_insert_with(|| {
                        let mut r = Rng::fork(seed, ((level as u64) << 32) | label as u64);
                        (0..dim).map(|_| 2.0 * r.f32() - 1.0).collect()
                    });
                    out.features
                        .extend(mean.iter().map(|m| m + noise * (2.0 * rng.f32() - 1.0)));
                }
                ids.push(id);
            }
        }
    }
    (out, ids)
}
