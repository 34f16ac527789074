//! Surface points of a trained field, for the clustering stage and for point-cloud tools:
//! voxels whose density is above a threshold with at least one of their 6 neighbours below it
//! (the shell of each object), each with its normal and the three feature vectors.
//!
//! Written as `RUN/points.ply` (binary little-endian PLY: x y z nx ny nz, then f_coarse_0..,
//! f_mid_0.., f_fine_0..) and `RUN/points.safetensors` (`positions` [N, 3], `normals` [N, 3],
//! `features` [N, 3, D], `voxels` [N] as U32 voxel indices).

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;
use serde_json::json;

use super::feature_step::FeatureField;
use super::geometry_step::GeometryField;
use super::io::FieldFileError;
use super::ray::softplus;

/// Surface points with their attributes (features empty when the fit had none).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurfacePoints {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// `dim` values per level per point: point-major, then level, then channel.
    pub features: Vec<f32>,
    pub dim: usize,
    pub voxels: Vec<u32>,
}

/// Default surface threshold: alpha over one voxel length of 0.5.
pub const DEFAULT_ALPHA: f32 = 0.5;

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
    let solid: Vec<bool> = field
        .density()
        .iter()
        .map(|&d| 1.0 - (-softplus(d + shift)).exp() >= alpha)
        .collect();
    let mut out = SurfacePoints {
        dim: features.map_or(0, |f| f.dim),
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
                out.positions
                    .push(g.min() + Vec3::new(x as f32, y as f32, z as f32) * g.voxel_size);
                out.normals.push(decoded.normalize_or_zero());
                out.voxels.push(v as u32);
                if let Some(f) = features {
                    out.features.extend(
                        (0..3)
                            .flat_map(|l| (0..f.dim).map(move |c| f.index(v, l, c)))
                            .map(|i| f.values[i]),
                    );
                }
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
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(fail)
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
    let mut header = BTreeMap::new();
    let mut offset = 0;
    for (name, dtype, shape, data) in &tensors {
        header.insert(
            name.to_string(),
            json!({"dtype": dtype, "shape": shape, "data_offsets": [offset, offset + data.len()]}),
        );
        offset += data.len();
    }
    header.insert(
        "__metadata__".into(),
        json!({"format": "ingrid points v1", "units": "metres"}),
    );
    let mut text = serde_json::to_string(&header).unwrap_or_default();
    while text.len() % 8 != 0 {
        text.push(' ');
    }
    let mut bytes = (text.len() as u64).to_le_bytes().to_vec();
    bytes.extend(text.into_bytes());
    tensors.iter().for_each(|t| bytes.extend(&t.3));
    write_atomic(path, &bytes)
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
        for (p, n) in points.positions.iter().zip(&points.normals) {
            let r = p.distance(centre);
            assert!(
                (0.024..0.031).contains(&r),
                "point at radius {r} is not on the shell"
            );
            assert!(n.dot((*p - centre).normalize()) > 0.95, "normal {n} at {p}");
        }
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
        write_safetensors(&dir.path().join("points.safetensors"), &points).unwrap();
    }
}
