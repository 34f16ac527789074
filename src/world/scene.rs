//! Scene files (JSON): the table at z = 0, the workspace box and the objects with their ground
//! truth and grouping hints. `Scene::load` builds every mesh in world coordinates and checks it.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use glam::{EulerRot, IVec3, Mat4, Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::mesh::{MeshError, MeshSpec, TriMesh, bounds};

/// Default workspace: 0.50 x 0.60 x 0.30 m above the table centre.
pub const DEFAULT_WORKSPACE_MIN: [f32; 3] = [-0.25, -0.30, 0.0];
pub const DEFAULT_WORKSPACE_MAX: [f32; 3] = [0.25, 0.30, 0.30];
/// Objects closer than this are "touching" for the mask simulator's groupings.
pub const DEFAULT_TOUCH_DISTANCE: f32 = 0.006;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "default_ws_min")]
    pub workspace_min: [f32; 3],
    #[serde(default = "default_ws_max")]
    pub workspace_max: [f32; 3],
    #[serde(default)]
    pub table: Table,
    #[serde(default = "default_touch")]
    pub touch_distance: f32,
    pub objects: Vec<ObjectSpec>,
}

fn default_ws_min() -> [f32; 3] {
    DEFAULT_WORKSPACE_MIN
}
fn default_ws_max() -> [f32; 3] {
    DEFAULT_WORKSPACE_MAX
}
fn default_touch() -> f32 {
    DEFAULT_TOUCH_DISTANCE
}

/// The table plane, z = 0, centred on the origin.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Table {
    /// Extent along x and y, metres.
    pub size: [f32; 2],
    pub color: [f32; 3],
}

impl Default for Table {
    fn default() -> Self {
        Self {
            size: [1.2, 1.4],
            color: [0.62, 0.55, 0.46],
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Ground-truth object id, unique, >= 1 (0 means "no object" in instance images).
    pub id: u16,
    pub name: String,
    pub mesh: MeshSpec,
    /// World position of the object frame's origin (its bottom centre), metres.
    #[serde(default)]
    pub position: [f32; 3],
    /// Roll, pitch, yaw in degrees (applied as R = Rz(yaw) Ry(pitch) Rx(roll)).
    #[serde(default)]
    pub rpy_deg: [f32; 3],
    pub color: [f32; 3],
    /// Extra parts cut out of the mesh by boxes in the object frame; the fine mask level
    /// labels each part on its own.
    #[serde(default)]
    pub parts: Vec<PartSpec>,
    /// Objects with the same key look alike: touching look-alikes share one mid-level mask.
    #[serde(default)]
    pub look_alike: Option<String>,
    /// Objects with the same key share one coarse-level mask even when they do not touch.
    #[serde(default)]
    pub group: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    pub name: String,
    /// Triangles whose centroid lies in this object-frame box belong to the part.
    pub box_min: [f32; 3],
    pub box_max: [f32; 3],
}

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    // The causes are named `error`, not `source`: the message already holds them, and a
    // printer that walks the source chain (`{:#}`) would print them twice.
    #[error("{}: cannot read scene file: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: malformed scene JSON: {error}", path.display())]
    Json {
        path: PathBuf,
        error: serde_json::Error,
    },
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error("{}: objects[{index}].mesh: {error}", path.display())]
    Mesh {
        path: PathBuf,
        index: usize,
        error: MeshError,
    },
}

/// An object with its mesh in world coordinates.
#[derive(Debug, Clone)]
pub struct WorldObject {
    pub spec: ObjectSpec,
    pub world_from_object: Mat4,
    pub mesh: TriMesh,
    pub bbox_min: Vec3,
    pub bbox_max: Vec3,
    /// Names of the mesh's parts: index 0 is the body.
    pub part_names: Vec<String>,
}

/// A loaded, checked scene.
#[derive(Debug, Clone)]
pub struct Scene {
    pub file: SceneFile,
    pub source: PathBuf,
    pub objects: Vec<WorldObject>,
}

impl Scene {
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = crate::input::read_to_string(path).map_err(|error| SceneError::Io {
            path: path.into(),
            error,
        })?;
        let file: SceneFile = serde_json::from_str(&text).map_err(|error| SceneError::Json {
            path: path.into(),
            error,
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_file(file, path, dir)
    }

    /// Builds a scene from its parsed file; `dir` resolves mesh file paths.
    pub fn from_file(file: SceneFile, scene_path: &Path, dir: &Path) -> Result<Self, SceneError> {
        let invalid = |field: String, message: String| SceneError::Invalid {
            path: scene_path.into(),
            field,
            message,
        };
        let (ws_min, ws_max) = (
            Vec3::from(file.workspace_min),
            Vec3::from(file.workspace_max),
        );
        if !is_box(ws_min, ws_max) {
            return Err(invalid(
                "workspace_min/workspace_max".into(),
                "need finite min < max on every axis".into(),
            ));
        }
        if file.objects.is_empty() {
            return Err(invalid("objects".into(), "the scene has no objects".into()));
        }
        let mut ids = BTreeMap::new();
        let mut objects = Vec::new();
        for (i, spec) in file.objects.iter().enumerate() {
            let field = |name: &str| format!("objects[{i}].{name}");
            if spec.id == 0 {
                return Err(invalid(
                    field("id"),
                    "ids start at 1 (0 means no object)".into(),
                ));
            }
            if let Some(j) = ids.insert(spec.id, i) {
                return Err(invalid(
                    field("id"),
                    format!("id {} already used by objects[{j}]", spec.id),
                ));
            }
            if !spec
                .position
                .iter()
                .chain(&spec.rpy_deg)
                .all(|v| v.is_finite())
            {
                return Err(invalid(field("position"), "non-finite pose".into()));
            }
            let mut mesh = spec.mesh.build(dir).map_err(|error| SceneError::Mesh {
                path: scene_path.into(),
                index: i,
                error,
            })?;
            let mut part_names = vec!["body".to_string()];
            if mesh.part.contains(&1) {
                part_names.push("handle".into());
            }
            for part in &spec.parts {
                let (lo, hi) = (Vec3::from(part.box_min), Vec3::from(part.box_max));
                let index = part_names.len() as u16;
                part_names.push(part.name.clone());
                let mut hits = 0;
                for t in 0..mesh.triangles.len() {
                    let c = mesh.centroid(t);
                    if mesh.part[t] == 0 && c.cmpge(lo).all() && c.cmple(hi).all() {
                        mesh.part[t] = index;
                        hits += 1;
                    }
                }
                if hits == 0 {
                    return Err(invalid(
                        field("parts"),
                        format!("part `{}` contains no triangle", part.name),
                    ));
                }
            }
            let [r, p, y] = spec.rpy_deg.map(f32::to_radians);
            let world_from_object = Mat4::from_rotation_translation(
                Quat::from_euler(EulerRot::ZYX, y, p, r),
                Vec3::from(spec.position),
            );
            let mesh = mesh.transformed(world_from_object);
            let (bbox_min, bbox_max) = bounds(&mesh.positions);
            let slack = Vec3::splat(1e-3);
            if bbox_min.cmplt(ws_min - slack).any() || bbox_max.cmpgt(ws_max + slack).any() {
                return Err(invalid(
                    field("position"),
                    format!(
                        "object `{}` spans {:.3?}..{:.3?}, outside the workspace {:.3?}..{:.3?}",
                        spec.name,
                        bbox_min.to_array(),
                        bbox_max.to_array(),
                        file.workspace_min,
                        file.workspace_max
                    ),
                ));
            }
            objects.push(WorldObject {
                spec: spec.clone(),
                world_from_object,
                mesh,
                bbox_min,
                bbox_max,
                part_names,
            });
        }
        Ok(Self {
            file,
            source: scene_path.into(),
            objects,
        })
    }

    /// The scene file as it stands now (objects where they are), mesh file paths made
    /// absolute so that the file can live anywhere.
    pub fn file_with_absolute_paths(&self) -> SceneFile {
        let mut file = self.file.clone();
        file.objects = self.objects.iter().map(|o| o.spec.clone()).collect();
        let dir = self.source.parent().unwrap_or(Path::new("."));
        for o in &mut file.objects {
            if let crate::world::mesh::MeshSpec::File { path, .. } = &mut o.mesh {
                let full = dir.join(&*path);
                *path = std::fs::canonicalize(&full)
                    .unwrap_or(full)
                    .display()
                    .to_string();
            }
        }
        file
    }

    pub fn workspace(&self) -> (Vec3, Vec3) {
        (
            Vec3::from(self.file.workspace_min),
            Vec3::from(self.file.workspace_max),
        )
    }

    /// Pairs of object indices whose surfaces come closer than `touch_distance`, tested on
    /// surface samples `touch_distance` apart (after a box test).
    pub fn touching_pairs(&self) -> Vec<(usize, usize)> {
        let d = self.file.touch_distance;
        let samples: Vec<Vec<Vec3>> = self
            .objects
            .iter()
            .map(|o| surface_samples(&o.mesh, d))
            .collect();
        let mut pairs = Vec::new();
        for i in 0..self.objects.len() {
            for j in i + 1..self.objects.len() {
                let (a, b) = (&self.objects[i], &self.objects[j]);
                let gap = (a.bbox_min - b.bbox_max)
                    .max(b.bbox_min - a.bbox_max)
                    .max(Vec3::ZERO);
                if gap.length() > d {
                    continue;
                }
                let cell = |p: Vec3| (p / d).floor().as_ivec3();
                let mut hash: HashMap<IVec3, Vec<Vec3>> = HashMap::new();
                for q in &samples[j] {
                    hash.entry(cell(*q)).or_default().push(*q);
                }
                let close = samples[i].iter().any(|p| {
                    let c = cell(*p);
                    (-1..=1).any(|x| {
                        (-1..=1).any(|y| {
                            (-1..=1).any(|z| {
                                hash.get(&(c + IVec3::new(x, y, z))).is_some_and(|qs| {
                                    qs.iter().any(|q| p.distance_squared(*q) < d * d)
                                })
                            })
                        })
                    })
                });
                if close {
                    pairs.push((i, j));
                }
            }
        }
        pairs
    }
}

pub use crate::base::is_box;

/// Deterministic surface samples about `spacing` apart: each triangle gets a grid of
/// barycentric points fine enough for its longest edge.
pub fn surface_samples(mesh: &TriMesh, spacing: f32) -> Vec<Vec3> {
    let mut out = Vec::new();
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
        let n = ((longest / spacing).ceil() as usize).clamp(1, 64);
        for i in 0..=n {
            for j in 0..=n - i {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                out.push(a + (b - a) * u + (c - a) * v);
            }
        }
    }
    out
}
