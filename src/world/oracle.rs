//! Oracle surface points of a scene: its meshes' surfaces voxelised at the field's voxel size,
//! each point with the feature vectors a perfect contrastive field would give it (one random
//! vector per mask label of each level, plus noise). The clustering and tree stages are
//! tested and benchmarked on these without waiting for a fit.

use std::collections::HashMap;

use glam::IVec3;

use super::masks::Groupings;
use super::scene::{Scene, surface_samples};
use crate::field::GeometryField;
use crate::field::grid::GridParams;
use crate::field::points::SurfacePoints;
use crate::rng::Rng;

/// Surface points of `scene` on a `voxel` lattice with `dim` feature channels per level and
/// uniform feature noise of amplitude `noise`; also the ground-truth object id of each point.
/// `voxels` index the grid of `oracle_grid(scene, voxel)`.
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
    let grid = oracle_grid(scene, voxel);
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
                out.voxels
                    .push(grid.nearest_index(cell.as_vec3() * voxel) as u32);
                for (level, &label) in labels.iter().enumerate() {
                    if !means.contains_key(&(level, label)) {
                        let mean = distinct_mean(&means, level, dim, seed, label);
                        means.insert((level, label), mean);
                    }
                    let mean = &means[&(level, label)];
                    out.features
                        .extend(mean.iter().map(|m| m + noise * (2.0 * rng.f32() - 1.0)));
                }
                ids.push(id);
            }
        }
    }
    (out, ids)
}

/// A random mean for a new label of `level` whose direction lies at least 1.2 (unit-vector
/// distance) from the level's other means where 100 tries allow: labels a perfect field
/// would tell apart.
fn distinct_mean(
    means: &HashMap<(usize, u32), Vec<f32>>,
    level: usize,
    dim: usize,
    seed: u64,
    label: u32,
) -> Vec<f32> {
    let unit = |v: &[f32]| {
        let len = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
        v.iter().map(|x| x / len).collect::<Vec<f32>>()
    };
    let mut r = Rng::fork(seed, ((level as u64) << 32) | label as u64);
    let mut best = Vec::new();
    let mut best_gap = -1.0f32;
    for _ in 0..100 {
        let candidate: Vec<f32> = (0..dim).map(|_| 2.0 * r.f32() - 1.0).collect();
        let c = unit(&candidate);
        let gap = means
            .iter()
            .filter(|((l, _), _)| *l == level)
            .map(|(_, m)| {
                unit(m)
                    .iter()
                    .zip(&c)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f32>()
                    .sqrt()
            })
            .fold(f32::INFINITY, f32::min);
        if gap > best_gap {
            (best, best_gap) = (candidate, gap);
        }
        if gap >= 1.2 {
            break;
        }
    }
    best
}

/// The field grid over the scene's workspace at `voxel`.
pub fn oracle_grid(scene: &Scene, voxel: f32) -> GridParams {
    let (min, max) = scene.workspace();
    GridParams::covering(min, max, voxel)
}

/// A density field of the scene: voxels within one voxel of a mesh surface are solid (raw
/// density 10), the rest empty (-10); normals unset. Thin walls stay closed at any voxel size.
pub fn oracle_field(scene: &Scene, voxel: f32) -> GeometryField {
    let grid = oracle_grid(scene, voxel);
    let mut field = GeometryField::new(grid, -10.0);
    let [nx, ny, nz] = grid.dims.map(|d| d as i64);
    for object in &scene.objects {
        for p in surface_samples(&object.mesh, 0.5 * voxel) {
            let q = ((p - grid.min()) / voxel).round().as_ivec3();
            for (dx, dy, dz) in [
                (0, 0, 0),
                (-1, 0, 0),
                (1, 0, 0),
                (0, -1, 0),
                (0, 1, 0),
                (0, 0, -1),
                (0, 0, 1),
            ] {
                let (x, y, z) = (q.x as i64 + dx, q.y as i64 + dy, q.z as i64 + dz);
                if (0..nx).contains(&x) && (0..ny).contains(&y) && (0..nz).contains(&z) {
                    field.values[grid.index(x as u32, y as u32, z as u32)] = 10.0;
                }
            }
        }
    }
    field
}

/// A scene's oracle field and tree with the visibility of a 24-view training circle
/// (64 x 64): what `plan` would see after a perfect fit (the sweep's tests and bench).
pub struct OracleSweep {
    pub scene: Scene,
    pub sweep: crate::action::SweepScene,
    pub tree: crate::tree::Tree,
    /// Ground-truth object id of each surface point.
    pub ids: Vec<u16>,
}

/// Why the oracle sweep could not be built.
#[derive(Debug, thiserror::Error)]
pub enum OracleError {
    #[error(transparent)]
    Scene(#[from] super::scene::SceneError),
    #[error(transparent)]
    Cluster(#[from] crate::cluster::ClusterError),
}

/// `OracleSweep` of the scene file `scene`, occupancy cells of `cell_voxels` voxels.
pub fn oracle_sweep(scene: &std::path::Path, cell_voxels: u32) -> Result<OracleSweep, OracleError> {
    use crate::cluster::{ClusterSettings, cluster_points};
    use crate::tree::{TreeSettings, build_tree};
    use crate::visibility::{mask_to_objects, visibility_cpu};
    use std::sync::atomic::AtomicU32;
    let scene = Scene::load(scene)?;
    let voxel = 0.005;
    let field = oracle_field(&scene, voxel);
    let (ws_min, ws_max) = scene.workspace();
    let rig = crate::base::RigSettings {
        size: 64,
        train_views: 24,
        ..crate::base::RigSettings::around(ws_min, ws_max)
    };
    let rays: Vec<crate::field::GpuRay> = rig
        .train_cameras()
        .iter()
        .flat_map(|c| (0..64 * 64).map(move |p| c.pixel_ray(p % 64, p / 64)))
        .map(|(o, d)| crate::field::GpuRay::new(o, d))
        .collect();
    let march = crate::field::kernels::raymarch::MarchSettings::for_voxel(voxel);
    let acc: Vec<AtomicU32> = (0..field.grid.voxel_count())
        .map(|_| AtomicU32::new(0))
        .collect();
    visibility_cpu(&field.density_grid(), &rays, &march, &acc);
    let raw = acc
        .into_iter()
        .map(|a| f32::from_bits(a.into_inner()))
        .collect();
    let vis = mask_to_objects(&field, march.shift, 0.5, raw);
    let (points, ids) = oracle_points(&scene, voxel, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default())?;
    let tree = build_tree(&points, &levels, &TreeSettings::default());
    let sweep = crate::action::SweepScene::build(
        &field,
        march.shift,
        0.5,
        &vis,
        &points,
        &tree,
        cell_voxels,
    );
    Ok(OracleSweep {
        scene,
        sweep,
        tree,
        ids,
    })
}
