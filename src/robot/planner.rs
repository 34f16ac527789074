//! Joint-space motion: RRT-Connect between two configurations with shortcut smoothing, edges
//! checked at a fixed joint resolution; then a time parameterisation within the velocity
//! limits (minimum-jerk per segment, at rest at every waypoint) and a simulated joint-space PD
//! controller that tracks it.

use super::panda::{JOINTS, Joints, Q_MAX, Q_MIN, QD_MAX};
use crate::rng::Rng;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSettings {
    /// Largest joint-space step of a tree extension, radians (max norm).
    pub step: f64,
    /// Edges are checked every this many radians (max norm).
    pub resolution: f64,
    pub max_iterations: usize,
    pub shortcut_tries: usize,
    pub seed: u64,
}

impl Default for PlanSettings {
    fn default() -> Self {
        Self {
            step: 0.2,
            resolution: 0.02,
            max_iterations: 4000,
            shortcut_tries: 150,
            seed: 0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("the start configuration collides")]
    StartInCollision,
    #[error("the goal configuration collides")]
    GoalInCollision,
    #[error("no collision-free path found in {0} iterations")]
    NoPath(usize),
}

fn dist(a: &Joints, b: &Joints) -> f64 {
    (0..JOINTS).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

fn lerp(a: &Joints, b: &Joints, t: f64) -> Joints {
    std::array::from_fn(|i| a[i] + (b[i] - a[i]) * t)
}

/// Whether every configuration along a-b (at `resolution`) is free.
pub fn edge_is_free(
    a: &Joints,
    b: &Joints,
    resolution: f64,
    free: &dyn Fn(&Joints) -> bool,
) -> bool {
    let n = (dist(a, b) / resolution).ceil().max(1.0) as usize;
    (0..=n).all(|k| free(&lerp(a, b, k as f64 / n as f64)))
}

struct Tree {
    nodes: Vec<Joints>,
    parent: Vec<usize>,
}

impl Tree {
    fn nearest(&self, q: &Joints) -> usize {
        (0..self.nodes.len())
            .min_by(|&i, &j| dist(&self.nodes[i], q).total_cmp(&dist(&self.nodes[j], q)))
            .unwrap_or(0)
    }
    fn path_to_root(&self, mut i: usize) -> Vec<Joints> {
        let mut out = vec![self.nodes[i]];
        while i != 0 {
            i = self.parent[i];
            out.push(self.nodes[i]);
        }
        out
    }
}

/// Extends `tree` from its nearest node towards `target` by at most one step; the new node.
fn extend(
    tree: &mut Tree,
    target: &Joints,
    s: &PlanSettings,
    free: &dyn Fn(&Joints) -> bool,
) -> Option<usize> {
    let near = tree.nearest(target);
    let from = tree.nodes[near];
    let d = dist(&from, target);
    let to = if d <= s.step {
        *target
    } else {
        lerp(&from, target, s.step / d)
    };
    if !edge_is_free(&from, &to, s.resolution, free) {
        return None;
    }
    tree.nodes.push(to);
    tree.parent.push(near);
    Some(tree.nodes.len() - 1)
}

/// A collision-free path from `start` to `goal` (both included).
pub fn plan(
    start: &Joints,
    goal: &Joints,
    free: &dyn Fn(&Joints) -> bool,
    s: &PlanSettings,
) -> Result<Vec<Joints>, PlanError> {
    if !free(start) {
        return Err(PlanError::StartInCollision);
    }
    if !free(goal) {
        return Err(PlanError::GoalInCollision);
    }
    if edge_is_free(start, goal, s.resolution, free) {
        return Ok(vec![*start, *goal]);
    }
    let mut rng = Rng::new(s.seed);
    let mut a = Tree {
        nodes: vec![*start],
        parent: vec![0],
    };
    let mut b = Tree {
        nodes: vec![*goal],
        parent: vec![0],
    };
    let mut a_is_start = true;
    for _ in 0..s.max_iterations {
        let sample: Joints =
            std::array::from_fn(|i| Q_MIN[i] + (Q_MAX[i] - Q_MIN[i]) * rng.f32() as f64);
        if let Some(new) = extend(&mut a, &sample, s, free) {
            let target = a.nodes[new];
            // connect: grow b towards the new node until it arrives or is blocked
            loop {
                match extend(&mut b, &target, s, free) {
                    Some(k) if dist(&b.nodes[k], &target) < 1e-9 => {
                        let (mut from_a, from_b) = (a.path_to_root(new), b.path_to_root(k));
                        from_a.reverse();
                        from_a.extend(from_b.into_iter().skip(1));
                        if !a_is_start {
                            from_a.reverse();
                        }
                        return Ok(shortcut(from_a, free, s, &mut rng));
                    }
                    Some(_) => continue,
                    None => break,
                }
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    Err(PlanError::NoPath(s.max_iterations))
}

/// Random shortcuts: replace the stretch between two waypoints by a straight edge when free.
fn shortcut(
    mut path: Vec<Joints>,
    free: &dyn Fn(&Joints) -> bool,
    s: &PlanSettings,
    rng: &mut Rng,
) -> Vec<Joints> {
    for _ in 0..s.shortcut_tries {
        if path.len() < 3 {
            break;
        }
        let i = (rng.next_u64() % path.len() as u64) as usize;
        let j = (rng.next_u64() % path.len() as u64) as usize;
        let (i, j) = (i.min(j), i.max(j));
        if j < i + 2 {
            continue;
        }
        if edge_is_free(&path[i], &path[j], s.resolution, free) {
            path.drain(i + 1..j);
        }
    }
    path
}

/// Joint-space length of a path (sum of Euclidean segment lengths), radians.
pub fn path_length(path: &[Joints]) -> f64 {
    path.windows(2)
        .map(|w| {
            (0..JOINTS)
                .map(|i| (w[1][i] - w[0][i]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

/// One sample of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    pub t: f64,
    pub q: Joints,
    pub qd: Joints,
}

/// Minimum-jerk time scaling per segment: s(u) = 10u^3 - 15u^4 + 6u^5 peaks at 1.875 x the
/// mean speed, so each segment lasts 1.875 max_i |dq_i| / (speed x QD_MAX_i); sampled every `dt`.
pub fn time_parameterise(path: &[Joints], speed: f64, dt: f64, t0: f64) -> Vec<TrajectoryPoint> {
    let mut out = Vec::new();
    let mut t = t0;
    for w in path.windows(2) {
        let duration = (0..JOINTS)
            .map(|i| 1.875 * (w[1][i] - w[0][i]).abs() / (speed * QD_MAX[i]))
            .fold(0.0, f64::max)
            .max(dt);
        let steps = (duration / dt).ceil() as usize;
        for k in 0..steps {
            let u = k as f64 / steps as f64;
            let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            let ds = 30.0 * u * u * (1.0 - u) * (1.0 - u) / (steps as f64 * dt);
            out.push(TrajectoryPoint {
                t: t + k as f64 * dt,
                q: lerp(&w[0], &w[1], s),
                qd: std::array::from_fn(|i| (w[1][i] - w[0][i]) * ds),
            });
        }
        t += steps as f64 * dt;
    }
    if let Some(last) = path.last() {
        out.push(TrajectoryPoint {
            t,
            q: *last,
            qd: [0.0; JOINTS],
        });
    }
    out
}

/// Tracking of a trajectory by a joint-space PD controller on unit-inertia joints with
/// velocity feed-forward, simulated at `sim_dt`: the largest and the RMS joint error (rad).
pub fn track_pd(trajectory: &[TrajectoryPoint], kp: f64, kd: f64, sim_dt: f64) -> (f64, f64) {
    let Some(first) = trajectory.first() else {
        return (0.0, 0.0);
    };
    let (mut q, mut qd) = (first.q, [0.0; JOINTS]);
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0f64, 0usize);
    for w in trajectory.windows(2) {
        let steps = ((w[1].t - w[0].t) / sim_dt).round().max(1.0) as usize;
        for k in 0..steps {
            let u = k as f64 / steps as f64;
            let q_ref = lerp(&w[0].q, &w[1].q, u);
            let qd_ref = lerp(&w[0].qd, &w[1].qd, u);
            for i in 0..JOINTS {
                let acc = kp * (q_ref[i] - q[i]) + kd * (qd_ref[i] - qd[i]);
                qd[i] += acc * sim_dt;
                q[i] += qd[i] * sim_dt;
                let e = (q_ref[i] - q[i]).abs();
                worst = worst.max(e);
                sum += e * e;
                n += 1;
            }
        }
    }
    (worst, (sum / n.max(1) as f64).sqrt())
}
