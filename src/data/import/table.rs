//! The world frame of an imported capture: the table plane found in the capture's sparse
//! points (RANSAC, then a least-squares refit), turned to z = 0 with +Z towards the cameras,
//! the origin under the point the cameras look at, and metres by a given scale.

use std::path::Path;

use glam::{Mat3, Mat4, Quat, Vec3};

use crate::data::DataError;
use crate::rng::Rng;

/// A plane n . p = d with unit normal n.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: Vec3,
    pub d: f32,
}

impl Plane {
    /// The plane A x + B y + C z = D, normalised; `None` without a finite non-zero normal.
    pub fn from_coefficients([a, b, c, d]: [f32; 4]) -> Option<Self> {
        let n = Vec3::new(a, b, c);
        let len = n.length();
        (len.is_finite() && len > 0.0 && d.is_finite()).then(|| Self {
            normal: n / len,
            d: d / len,
        })
    }

    pub fn distance(&self, p: Vec3) -> f32 {
        self.normal.dot(p) - self.d
    }
}

/// The vertices of a PLY file (ASCII or binary little-endian; `x`, `y`, `z` as float or
/// double; other properties skipped), such as nerfstudio's `sparse_pc.ply`.
pub fn read_ply_points(path: &Path) -> Result<Vec<Vec3>, DataError> {
    let bytes = std::fs::read(path)
        .map_err(|e| DataError::new(path, "(file)", format!("cannot read: {e}")))?;
    let bad = |field: &str, msg: String| DataError::new(path, field, msg);
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| bad("(header)", "no `end_header`: not a PLY file".into()))?;
    let header = std::str::from_utf8(&bytes[..end])
        .map_err(|_| bad("(header)", "the header is not text".into()))?;
    // the body starts after the header's last line break
    let body = bytes[end..]
        .iter()
        .position(|&b| b == b'\n')
        .map_or(bytes.len(), |k| end + k + 1);
    let mut format = "";
    let mut vertices = 0usize;
    let mut in_vertex = false;
    let mut props: Vec<(String, usize)> = Vec::new(); // (name, byte size) of vertex properties
    for line in header.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", f, ..] => format = f,
            ["element", "vertex", n] => {
                vertices = n
                    .parse()
                    .map_err(|_| bad("element vertex", format!("`{n}` is not a count")))?;
                in_vertex = true;
            }
            ["element", ..] => in_vertex = false,
            ["property", "list", ..] if in_vertex => {
                return Err(bad("property", "list properties on vertices".into()));
            }
            ["property", ty, name] if in_vertex => {
                let size = match *ty {
                    "char" | "uchar" | "int8" | "uint8" => 1,
                    "short" | "ushort" | "int16" | "uint16" => 2,
                    "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
                    "double" | "float64" => 8,
                    other => return Err(bad("property", format!("unknown type `{other}`"))),
                };
                props.push((format!("{ty} {name}"), size));
            }
            _ => {}
        }
    }
    let find = |axis: &str| {
        props
            .iter()
            .position(|(p, _)| p.ends_with(&format!(" {axis}")))
            .ok_or_else(|| bad("property", format!("vertices have no `{axis}`")))
    };
    let axes = [find("x")?, find("y")?, find("z")?];
    // a vertex takes at least two bytes of the file: a count beyond that is a bad header
    if vertices > bytes.len() {
        return Err(bad(
            "element vertex",
            format!("{vertices} vertices in a {}-byte file", bytes.len()),
        ));
    }
    let mut points = Vec::with_capacity(vertices);
    match format {
        "ascii" => {
            let text = std::str::from_utf8(&bytes[body..])
                .map_err(|_| bad("(body)", "ASCII body is not text".into()))?;
            for (i, line) in text.lines().take(vertices).enumerate() {
                let words: Vec<&str> = line.split_whitespace().collect();
                let value = |k: usize| -> Result<f32, DataError> {
                    words
                        .get(axes[k])
                        .and_then(|w| w.parse().ok())
                        .ok_or_else(|| bad(&format!("vertex {i}"), format!("`{line}`: no number")))
                };
                points.push(Vec3::new(value(0)?, value(1)?, value(2)?));
            }
        }
        "binary_little_endian" => {
            let stride: usize = props.iter().map(|p| p.1).sum();
            let offset = |k: usize| props[..axes[k]].iter().map(|p| p.1).sum::<usize>();
            let read = |at: usize, k: usize| -> f32 {
                let o = at + offset(k);
                match props[axes[k]].1 {
                    8 => f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap()) as f32,
                    _ => f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()),
                }
            };
            if vertices
                .checked_mul(stride)
                .is_none_or(|n| bytes.len() < body + n)
            {
                return Err(bad("(body)", format!("too short for {vertices} vertices")));
            }
            for i in 0..vertices {
                let at = body + i * stride;
                points.push(Vec3::new(read(at, 0), read(at, 1), read(at, 2)));
            }
        }
        other => {
            return Err(bad(
                "format",
                format!("`{other}`: ascii or binary_little_endian only"),
            ));
        }
    }
    if points.len() < vertices {
        return Err(bad(
            "(body)",
            format!("{} of {vertices} vertices", points.len()),
        ));
    }
    points.retain(|p| p.is_finite());
    Ok(points)
}

/// The plane most points lie on (RANSAC over 1,000 seeded triples, inliers within
/// `tolerance`), refitted to its inliers by least squares, with the normal turned towards
/// `viewpoint`. `None` with fewer than 3 points or no plane holding a tenth of them.
pub fn dominant_plane(points: &[Vec3], tolerance: f32, viewpoint: Vec3) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = Rng::new(0x7ab1e);
    let n = points.len() as u32;
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..1000 {
        let [a, b, c] = [0; 3].map(|_| points[rng.below(n) as usize]);
        let normal = (b - a).cross(c - a);
        if normal.length_squared() < 1e-20 {
            continue;
        }
        let normal = normal.normalize();
        let plane = Plane {
            normal,
            d: normal.dot(a),
        };
        let count = points
            .iter()
            .filter(|p| plane.distance(**p).abs() <= tolerance)
            .count();
        if best.is_none_or(|(c, _)| count > c) {
            best = Some((count, plane));
        }
    }
    let (count, plane) = best?;
    if count * 10 < points.len() {
        return None;
    }
    // refitted twice, the second time to the points within a quarter of the tolerance, so
    // that the feet of objects inside the tolerance do not tilt it
    let mut refit = plane;
    for band in [tolerance, 0.25 * tolerance] {
        let inliers: Vec<Vec3> = points
            .iter()
            .copied()
            .filter(|p| refit.distance(*p).abs() <= band)
            .collect();
        refit = least_squares_plane(&inliers).unwrap_or(refit);
    }
    if refit.distance(viewpoint) < 0.0 {
        refit = Plane {
            normal: -refit.normal,
            d: -refit.d,
        };
    }
    Some(refit)
}

/// The plane through the centroid whose normal is the covariance's least eigenvector
/// (Jacobi rotations on the 3 x 3 symmetric matrix).
fn least_squares_plane(points: &[Vec3]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let c = points.iter().copied().sum::<Vec3>() / points.len() as f32;
    let mut a = [[0f64; 3]; 3];
    for p in points {
        let q = (*p - c).as_dvec3().to_array();
        for (i, row) in a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v += q[i] * q[j];
            }
        }
    }
    let mut vectors = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0f64]];
    for _ in 0..50 {
        let (mut p, mut q, mut largest) = (0, 1, 0.0);
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            if a[i][j].abs() > largest {
                (p, q, largest) = (i, j, a[i][j].abs());
            }
        }
        if largest < 1e-15 {
            break;
        }
        let theta = 0.5 * (2.0 * a[p][q]).atan2(a[q][q] - a[p][p]);
        let (s, co) = theta.sin_cos();
        for row in a.iter_mut() {
            let (akp, akq) = (row[p], row[q]);
            row[p] = co * akp - s * akq;
            row[q] = s * akp + co * akq;
        }
        let (rp, rq) = (a[p], a[q]);
        a[p] = std::array::from_fn(|k| co * rp[k] - s * rq[k]);
        a[q] = std::array::from_fn(|k| s * rp[k] + co * rq[k]);
        for v in vectors.iter_mut() {
            let (vp, vq) = (v[p], v[q]);
            v[p] = co * vp - s * vq;
            v[q] = s * vp + co * vq;
        }
    }
    let least = (0..3).min_by(|&i, &j| a[i][i].total_cmp(&a[j][j]))?;
    let normal = Vec3::from_array(std::array::from_fn(|k| vectors[k][least] as f32));
    let normal = normal.try_normalize()?;
    Some(Plane {
        normal,
        d: normal.dot(c),
    })
}

/// The point nearest to every camera's optical axis in the least-squares sense (where an
/// orbit of cameras looks); `None` when the axes are (nearly) parallel.
pub fn look_at_point(world_from_cameras: &[Mat4]) -> Option<Vec3> {
    let mut a = Mat3::ZERO;
    let mut b = Vec3::ZERO;
    for m in world_from_cameras {
        let origin = m.w_axis.truncate();
        let axis = -m.z_axis.truncate().normalize();
        // (I - a a^T) projects onto the plane across the axis
        let p = Mat3::IDENTITY - Mat3::from_cols(axis * axis.x, axis * axis.y, axis * axis.z);
        a += p;
        b += p * origin;
    }
    (a.determinant().abs() > 1e-6).then(|| a.inverse() * b)
}

/// The similarity that takes capture coordinates to the world frame: the table `plane` to
/// z = 0 by the smallest rotation, +Z along its normal, the origin under `look_at`, then
/// `scale` metres per capture unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Levelling {
    pub rotation: Quat,
    /// Applied after the rotation, in capture units.
    pub translation: Vec3,
    pub scale: f32,
}

impl Levelling {
    pub fn new(plane: &Plane, look_at: Vec3, scale: f32) -> Self {
        let rotation = Quat::from_rotation_arc(plane.normal, Vec3::Z);
        let on_plane = plane.normal * plane.d;
        let centre = rotation * (look_at - on_plane);
        let translation = -(rotation * on_plane) - Vec3::new(centre.x, centre.y, 0.0);
        Self {
            rotation,
            translation,
            scale,
        }
    }

    pub fn point(&self, p: Vec3) -> Vec3 {
        (self.rotation * p + self.translation) * self.scale
    }

    /// A camera-to-world pose in the new frame (still rigid: the scale moves its origin only).
    pub fn pose(&self, world_from_camera: &Mat4) -> Mat4 {
        let (_, r, t) = world_from_camera.to_scale_rotation_translation();
        Mat4::from_rotation_translation(self.rotation * r, self.point(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_under_clutter_is_found_and_levelled() {
        // a tilted, shifted, scaled table with a box of points on it
        let tilt = Quat::from_axis_angle(Vec3::new(1.0, 0.3, 0.0).normalize(), 0.4);
        let capture = |p: Vec3| (tilt * p + Vec3::new(0.3, -0.2, 1.0)) / 0.4;
        let mut rng = Rng::new(5);
        let mut points = Vec::new();
        for _ in 0..600 {
            let (x, y) = (rng.f32() - 0.5, rng.f32() - 0.5);
            points.push(capture(Vec3::new(x, y, 0.0)));
        }
        for _ in 0..300 {
            let p = Vec3::new(rng.f32(), rng.f32(), rng.f32()) * 0.1;
            points.push(capture(p + Vec3::new(0.05, 0.0, 0.0)));
        }
        let camera = capture(Vec3::new(0.0, 0.0, 0.8));
        let plane = dominant_plane(&points, 0.01, camera).unwrap();
        assert!((plane.normal - tilt * Vec3::Z).length() < 1e-3, "{plane:?}");
        let looks = capture(Vec3::new(0.1, -0.05, 0.15));
        let level = Levelling::new(&plane, looks, 0.4);
        let back = level.point(capture(Vec3::new(0.2, 0.1, 0.0)));
        assert!(back.z.abs() < 1e-3, "on the table: {back}");
        let origin = level.point(looks);
        assert!(origin.truncate().length() < 1e-3 && (origin.z - 0.15).abs() < 1e-3);
        // distances come out in metres
        let (a, b) = (Vec3::ZERO, Vec3::new(0.3, 0.0, 0.0));
        let d = (level.point(capture(a)) - level.point(capture(b))).length();
        assert!((d - 0.3).abs() < 1e-4, "{d}");
        assert!(dominant_plane(&points[..2], 0.01, camera).is_none());
    }

    #[test]
    fn cameras_of_an_orbit_look_at_its_centre() {
        let target = Vec3::new(0.1, 0.2, 0.15);
        let poses: Vec<Mat4> = (0..8)
            .map(|k| {
                let a = k as f32 * 0.8;
                let eye = target + Vec3::new(a.cos() * 0.5, a.sin() * 0.5, 0.4);
                let back = (eye - target).normalize(); // the camera looks along -Z
                let right = Vec3::Z.cross(back).normalize();
                let up = back.cross(right);
                Mat4::from_cols(
                    right.extend(0.0),
                    up.extend(0.0),
                    back.extend(0.0),
                    eye.extend(1.0),
                )
            })
            .collect();
        let p = look_at_point(&poses).unwrap();
        assert!((p - target).length() < 1e-4, "{p}");
        assert!(look_at_point(&poses[..1]).is_none());
        // a pose stays rigid through the levelling
        let level = Levelling::new(
            &Plane {
                normal: Vec3::Z,
                d: 0.0,
            },
            target,
            2.0,
        );
        let m = level.pose(&poses[0]);
        let r = Mat3::from_mat4(m);
        assert!((r.determinant() - 1.0).abs() < 1e-4);
        let eye = poses[0].w_axis.truncate();
        assert!((m.w_axis.truncate() - level.point(eye)).length() < 1e-5);
    }

    #[test]
    fn ply_points_read_in_both_encodings() {
        let dir = tempfile::tempdir().unwrap();
        let ascii = dir.path().join("a.ply");
        std::fs::write(
            &ascii,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
             property float z\nproperty uchar red\nend_header\n1 2 3 255\n-1 0.5 0 7\n",
        )
        .unwrap();
        let p = read_ply_points(&ascii).unwrap();
        assert_eq!(p, vec![Vec3::new(1.0, 2.0, 3.0), Vec3::new(-1.0, 0.5, 0.0)]);
        let binary = dir.path().join("b.ply");
        let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\n\
            property double x\nproperty double y\nproperty double z\nproperty uchar red\nend_header\n"
            .to_vec();
        for v in [0.5f64, -2.0, 4.0] {
            bytes.extend(v.to_le_bytes());
        }
        bytes.push(9);
        std::fs::write(&binary, &bytes).unwrap();
        assert_eq!(
            read_ply_points(&binary).unwrap(),
            vec![Vec3::new(0.5, -2.0, 4.0)]
        );
        std::fs::write(&binary, &bytes[..bytes.len() - 5]).unwrap();
        let err = read_ply_points(&binary).unwrap_err().to_string();
        assert!(err.contains("too short"), "{err}");
        // a vertex count that no file of this size holds, in either encoding
        for format in ["ascii", "binary_little_endian"] {
            let huge = format!(
                "ply\nformat {format} 1.0\nelement vertex 9223372036854775807\n\
                 property float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n"
            );
            std::fs::write(&binary, huge).unwrap();
            let err = read_ply_points(&binary).unwrap_err().to_string();
            assert!(err.contains("element vertex"), "{err}");
        }
    }
}
