//! Triangle meshes: procedural tabletop objects and loaders for glTF/GLB, OBJ and STL files.
//! Object frame: metres, +Z up, the object resting on z = 0, centred on the z axis.

use std::f32::consts::{PI, TAU};
use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// An indexed triangle mesh; `part[t]` is the part index of triangle t (0 = the main body).
#[derive(Debug, Clone, Default)]
pub struct TriMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    pub part: Vec<u16>,
}

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    // `error`, not `source`: the message holds it (see SceneError)
    #[error("{}: cannot read mesh file: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: unknown mesh format `{ext}` (expected .stl, .obj, .gltf or .glb)", path.display())]
    UnknownFormat { path: PathBuf, ext: String },
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("{}: the mesh has no triangles", path.display())]
    NoTriangles { path: PathBuf },
    #[error("procedural {kind}: {message}")]
    BadShape { kind: &'static str, message: String },
}

/// How an object's mesh is made, as written in a scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum MeshSpec {
    /// Hollow cup, open at the top: its inside is concave.
    Cup {
        radius_top: f32,
        radius_bottom: f32,
        height: f32,
        wall: f32,
    },
    /// A cup with a handle (part 1, "handle") on its +x side.
    Mug { radius: f32, height: f32, wall: f32 },
    /// Open bowl with a flat foot.
    Bowl { radius: f32, height: f32, wall: f32 },
    /// Axis-aligned block, faces subdivided so that parts can be cut out of them.
    Box { size: [f32; 3] },
    /// Closed cylinder (a can).
    Cylinder { radius: f32, height: f32 },
    /// Shallow plate with a raised rim.
    Plate { radius: f32, height: f32 },
    /// A mesh file, relative to the scene file. `recenter` puts the bottom centre of its box at
    /// the origin (YCB meshes are not centred).
    File {
        path: String,
        #[serde(default = "one")]
        scale: f32,
        #[serde(default = "yes")]
        recenter: bool,
    },
}

fn one() -> f32 {
    1.0
}
fn yes() -> bool {
    true
}

const SEGMENTS: usize = 48;

impl MeshSpec {
    /// Builds the mesh in the object frame; `scene_dir` resolves file paths.
    pub fn build(&self, scene_dir: &Path) -> Result<TriMesh, MeshError> {
        let positive = |kind: &'static str, values: &[f32]| {
            if values.iter().all(|v| v.is_finite() && *v > 0.0) {
                Ok(())
            } else {
                Err(MeshError::BadShape {
                    kind,
                    message: format!("sizes must be positive, got {values:?}"),
                })
            }
        };
        let mesh = match *self {
            MeshSpec::Cup {
                radius_top,
                radius_bottom,
                height,
                wall,
            } => {
                positive("cup", &[radius_top, radius_bottom, height, wall])?;
                if wall >= radius_bottom.min(radius_top) || wall >= height {
                    return Err(MeshError::BadShape {
                        kind: "cup",
                        message: "wall thicker than the cup".into(),
                    });
                }
                cup(radius_top, radius_bottom, height, wall)
            }
            MeshSpec::Mug {
                radius,
                height,
                wall,
            } => {
                positive("mug", &[radius, height, wall])?;
                if wall >= radius || wall >= height {
                    return Err(MeshError::BadShape {
                        kind: "mug",
                        message: "wall thicker than the mug".into(),
                    });
                }
                mug(radius, height, wall)
            }
            MeshSpec::Bowl {
                radius,
                height,
                wall,
            } => {
                positive("bowl", &[radius, height, wall])?;
                if wall >= height || wall >= radius {
                    return Err(MeshError::BadShape {
                        kind: "bowl",
                        message: "wall thicker than the bowl".into(),
                    });
                }
                bowl(radius, height, wall)
            }
            MeshSpec::Box { size } => {
                positive("box", &size)?;
                block(Vec3::from(size), 8)
            }
            MeshSpec::Cylinder { radius, height } => {
                positive("cylinder", &[radius, height])?;
                revolve(
                    &[(0.0, 0.0), (radius, 0.0), (radius, height), (0.0, height)],
                    SEGMENTS,
                )
            }
            MeshSpec::Plate { radius, height } => {
                positive("plate", &[radius, height])?;
                let t = (0.25 * height).min(0.004);
                let profile = [
                    (0.0, 0.0),
                    (0.6 * radius, 0.0),
                    (radius, height),
                    (radius - 1.5 * t, height),
                    (0.6 * radius - t, t),
                    (0.0, t),
                ];
                revolve(&profile, SEGMENTS)
            }
            MeshSpec::File {
                ref path,
                scale,
                recenter,
            } => {
                let full = scene_dir.join(path);
                let mut mesh = load_mesh_file(&full)?;
                if !(scale.is_finite() && scale > 0.0) {
                    return Err(MeshError::Parse {
                        path: full,
                        message: format!("scale must be positive, got {scale}"),
                    });
                }
                for p in &mut mesh.positions {
                    *p *= scale;
                }
                if recenter {
                    let (lo, hi) = bounds(&mesh.positions);
                    let shift = Vec3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), lo.z);
                    for p in &mut mesh.positions {
                        *p -= shift;
                    }
                }
                mesh
            }
        };
        Ok(mesh)
    }
}

/// Axis-aligned bounds of points.
pub fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

impl TriMesh {
    fn append(&mut self, other: &TriMesh, part: u16) {
        let base = self.positions.len() as u32;
        self.positions.extend(&other.positions);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
        self.part
            .extend(std::iter::repeat_n(part, other.triangles.len()));
    }

    pub fn transformed(&self, world_from_object: Mat4) -> TriMesh {
        TriMesh {
            positions: self
                .positions
                .iter()
                .map(|p| world_from_object.transform_point3(*p))
                .collect(),
            triangles: self.triangles.clone(),
            part: self.part.clone(),
        }
    }

    pub fn centroid(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.triangles[t];
        (self.positions[a as usize] + self.positions[b as usize] + self.positions[c as usize]) / 3.0
    }
}

/// A surface of revolution about +z of the (r, z) polyline `profile`.
pub fn revolve(profile: &[(f32, f32)], segments: usize) -> TriMesh {
    let mut mesh = TriMesh::default();
    for &(r, z) in profile {
        for s in 0..segments {
            let a = TAU * s as f32 / segments as f32;
            mesh.positions.push(Vec3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    for ring in 0..profile.len() - 1 {
        for s in 0..segments {
            let i = |ring: usize, s: usize| (ring * segments + s % segments) as u32;
            let (a, b, c, d) = (
                i(ring, s),
                i(ring, s + 1),
                i(ring + 1, s + 1),
                i(ring + 1, s),
            );
            // Rings of radius 0 collapse to the axis: keep only the non-degenerate triangle.
            if profile[ring].0 > 0.0 {
                mesh.triangles.push([a, b, c]);
            }
            if profile[ring + 1].0 > 0.0 {
                mesh.triangles.push([a, c, d]);
            }
        }
    }
    mesh.part = vec![0; mesh.triangles.len()];
    mesh
}

fn cup(radius_top: f32, radius_bottom: f32, height: f32, wall: f32) -> TriMesh {
    let profile = [
        (0.0, 0.0),
        (radius_bottom, 0.0),
        (radius_top, height),
        (radius_top - wall, height),
        (radius_bottom - wall, wall),
        (0.0, wall),
    ];
    revolve(&profile, SEGMENTS)
}

fn mug(radius: f32, height: f32, wall: f32) -> TriMesh {
    let mut mesh = cup(radius, radius, height, wall);
    // Handle: half a torus in the x-z plane, attached to the outer wall.
    let (major, minor) = (0.3 * height, 0.07 * height);
    let centre = Vec3::new(radius, 0.0, 0.5 * height);
    let (nu, nv) = (16, 10);
    let mut handle = TriMesh::default();
    for i in 0..=nu {
        let u = -0.5 * PI + PI * i as f32 / nu as f32;
        let ring = Vec3::new(u.cos(), 0.0, u.sin());
        for j in 0..nv {
            let v = TAU * j as f32 / nv as f32;
            let p = centre + ring * (major + minor * v.cos()) + Vec3::Y * minor * v.sin();
            handle.positions.push(p - Vec3::X * 0.3 * minor);
        }
    }
    for i in 0..nu as u32 {
        for j in 0..nv as u32 {
            let k = |i: u32, j: u32| i * nv as u32 + j % nv as u32;
            handle
                .triangles
                .push([k(i, j), k(i + 1, j), k(i + 1, j + 1)]);
            handle
                .triangles
                .push([k(i, j), k(i + 1, j + 1), k(i, j + 1)]);
        }
    }
    mesh.append(&handle, 1);
    mesh
}

fn bowl(radius: f32, height: f32, wall: f32) -> TriMesh {
    let foot = 0.45 * radius;
    let arc = |r0: f32, r1: f32, z0: f32, z1: f32, n: usize, reverse: bool| {
        let mut pts: Vec<(f32, f32)> = (0..=n)
            .map(|k| {
                let s = k as f32 / n as f32;
                let a = 0.5 * PI * s;
                (r0 + (r1 - r0) * a.sin(), z0 + (z1 - z0) * (1.0 - a.cos()))
            })
            .collect();
        if reverse {
            pts.reverse();
        }
        pts
    };
    let mut profile = vec![(0.0, 0.0)];
    profile.extend(arc(foot, radius, 0.0, height, 12, false));
    profile.extend(arc(foot - wall, radius - wall, wall, height, 12, true));
    profile.push((0.0, wall));
    revolve(&profile, SEGMENTS)
}

/// A box of `size`, resting on z = 0, each face an n x n grid of quads.
fn block(size: Vec3, n: u32) -> TriMesh {
    let mut mesh = TriMesh::default();
    let h = 0.5 * size;
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let (u_axis, v_axis) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = mesh.positions.len() as u32;
            for i in 0..=n {
                for j in 0..=n {
                    let mut p = Vec3::ZERO;
                    p[axis] = sign * h[axis];
                    p[u_axis] = -h[u_axis] + size[u_axis] * i as f32 / n as f32;
                    p[v_axis] = -h[v_axis] + size[v_axis] * j as f32 / n as f32;
                    mesh.positions.push(p + Vec3::Z * h.z);
                }
            }
            for i in 0..n {
                for j in 0..n {
                    let k = |i: u32, j: u32| base + i * (n + 1) + j;
                    let (a, b, c, d) = (k(i, j), k(i + 1, j), k(i + 1, j + 1), k(i, j + 1));
                    if sign > 0.0 {
                        mesh.triangles.extend([[a, b, c], [a, c, d]]);
                    } else {
                        mesh.triangles.extend([[a, c, b], [a, d, c]]);
                    }
                }
            }
        }
    }
    mesh.part = vec![0; mesh.triangles.len()];
    mesh
}

/// Loads a mesh file by extension: .stl (binary or ASCII), .obj, .gltf/.glb.
pub fn load_mesh_file(path: &Path) -> Result<TriMesh, MeshError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mesh = match ext.as_str() {
        "stl" => parse_stl(path, &read(path)?)?,
        "obj" => parse_obj(path, &read(path)?)?,
        "gltf" | "glb" => load_gltf(path)?,
        _ => {
            return Err(MeshError::UnknownFormat {
                path: path.to_path_buf(),
                ext,
            });
        }
    };
    if mesh.triangles.is_empty() {
        return Err(MeshError::NoTriangles {
            path: path.to_path_buf(),
        });
    }
    if mesh.positions.iter().any(|p| !p.is_finite()) {
        return Err(MeshError::Parse {
            path: path.to_path_buf(),
            message: "non-finite vertex".into(),
        });
    }
    Ok(mesh)
}

fn read(path: &Path) -> Result<Vec<u8>, MeshError> {
    crate::input::read(path).map_err(|error| MeshError::Io {
        path: path.to_path_buf(),
        error,
    })
}

fn parse_stl(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let err = |message: String| MeshError::Parse {
        path: path.to_path_buf(),
        message,
    };
    let binary_len = |n: usize| 84 + 50 * n;
    let count = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    let mut mesh = TriMesh::default();
    if let Some(n) = count.filter(|&n| bytes.len() == binary_len(n)) {
        for t in 0..n {
            let rec = &bytes[84 + 50 * t..84 + 50 * (t + 1)];
            let f = |k: usize| {
                f32::from_le_bytes([rec[4 * k], rec[4 * k + 1], rec[4 * k + 2], rec[4 * k + 3]])
            };
            let base = mesh.positions.len() as u32;
            for v in 0..3 {
                mesh.positions
                    .push(Vec3::new(f(3 + 3 * v), f(4 + 3 * v), f(5 + 3 * v)));
            }
            mesh.triangles.push([base, base + 1, base + 2]);
        }
    } else if bytes.starts_with(b"solid") {
        let text = std::str::from_utf8(bytes).map_err(|_| err("ASCII STL is not UTF-8".into()))?;
        let mut corners = Vec::new();
        for (line_no, line) in text.lines().enumerate() {
            let mut words = line.split_whitespace();
            if words.next() == Some("vertex") {
                let xyz: Result<Vec<f32>, _> = words.take(3).map(str::parse).collect();
                match xyz {
                    Ok(v) if v.len() == 3 => corners.push(Vec3::new(v[0], v[1], v[2])),
                    _ => return Err(err(format!("line {}: bad vertex", line_no + 1))),
                }
            }
        }
        if corners.len() % 3 != 0 {
            return Err(err("vertex count is not a multiple of 3".into()));
        }
        mesh.triangles = (0..corners.len() as u32 / 3)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        mesh.positions = corners;
    } else {
        return Err(err(format!(
            "not a binary STL ({} bytes, header claims {:?} triangles)",
            bytes.len(),
            count
        )));
    }
    mesh.part = vec![0; mesh.triangles.len()];
    Ok(mesh)
}

fn parse_obj(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let err = |line: usize, message: &str| MeshError::Parse {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let text = std::str::from_utf8(bytes).map_err(|_| err(0, "not UTF-8 text"))?;
    let mut mesh = TriMesh::default();
    for (k, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xyz: Result<Vec<f32>, _> = words.take(3).map(str::parse).collect();
                match xyz {
                    Ok(v) if v.len() == 3 => mesh.positions.push(Vec3::new(v[0], v[1], v[2])),
                    _ => return Err(err(k + 1, "bad vertex")),
                }
            }
            Some("f") => {
                let n = mesh.positions.len() as i64;
                let mut face = Vec::new();
                for w in words {
                    let i: i64 = w
                        .split('/')
                        .next()
                        .unwrap_or("")
                        .parse()
                        .map_err(|_| err(k + 1, "bad face index"))?;
                    let i = if i < 0 { n + i } else { i - 1 };
                    if i < 0 || i >= n {
                        return Err(err(k + 1, "face index out of range"));
                    }
                    face.push(i as u32);
                }
                if face.len() < 3 {
                    return Err(err(k + 1, "face with fewer than 3 vertices"));
                }
                for j in 1..face.len() - 1 {
                    mesh.triangles.push([face[0], face[j], face[j + 1]]);
                }
            }
            _ => {}
        }
    }
    mesh.part = vec![0; mesh.triangles.len()];
    Ok(mesh)
}

fn load_gltf(path: &Path) -> Result<TriMesh, MeshError> {
    let err = |message: String| MeshError::Parse {
        path: path.to_path_buf(),
        message,
    };
    let (doc, buffers, _) = gltf::import(path).map_err(|e| err(e.to_string()))?;
    let mut mesh = TriMesh::default();
    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| err("no scene".into()))?;
    let mut stack: Vec<(gltf::Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(m) = node.mesh() {
            for prim in m
                .primitives()
                .filter(|p| p.mode() == gltf::mesh::Mode::Triangles)
            {
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let Some(positions) = reader.read_positions() else {
                    continue;
                };
                let base = mesh.positions.len() as u32;
                mesh.positions
                    .extend(positions.map(|p| world.transform_point3(Vec3::from(p))));
                let count = mesh.positions.len() as u32 - base;
                let indices: Vec<u32> = match reader.read_indices() {
                    Some(ix) => ix.into_u32().collect(),
                    None => (0..count).collect(),
                };
                if indices.iter().any(|&i| i >= count) {
                    return Err(err("index out of range".into()));
                }
                mesh.triangles.extend(
                    indices
                        .chunks_exact(3)
                        .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
                );
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    mesh.part = vec![0; mesh.triangles.len()];
    Ok(mesh)
}
