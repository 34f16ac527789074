//! Surface points of a trained field, for the clustering stage and for point-cloud tools:
//! voxels whose density is above a threshold with at least one of their 6 neighbours below it
//! (the shell of each object), each with its normal and the three feature vectors. Each point
//! sits where the interpolated density crosses the threshold along the outward density
//! gradient (`refine_to_surface`), not at its voxel's centre up to a voxel inside the surface;
//! `voxels` keeps the shell voxel it came from.
//!
//! Written as `RUN/points.ply` (binary little-endian PLY: x y z nx ny nz, then f_coarse_0..,
//! f_mid_0.., f_fine_0..) and `RUN/points.safetensors` (`positions` [N, 3], `normals` [N, 3],
//! `features` [N, 3, D], `voxels` [N] as U32 voxel indices).

use std::path::Path;

use glam::Vec3;
use serde_json::json;

use super::FeatureField;
use super::GeometryField;
use super::grid::DenseGrid;
use super::io::{FieldFileError, SafeTensors, write_tensors};
use super::kernels::raymarch::{MarchSettings, raymarch_cpu};
use super::ray::GpuRay;

/// Surface points with their attributes (features empty when the fit had none).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurfacePoints {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// `dim` values per level per point: point-major, then level, then channel.
    pub features: Vec<f32>,
    pub dim: usize,
    pub voxels: Vec<u32>,
    /// Edge of the field's voxels, metres (the points' spacing).
    pub voxel_size: f32,
}

impl SurfacePoints {
    /// Points at `positions` with upward normals, each its own voxel index, no features
    /// (hand-built clouds for tests and tools).
    pub fn bare(positions: Vec<Vec3>, voxel_size: f32) -> Self {
        let n = positions.len();
        Self {
            positions,
            normals: vec![Vec3::Z; n],
            voxels: (0..n as u32).collect(),
            voxel_size,
            ..Default::default()
        }
    }
}

/// Default object threshold (visibility, the sweep, cut and paste): alpha over one voxel
/// length of 0.5.
pub const DEFAULT_ALPHA: f32 = 0.5;

/// The surface points' threshold: alpha 0.9 over one voxel. A 1,000-step fit of noisy masks
/// leaves a voxel or two of fog (alpha 0.3-0.6) on every surface; at 0.9 the points sit under
/// it. On three built-in scenes (mask noise 0.5, 10-degree normals) the perfect-grouping box
/// IoU rose from 0.77 / 0.83 (touching_blocks / mug_behind_box, at 0.5) to 0.86 / 0.87, and
/// stacked_cups reached 0.83 (0.79 at 0.95, 0.58 at 0.98).
pub const POINTS_ALPHA: f32 = 0.9;

/// The shell of the voxels whose alpha over one voxel length is at least `alpha`.
pub fn surface_points(
    field: &GeometryField,
    features: Option<&FeatureField>,
    shift: f32,
    alpha: f32,
) -> SurfacePoints {
    let g = &field.grid;
    let [nx, ny, nz] = g.dims;
    let v_count = g.voxel_count();
    let solid = field.solid(shift, alpha);
    let density = field.density_grid();
    let threshold = raw_density_at_alpha(alpha, shift);
    let mut out = SurfacePoints {
        dim: features.map_or(0, |f| f.dim),
        voxel_size: g.voxel_size,
        ..Default::default()
    };
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let v = g.index(x, y, z);
                if !solid[v] {
                    continue;
                }
                let neighbour_empty = [
                    (-1i64, 0i64, 0i64),
                    (1, 0, 0),
                    (0, -1, 0),
                    (0, 1, 0),
                    (0, 0, -1),
                    (0, 0, 1),
                ]
                .iter()
                .any(|&(dx, dy, dz)| {
                    let (a, b, c) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                    let inside = (0..nx as i64).contains(&a)
                        && (0..ny as i64).contains(&b)
                        && (0..nz as i64).contains(&c);
                    inside && !solid[g.index(a as u32, b as u32, c as u32)]
                });
                if !neighbour_empty {
                    continue;
                }
                let k = Vec3::new(
                    field.values[v_count + 3 * v],
                    field.values[v_count + 3 * v + 1],
                    field.values[v_count + 3 * v + 2],
                );
                let decoded = Vec3::new(sigmoid(k.x), sigmoid(k.y), sigmoid(k.z)) * 2.0 - 1.0;
                let centre = g.min() + Vec3::new(x as f32, y as f32, z as f32) * g.voxel_size;
                out.positions
                    .push(refine_to_surface(&density, centre, threshold));
                out.normals.push(decoded.normalize_or_zero());
                out.voxels.push(v as u32);
            }
        }
    }
    if let Some(f) = features {
        out.features = probe_features(&density, f, shift, &out);
    }
    out
}

/// The raw density whose alpha over one voxel length is `alpha` (the inverse of
/// `1 - exp(-softplus(d + shift))`).
pub fn raw_density_at_alpha(alpha: f32, shift: f32) -> f32 {
    let softplus = -(1.0 - alpha.clamp(1e-6, 1.0 - 1e-6)).ln();
    // softplus^-1(y) = ln(e^y - 1)
    softplus.exp_m1().ln() - shift
}

/// Steps per voxel of the search for the crossing.
const SURFACE_SEARCH_STEPS: u32 = 8;

/// Where the trilinear raw density, walked from `centre` (a voxel at or above `threshold`)
/// along the outward direction (minus its gradient), first falls below `threshold`, within
/// 1.5 voxels; the crossing is linearly interpolated between the two samples around it. A
/// voxel with no gradient or no crossing in reach keeps its centre.
pub fn refine_to_surface(density: &DenseGrid, centre: Vec3, threshold: f32) -> Vec3 {
    let vs = density.params.voxel_size;
    let h = 0.5 * vs;
    let d = |p: Vec3| density.sample(p, 0);
    let gradient = Vec3::new(
        d(centre + Vec3::X * h) - d(centre - Vec3::X * h),
        d(centre + Vec3::Y * h) - d(centre - Vec3::Y * h),
        d(centre + Vec3::Z * h) - d(centre - Vec3::Z * h),
    );
    let out = -gradient.normalize_or_zero();
    let start = d(centre);
    if out == Vec3::ZERO || start < threshold {
        return centre;
    }
    let step = vs / SURFACE_SEARCH_STEPS as f32;
    let mut previous = (0.0, start);
    for k in 1..=(3 * SURFACE_SEARCH_STEPS / 2) {
        let t = k as f32 * step;
        let value = d(centre + out * t);
        if value < threshold {
            let f = (previous.1 - threshold) / (previous.1 - value);
            return centre + out * (previous.0 + f * (t - previous.0));
        }
        previous = (t, value);
    }
    centre
}

/// How far outside the surface the feature probes start, in voxels.
pub const PROBE_VOXELS: f32 = 4.0;

/// Each point's features as the field renders them on a short ray that comes in along the
/// point's normal from `PROBE_VOXELS` outside: the contrastive loss trains rendered features,
/// and single voxels, constrained only through the weighted sums they enter, scatter around
/// them (on stacked_cups the can-versus-rest 1-NN accuracy of raw voxel features is 0.83-0.87).
/// Points whose probe sees no surface keep their voxel's features. `density` is the field's
/// raw density grid.
fn probe_features(
    density: &DenseGrid,
    f: &FeatureField,
    shift: f32,
    p: &SurfacePoints,
) -> Vec<f32> {
    let voxel = density.params.voxel_size;
    let reach = PROBE_VOXELS * voxel;
    let rays: Vec<GpuRay> = p
        .positions
        .iter()
        .zip(&p.normals)
        .map(|(&x, &n)| {
            let n = if n == Vec3::ZERO { Vec3::Z } else { n };
            GpuRay {
                t_max: 2.0 * reach,
                ..GpuRay::new(x + n * reach, -n)
            }
        })
        .collect();
    let march = MarchSettings {
        shift,
        ..MarchSettings::for_voxel(voxel)
    };
    let n = p.positions.len();
    let mut out = vec![0.0f32; n * 3 * f.dim];
    for level in 0..3 {
        let rendered = raymarch_cpu(density, Some(&f.level_grid(level)), &rays, &march);
        for i in 0..n {
            let v = p.voxels[i] as usize;
            let slot = &mut out[(i * 3 + level) * f.dim..(i * 3 + level + 1) * f.dim];
            match &rendered {
                Ok(r) if r.results[i].opacity > 0.5 => {
                    let o = r.results[i].opacity;
                    for (c, x) in slot.iter_mut().enumerate() {
                        *x = r.values[i * f.dim + c] / o;
                    }
                }
                _ => (0..f.dim).for_each(|c| slot[c] = f.values[f.index(v, level, c)]),
            }
        }
    }
    out
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FieldFileError> {
    let fail = |e: std::io::Error| FieldFileError {
        path: path.into(),
        field: "(file)".into(),
        message: e.to_string(),
    };
    crate::atomic::write(path, bytes).map_err(fail)
}

/// Binary little-endian PLY with positions, normals and every feature channel.
pub fn write_ply(path: &Path, p: &SurfacePoints) -> Result<(), FieldFileError> {
    let mut header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment ingrid surface points, metres, world +Z up\nelement vertex {}\n",
        p.positions.len()
    );
    for name in ["x", "y", "z", "nx", "ny", "nz"] {
        header += &format!("property float {name}\n");
    }
    for level in ["coarse", "mid", "fine"] {
        for c in 0..p.dim {
            header += &format!("property float f_{level}_{c}\n");
        }
    }
    header += "end_header\n";
    let mut bytes = header.into_bytes();
    for i in 0..p.positions.len() {
        let row = p.positions[i]
            .to_array()
            .into_iter()
            .chain(p.normals[i].to_array());
        let features = p
            .features
            .get(i * 3 * p.dim..(i + 1) * 3 * p.dim)
            .unwrap_or(&[]);
        bytes.extend(
            row.chain(features.iter().copied())
                .flat_map(f32::to_le_bytes),
        );
    }
    write_atomic(path, &bytes)
}

/// The artifact the clustering stage reads (safetensors; see the module documentation).
pub fn write_safetensors(path: &Path, p: &SurfacePoints) -> Result<(), FieldFileError> {
    let n = p.positions.len();
    let vec3_bytes = |vs: &[glam::Vec3]| -> Vec<u8> {
        vs.iter()
            .flat_map(|v| v.to_array())
            .flat_map(f32::to_le_bytes)
            .collect()
    };
    let mut tensors: Vec<(&str, &str, Vec<usize>, Vec<u8>)> = vec![
        ("positions", "F32", vec![n, 3], vec3_bytes(&p.positions)),
        ("normals", "F32", vec![n, 3], vec3_bytes(&p.normals)),
        (
            "voxels",
            "U32",
            vec![n],
            p.voxels.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ),
    ];
    if p.dim > 0 {
        tensors.push((
            "features",
            "F32",
            vec![n, 3, p.dim],
            p.features.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ));
    }
    write_tensors(
        path,
        &tensors,
        json!({"format": "ingrid points v1", "units": "metres", "voxel_size": p.voxel_size.to_string()}),
    )
}

/// Reads a file written by `write_safetensors`.
pub fn read_safetensors(path: &Path) -> Result<SurfacePoints, FieldFileError> {
    let file = SafeTensors::read(path)?;
    let n = file
        .shape("positions", 0)
        .ok_or_else(|| file.error("positions", "missing"))?;
    let vec3s = |name: &str| -> Result<Vec<Vec3>, FieldFileError> {
        let values = file.f32s(name, 3 * n)?;
        if values.iter().any(|v| !v.is_finite()) {
            return Err(file.error(name, "non-finite value"));
        }
        Ok(values.chunks_exact(3).map(Vec3::from_slice).collect())
    };
    let dim = file.shape("features", 2).unwrap_or(0);
    let voxel_size = file
        .metadata("voxel_size")
        .and_then(|t| t.parse::<f32>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
        .ok_or_else(|| {
            file.error(
                "__metadata__.voxel_size",
                "missing or not a positive number",
            )
        })?;
    let features = if dim > 0 {
        file.f32s("features", n * 3 * dim)?
    } else {
        Vec::new()
    };
    if features.iter().any(|v| !v.is_finite()) {
        return Err(file.error("features", "non-finite value"));
    }
    Ok(SurfacePoints {
        positions: vec3s("positions")?,
        normals: vec3s("normals")?,
        features,
        dim,
        voxels: file.u32s("voxels", n)?,
        voxel_size,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::grid::GridParams;

    #[test]
    fn the_shell_of_a_ball_with_outward_normals() {
        let grid = GridParams::covering(Vec3::ZERO, Vec3::splat(0.1), 0.005);
        let centre = Vec3::splat(0.05);
        let mut field = GeometryField::new(grid, -10.0);
        let v = grid.voxel_count();
        let [nx, ny, nz] = grid.dims;
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let i = grid.index(x, y, z);
                    let p = grid.min() + Vec3::new(x as f32, y as f32, z as f32) * grid.voxel_size;
                    if p.distance(centre) < 0.03 {
                        field.values[i] = 10.0;
                    }
                    // raw normal k with 2 sigmoid(k) - 1 pointing away from the centre
                    let n = (p - centre).normalize_or_zero() * 0.9;
                    for (j, c) in n.to_array().iter().enumerate() {
                        field.values[v + 3 * i + j] = ((1.0 + c) / (1.0 - c)).ln();
                    }
                }
            }
        }
        let features = FeatureField::random(grid, 2, 3);
        let points = surface_points(&field, Some(&features), 0.0, DEFAULT_ALPHA);
        assert!(
            points.positions.len() > 300,
            "{} shell voxels",
            points.positions.len()
        );
        // the density steps from +10 to -10 between voxels, so each point lands half-way
        // between the last voxel inside the ball and the first outside, along the gradient
        let mut radius_sum = 0.0;
        for (p, n) in points.positions.iter().zip(&points.normals) {
            let r = p.distance(centre);
            radius_sum += r;
            assert!(
                (0.027..0.033).contains(&r),
                "point at radius {r} is not on the surface"
            );
            assert!(n.dot((*p - centre).normalize()) > 0.95, "normal {n} at {p}");
        }
        let mean = radius_sum / points.positions.len() as f32;
        assert!((mean - 0.03).abs() < 0.001, "mean radius {mean}");
        assert_eq!(points.features.len(), points.positions.len() * 3 * 2);

        let dir = tempfile::tempdir().unwrap();
        write_ply(&dir.path().join("points.ply"), &points).unwrap();
        let bytes = std::fs::read(dir.path().join("points.ply")).unwrap();
        let end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let header = String::from_utf8_lossy(&bytes[..end]);
        assert!(header.contains(&format!("element vertex {}", points.positions.len())));
        assert_eq!(bytes.len() - end, points.positions.len() * (6 + 6) * 4);
        let path = dir.path().join("points.safetensors");
        write_safetensors(&path, &points).unwrap();
        assert_eq!(read_safetensors(&path).unwrap(), points);
    }

    #[test]
    fn points_of_a_linear_slab_sit_on_its_exact_crossing() {
        // raw density 400 (z0 - z) per metre: the alpha-0.5 threshold (raw 0 at shift 0) is
        // crossed exactly at z0, between grid planes, and trilinear interpolation of a linear
        // field is exact, so the crossing is z0 to float precision
        let grid = GridParams::covering(Vec3::ZERO, Vec3::splat(0.1), 0.005);
        let z0 = 0.0512;
        let mut field = GeometryField::new(grid, -10.0);
        let [nx, ny, nz] = grid.dims;
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let p = grid.min() + Vec3::new(x as f32, y as f32, z as f32) * grid.voxel_size;
                    field.values[grid.index(x, y, z)] = 400.0 * (z0 - p.z);
                }
            }
        }
        assert!(raw_density_at_alpha(DEFAULT_ALPHA, 0.0).abs() < 1e-6);
        let points = surface_points(&field, None, 0.0, DEFAULT_ALPHA);
        let top: Vec<&Vec3> = points
            .positions
            .iter()
            .filter(|p| (0.01..0.09).contains(&p.x) && (0.01..0.09).contains(&p.y))
            .collect();
        assert!(top.len() > 200, "{} interior points", top.len());
        for p in top {
            assert!((p.z - z0).abs() < 1e-4, "point at z {} (surface {z0})", p.z);
        }
        // a shifted density crosses elsewhere: shift 1 moves the threshold to raw -1
        assert!((raw_density_at_alpha(DEFAULT_ALPHA, 1.0) + 1.0).abs() < 1e-6);
    }
}
