//! The arm's collision model: one capsule per link, fitted to the Franka Panda's collision
//! meshes (pybullet's, Apache-2.0, in assets/robots/franka_panda) in the link's frame (the
//! principal axis of the mesh vertices, grown until it encloses them all); the fingers fully
//! open. Tested against obstacle points kept in a spatial hash and the table plane z = 0.

use std::collections::HashMap;
use std::sync::OnceLock;

use glam::{DMat3, DMat4, DVec3, IVec3};

use super::panda::{JOINTS, Joints, frames};

/// The collision meshes: link0 (the base) .. link7, the hand, a finger.
const MESHES: [&str; 10] = [
    include_str!("../../assets/robots/franka_panda/collision/link0.obj"),
    include_str!("../../assets/robots/franka_panda/collision/link1.obj"),
    include_str!("../../assets/robots/franka_panda/collision/link2.obj"),
    include_str!("../../assets/robots/franka_panda/collision/link3.obj"),
    include_str!("../../assets/robots/franka_panda/collision/link4.obj"),
    include_str!("../../assets/robots/franka_panda/collision/link5.obj"),
    include_str!("../../assets/robots/franka_panda/collision/link6.obj"),
    include_str!("../../assets/robots/franka_panda/collision/link7.obj"),
    include_str!("../../assets/robots/franka_panda/collision/hand.obj"),
    include_str!("../../assets/robots/franka_panda/collision/finger.obj"),
];

/// Where each finger's frame sits in the hand frame (URDF: 5.84 cm along z, 4 cm to each
/// side fully open; the second finger turned half a turn about z).
const FINGER_Z: f64 = 0.0584;
pub const FINGER_OPEN: f64 = 0.04;

/// A segment with a radius, world frame.
#[derive(Debug, Clone, Copy)]
pub struct Capsule {
    pub a: DVec3,
    pub b: DVec3,
    pub radius: f64,
}

impl Capsule {
    fn transformed(&self, m: &DMat4) -> Capsule {
        Capsule {
            a: m.transform_point3(self.a),
            b: m.transform_point3(self.b),
            radius: self.radius,
        }
    }
}

/// The vertices of collision mesh `i` (link0..link7, hand, finger), link frame.
pub fn mesh_vertices(i: usize) -> Vec<DVec3> {
    obj_vertices(MESHES[i])
}

fn obj_vertices(text: &str) -> Vec<DVec3> {
    text.lines()
        .filter_map(|l| l.strip_prefix("v "))
        .filter_map(|rest| {
            let v: Vec<f64> = rest
                .split_whitespace()
                .filter_map(|x| x.parse().ok())
                .collect();
            (v.len() >= 3).then(|| DVec3::new(v[0], v[1], v[2]))
        })
        .collect()
}

/// The capsule along the vertices' principal axis that encloses every vertex.
pub fn fit_capsule(vertices: &[DVec3]) -> Capsule {
    let n = vertices.len().max(1) as f64;
    let mean = vertices.iter().copied().sum::<DVec3>() / n;
    let mut cov = DMat3::ZERO;
    for &v in vertices {
        let d = v - mean;
        cov += DMat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    // power iteration for the largest eigenvector
    let mut axis = DVec3::new(1.0, 0.7, 0.3).normalize();
    for _ in 0..100 {
        axis = (cov * axis).normalize_or(DVec3::Z);
    }
    let (lo, hi) = vertices
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            let t = (v - mean).dot(axis);
            (lo.min(t), hi.max(t))
        });
    let radial = vertices
        .iter()
        .map(|&v| {
            let d = v - mean;
            (d - axis * d.dot(axis)).length()
        })
        .fold(0.0f64, f64::max);
    // shorten the segment by the radius at each end, then grow the radius until it encloses
    let (t0, t1) = if hi - lo > 2.0 * radial {
        (lo + radial, hi - radial)
    } else {
        (0.5 * (lo + hi), 0.5 * (lo + hi))
    };
    let (a, b) = (mean + axis * t0, mean + axis * t1);
    let radius = vertices
        .iter()
        .map(|&v| segment_distance(v, a, b))
        .fold(0.0f64, f64::max);
    Capsule { a, b, radius }
}

/// The fitted capsules of the meshes in their own frames (computed once).
pub fn link_capsules() -> &'static [Capsule; 10] {
    static CAPSULES: OnceLock<[Capsule; 10]> = OnceLock::new();
    CAPSULES.get_or_init(|| std::array::from_fn(|i| fit_capsule(&obj_vertices(MESHES[i]))))
}

/// The capsules of the arm at `q` with the robot base at `world_from_base`: the base, links
/// 1-7, the hand and the two fingers (the last three may touch what is grasped).
pub fn capsules(world_from_base: &DMat4, q: &Joints) -> Vec<Capsule> {
    capsules_opened(world_from_base, q, FINGER_OPEN)
}

/// `capsules` with each finger `half_opening` metres from the hand's centre line.
pub fn capsules_opened(world_from_base: &DMat4, q: &Joints, half_opening: f64) -> Vec<Capsule> {
    let f = frames(q);
    let fit = link_capsules();
    let mut out = Vec::with_capacity(11);
    out.push(fit[0].transformed(world_from_base));
    for i in 0..JOINTS {
        out.push(fit[i + 1].transformed(&(*world_from_base * f[i])));
    }
    let hand = *world_from_base * f[JOINTS + 1];
    out.push(fit[8].transformed(&hand));
    let left = hand * DMat4::from_translation(DVec3::new(0.0, half_opening, FINGER_Z));
    let right = hand
        * DMat4::from_translation(DVec3::new(0.0, -half_opening, FINGER_Z))
        * DMat4::from_rotation_z(std::f64::consts::PI);
    out.push(fit[9].transformed(&left));
    out.push(fit[9].transformed(&right));
    out
}

/// Obstacle points in a hash of `cell`-sized cells.
pub struct Obstacles {
    cell: f64,
    cells: HashMap<IVec3, Vec<DVec3>>,
    /// Everything below this height is table (world z).
    pub table_z: f64,
}

impl Obstacles {
    pub fn new(points: impl IntoIterator<Item = DVec3>, cell: f64) -> Self {
        let mut cells: HashMap<IVec3, Vec<DVec3>> = HashMap::new();
        for p in points {
            cells
                .entry((p / cell).floor().as_ivec3())
                .or_default()
                .push(p);
        }
        Self {
            cell,
            cells,
            table_z: 0.0,
        }
    }

    pub fn len(&self) -> usize {
        self.cells.values().map(Vec::len).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Whether an obstacle point lies within `r` of `p` (the table does not count).
    pub fn near(&self, p: DVec3, r: f64) -> bool {
        let (lo, hi) = (
            ((p - r) / self.cell).floor().as_ivec3(),
            ((p + r) / self.cell).floor().as_ivec3(),
        );
        (lo.z..=hi.z).any(|z| {
            (lo.y..=hi.y).any(|y| {
                (lo.x..=hi.x).any(|x| {
                    self.cells
                        .get(&IVec3::new(x, y, z))
                        .is_some_and(|ps| ps.iter().any(|q| q.distance(p) < r))
                })
            })
        })
    }

    /// Whether the capsule touches an obstacle point or reaches below the table.
    pub fn hits(&self, c: &Capsule) -> bool {
        c.a.z.min(c.b.z) - c.radius < self.table_z || self.touches_points(c)
    }

    /// Whether the capsule touches an obstacle point (the table does not count).
    pub fn touches_points(&self, c: &Capsule) -> bool {
        let lo = (c.a.min(c.b) - c.radius) / self.cell;
        let hi = (c.a.max(c.b) + c.radius) / self.cell;
        let (lo, hi) = (lo.floor().as_ivec3(), hi.floor().as_ivec3());
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let Some(points) = self.cells.get(&IVec3::new(x, y, z)) else {
                        continue;
                    };
                    if points
                        .iter()
                        .any(|&p| segment_distance(p, c.a, c.b) < c.radius)
                    {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Distance from `p` to the segment a-b.
pub fn segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + t * ab - p).length()
}

/// Whether the arm at `q` is clear of `obstacles` (and of itself: non-adjacent links apart).
pub fn arm_is_free(world_from_base: &DMat4, q: &Joints, obstacles: &Obstacles) -> bool {
    arm_is_free_opened(world_from_base, q, obstacles, FINGER_OPEN)
}

/// `arm_is_free` with the gripper opened to 2 x `half_opening` (the fingers open only as far
/// as a grasp needs).
pub fn arm_is_free_opened(
    world_from_base: &DMat4,
    q: &Joints,
    obstacles: &Obstacles,
    half_opening: f64,
) -> bool {
    let caps = capsules_opened(world_from_base, q, half_opening);
    // the base link stands on the table: skip its table test
    if caps.iter().skip(1).any(|c| obstacles.hits(c)) {
        return false;
    }
    if obstacles.touches_points(&caps[0]) {
        return false;
    }
    // self-collision between links at least three apart (the hand against the upper arm)
    for i in 0..caps.len() {
        for j in i + 3..caps.len() {
            if segment_segment_distance(&caps[i], &caps[j])
                < caps[i].radius.min(caps[j].radius) * 0.5
            {
                return false;
            }
        }
    }
    true
}

/// Closest distance between two segments (sampled: 16 points along the first).
fn segment_segment_distance(c: &Capsule, d: &Capsule) -> f64 {
    (0..=16)
        .map(|k| segment_distance(c.a + (c.b - c.a) * (k as f64 / 16.0), d.a, d.b))
        .fold(f64::INFINITY, f64::min)
}
