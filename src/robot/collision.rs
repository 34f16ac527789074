//! The arm's collision model: one capsule per link between consecutive joint-frame origins
//! (radii from the Panda's collision meshes' cross-sections, rounded up), the hand as a capsule
//! across the fingers and one along the approach, against obstacle points (occupied voxels)
//! kept in a spatial hash, and the table plane z = 0 in the world frame.

use std::collections::HashMap;

use glam::{DMat4, DVec3, IVec3};

use super::panda::{JOINTS, Joints, frames};

/// Capsule radii, metres: links 1-7 (between joint origins), the flange-to-hand segment, the
/// finger span (across the approach) and the fingers (along it).
pub const LINK_RADII: [f64; JOINTS] = [0.08, 0.08, 0.07, 0.07, 0.065, 0.06, 0.055];
pub const HAND_RADIUS: f64 = 0.04;
pub const FINGER_RADIUS: f64 = 0.012;

/// A segment with a radius, world frame.
#[derive(Debug, Clone, Copy)]
pub struct Capsule {
    pub a: DVec3,
    pub b: DVec3,
    pub radius: f64,
}

/// The capsules of the arm at `q` with the robot base at `world_from_base`; the last three
/// are the hand's (palm, finger span, finger length), which may touch what is grasped.
pub fn capsules(world_from_base: &DMat4, q: &Joints) -> Vec<Capsule> {
    let f = frames(q);
    let p = |m: &DMat4| world_from_base.transform_point3(m.w_axis.truncate());
    let mut out = Vec::with_capacity(JOINTS + 3);
    let mut prev = world_from_base.transform_point3(DVec3::ZERO);
    for i in 0..JOINTS {
        let here = p(&f[i]);
        out.push(Capsule {
            a: prev,
            b: here,
            radius: LINK_RADII[i],
        });
        prev = here;
    }
    let (flange, hand, tcp) = (p(&f[JOINTS]), &f[JOINTS + 1], p(&f[JOINTS + 2]));
    out.push(Capsule {
        a: prev,
        b: flange,
        radius: LINK_RADII[JOINTS - 1],
    });
    // palm: from the flange to 6 cm before the TCP
    let approach = world_from_base
        .transform_vector3(hand.z_axis.truncate())
        .normalize();
    let across = world_from_base
        .transform_vector3(hand.y_axis.truncate())
        .normalize();
    let palm_end = tcp - approach * 0.045;
    out.push(Capsule {
        a: flange,
        b: palm_end,
        radius: HAND_RADIUS,
    });
    out.push(Capsule {
        a: palm_end - across * 0.045,
        b: palm_end + across * 0.045,
        radius: FINGER_RADIUS,
    });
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
        if c.a.z.min(c.b.z) - c.radius < self.table_z {
            return true;
        }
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
    let caps = capsules(world_from_base, q);
    // the base link stands on the table: skip its table test
    if caps.iter().skip(1).any(|c| obstacles.hits(c)) {
        return false;
    }
    let first = &caps[0];
    let tall = Capsule {
        a: first.a + DVec3::Z * (first.radius + 0.01),
        ..*first
    };
    if obstacles.hits(&tall) {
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
