//! Grasps in place of AnyGrasp: antipodal pairs of the target's surface points (normals
//! roughly opposite and along the line between them, closer than the gripper's opening), a
//! hand approach perpendicular to the closing axis (as close to straight down as it allows, or
//! tilted about the closing axis by up to 90 degrees: side grasps for an object with a
//! neighbour too close for a hand from above), no deeper below the target's surface than the
//! fingers reach, scored by antipodality, approach (from above scores best), lateral closeness
//! to the target's centroid (across the object, not on an edge) and clearance from the points
//! of other objects, then checked for reachability. The best comes first; the rest are
//! fallbacks.

use glam::{DMat3, DMat4, DQuat, DVec3};

use super::collision::{Obstacles, arm_is_free_opened, capsules_opened};
use super::ik::{IkSettings, solve};
use super::panda::{GRIPPER_MAX, Joints, READY};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspSettings {
    /// Largest object width between the contacts (the opening minus a margin), metres.
    pub max_width: f64,
    pub min_width: f64,
    /// Both normals within acos(this) of the closing axis.
    pub min_antipodality: f64,
    /// Candidates kept for the reachability check, per approach tilt (the best by
    /// antipodality, approach and centring).
    pub max_candidates: usize,
    /// Approach tilts about the closing axis away from the most downward approach, radians.
    pub approach_tilts: [f64; 5],
    /// Points of the target sampled as first contacts.
    pub max_first_contacts: usize,
}

impl Default for GraspSettings {
    fn default() -> Self {
        Self {
            max_width: GRIPPER_MAX - 0.01,
            min_width: 0.005,
            min_antipodality: 0.8,
            max_candidates: 60,
            approach_tilts: [0.0, TILT, -TILT, 2.0 * TILT, -2.0 * TILT],
            max_first_contacts: 400,
        }
    }
}

const TILT: f64 = std::f64::consts::FRAC_PI_4;

/// How far the fingers reach below the surface they close around, metres.
pub const FINGER_DEPTH_M: f64 = 0.04;

/// A grasp: the TCP pose (world frame; hand z = approach, y = closing axis), the opening, its
/// score and the joints that reach it.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    pub world_from_tcp: DMat4,
    pub width: f64,
    pub score: f64,
    pub q: Joints,
}

impl Grasp {
    pub fn position(&self) -> DVec3 {
        self.world_from_tcp.w_axis.truncate()
    }
    pub fn orientation(&self) -> DQuat {
        DQuat::from_mat3(&DMat3::from_mat4(self.world_from_tcp))
    }
    pub fn approach(&self) -> DVec3 {
        self.world_from_tcp.z_axis.truncate()
    }
}

/// Ranked reachable grasps of the target (`points`, `normals`, world frame); `others` are
/// the points of everything else (clearance and collision).
pub fn grasps(
    points: &[DVec3],
    normals: &[DVec3],
    others: &Obstacles,
    world_from_base: &DMat4,
    s: &GraspSettings,
) -> Vec<Grasp> {
    let stride = (points.len() / s.max_first_contacts.max(1)).max(1);
    let centroid = points.iter().copied().sum::<DVec3>() / points.len().max(1) as f64;
    let tilts = s.approach_tilts.len();
    let mut candidates: Vec<Vec<(f64, DMat4, f64)>> = vec![Vec::new(); tilts];
    for i in (0..points.len()).step_by(stride) {
        let (p, n) = (points[i], normals[i]);
        for j in 0..points.len() {
            let axis = points[j] - p;
            let width = axis.length();
            if !(s.min_width..=s.max_width).contains(&width) {
                continue;
            }
            let u = axis / width;
            // outward normals: at p it points away from q, at q away from p
            let antipodal = (-u.dot(n)).min(u.dot(normals[j]));
            if antipodal < s.min_antipodality {
                continue;
            }
            let down = -DVec3::Z - u * (-DVec3::Z).dot(u);
            if down.length() < 0.3 {
                continue; // the closing axis is nearly vertical: no approach from above
            }
            let (down, side) = (down.normalize(), u.cross(down.normalize()));
            for (t, &tilt) in s.approach_tilts.iter().enumerate() {
                let approach = down * tilt.cos() + side * tilt.sin();
                if let Some(c) = candidate(points, centroid, p, points[j], u, approach) {
                    candidates[t].push((antipodal + c.0, c.1, width));
                }
            }
        }
    }
    // a cup or bowl wider than the gripper opens is pinched by its rim (after every antipodal
    // grasp: the score is lowered by RIM_PENALTY)
    for (i, &p) in points.iter().enumerate().step_by(stride) {
        if let Some((u, width)) = rim_pinch(points, normals, p, normals[i]) {
            let b = p - u * width;
            if let Some(c) = candidate(points, centroid, p, b, u, -DVec3::Z) {
                candidates[0].push((s.min_antipodality + c.0 - RIM_PENALTY, c.1, width));
            }
        }
    }
    let mut kept = Vec::new();
    for mut per_tilt in candidates {
        per_tilt.sort_by(|a, b| b.0.total_cmp(&a.0));
        per_tilt.truncate(s.max_candidates);
        kept.extend(per_tilt);
    }
    let ik = IkSettings::default();
    let base_from_world = world_from_base.inverse();
    let mut out: Vec<Grasp> = kept
        .into_iter()
        .enumerate()
        .filter_map(|(k, (score, pose, width))| {
            let q = solve(&(base_from_world * pose), &READY, &ik, k as u64).ok()?;
            // the hand at the grasp must clear the other objects and the table
            let half = (0.5 * (width + 0.01)).min(0.5 * GRIPPER_MAX);
            if !arm_is_free_opened(world_from_base, &q, others, half) {
                return None;
            }
            let clearance = clearance(world_from_base, &q, others, half);
            Some(Grasp {
                world_from_tcp: pose,
                width: (width + 0.01).min(GRIPPER_MAX),
                score: score + 0.2 * (clearance / 0.05).min(1.0),
                q,
            })
        })
        .collect();
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    out
}

/// Score taken off a rim pinch against an antipodal grasp.
pub const RIM_PENALTY: f64 = 0.5;
/// The wall a rim pinch closes on is taken this thick (the field does not resolve it).
pub const RIM_WALL_M: f64 = 0.006;

/// A pinch of the thin wall at `p` (normal `n`), when `p` is on a rim: a near-vertical wall
/// within 2 cm of the target's top with no upward-facing surface of the target 1-2 cm inward
/// at or above its height (open inside, unlike the side of a box, whose top face is there). The closing axis
/// (horizontal, along the wall's normal) and the width between the contacts.
fn rim_pinch(points: &[DVec3], normals: &[DVec3], p: DVec3, n: DVec3) -> Option<(DVec3, f64)> {
    let top = points.iter().map(|q| q.z).fold(f64::NEG_INFINITY, f64::max);
    let horizontal = DVec3::new(n.x, n.y, 0.0);
    if n.z.abs() > 0.5 || horizontal.length() < 1e-6 || p.z < top - 0.02 {
        return None;
    }
    let u = horizontal.normalize();
    let open = [0.01, 0.015, 0.02].iter().all(|&d| {
        let probe = p - u * d;
        !points.iter().zip(normals).any(|(q, m)| {
            let beside = DVec3::new(q.x - probe.x, q.y - probe.y, 0.0).length() < 0.006;
            beside && q.z >= p.z - 0.01 && m.z > 0.7
        })
    });
    open.then_some((u, RIM_WALL_M))
}

/// The pose and the approach + centring part of the score of closing on `a` and `b` along `u`
/// with the hand coming in along `approach`, or None when the fingers would not reach.
fn candidate(
    points: &[DVec3],
    centroid: DVec3,
    a: DVec3,
    b: DVec3,
    u: DVec3,
    approach: DVec3,
) -> Option<(f64, DMat4)> {
    let centre = 0.5 * (a + b);
    let x = u.cross(approach);
    let pose = DMat4::from_cols(
        x.extend(0.0),
        u.extend(0.0),
        approach.extend(0.0),
        centre.extend(1.0),
    );
    // the fingers are FINGER_DEPTH_M long: the TCP may lie at most that far below the
    // target's surface around the grasp (seen along the approach)
    let depth = points
        .iter()
        .filter(|&&q| {
            let r = q - centre;
            (r - approach * r.dot(approach)).length() < 0.04
        })
        .map(|&q| (centre - q).dot(approach))
        .fold(0.0f64, f64::max);
    if depth > FINGER_DEPTH_M {
        return None;
    }
    // centred across the object (perpendicular to the approach), not on an edge
    let off = centre - centroid;
    let lateral = (off - approach * off.dot(approach)).length();
    let centred = 1.0 - (lateral / 0.05).min(1.0);
    Some((0.5 * approach.dot(-DVec3::Z) + 0.5 * centred, pose))
}

/// The smallest radius margin (up to 5 cm) by which the hand's and fingers' capsules clear
/// `others`.
fn clearance(world_from_base: &DMat4, q: &Joints, others: &Obstacles, half: f64) -> f64 {
    let caps = capsules_opened(world_from_base, q, half);
    let hand = &caps[caps.len() - 3..];
    (0..=10)
        .map(|k| k as f64 * 0.005)
        .take_while(|&m| {
            hand.iter().all(|c| {
                !others.hits(&super::collision::Capsule {
                    radius: c.radius + m,
                    ..*c
                })
            })
        })
        .last()
        .unwrap_or(0.0)
}
