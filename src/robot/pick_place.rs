//! Pick and place (paper IV-B): approach, grasp, lift, apply the action's displacement,
//! descend, release, retreat, back to the ready pose. Free-space moves are planned with
//! RRT-Connect; the short moves along the approach and up and down are straight (a joint-space
//! edge, else a Cartesian line of the TCP), checked like every planned edge. While carrying, the object's points (translated
//! with the TCP; the hand's orientation changes little along these moves) must stay clear of
//! the other objects and above the table.

use std::time::Instant;

use glam::{DMat4, DVec3};

use super::collision::{Obstacles, arm_is_free_opened};
use super::grasp::{Grasp, GraspSettings, grasps};
use super::ik::{IkSettings, solve};
use super::panda::{GRIPPER_MAX, Joints, READY, tcp};
use super::planner::{
    PlanSettings, TrajectoryPoint, edge_is_free, path_length, plan, time_parameterise, track_pd,
};

/// Carried points within this many clearances of another object where they are picked up or
/// put down count as touching it.
pub const CONTACT_REACH: f64 = 3.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickPlaceSettings {
    pub lift_m: f64,
    /// Pre-grasp and retreat distance along the approach, metres.
    pub approach_m: f64,
    /// Fraction of the joint velocity limits used.
    pub speed: f64,
    pub dt: f64,
    /// Carried points closer than this to another object's point collide, metres.
    pub carry_clearance_m: f64,
    /// PD gains of the simulated joint controller (unit inertia).
    pub kp: f64,
    pub kd: f64,
    pub plan: PlanSettings,
    pub grasp: GraspSettings,
    /// Where the arm stands (`execute` plans from it; the functions here take it as a matrix).
    pub base: super::RobotBase,
}

impl Default for PickPlaceSettings {
    fn default() -> Self {
        Self {
            lift_m: 0.2,
            approach_m: 0.1,
            speed: 0.5,
            dt: 0.01,
            carry_clearance_m: 0.005,
            kp: 2500.0,
            kd: 100.0,
            plan: PlanSettings::default(),
            grasp: GraspSettings::default(),
            base: super::RobotBase::default(),
        }
    }
}

impl PickPlaceSettings {
    /// The lift lies in (0, 0.5] m and the speed in (0, 1] (NaN in neither).
    pub fn motion_in_range(&self) -> bool {
        self.lift_m > 0.0 && self.lift_m <= 0.5 && self.speed > 0.0 && self.speed <= 1.0
    }
}

/// One sample of the executed trajectory with the gripper's opening.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub point: TrajectoryPoint,
    pub gripper_m: f64,
}

#[derive(Debug, Clone)]
pub struct PickPlace {
    pub grasp: Grasp,
    /// How many grasps were tried before this one worked.
    pub grasps_tried: usize,
    pub trajectory: Vec<Sample>,
    pub planning_seconds: f64,
    pub path_length_rad: f64,
    pub tracking_error_max_rad: f64,
    pub tracking_error_rms_rad: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PickPlaceError {
    #[error("no antipodal grasp of the target within the gripper's opening is reachable")]
    NoGrasp,
    #[error("{tried} grasps tried; the last failed: {last}")]
    AllFailed { tried: usize, last: String },
    /// Every grasp tried failed before the displacement matters (reaching, approaching or
    /// lifting): no other displacement of this target can succeed.
    #[error("{tried} grasps tried, none can be reached, approached and lifted; the last: {last}")]
    NoUsableGrasp { tried: usize, last: String },
}

/// Grasps tried per action: a grasp that cannot be reached, approached or lifted fails in the
/// cheap straight-line checks, before any planning, so more of them cost little.
pub const MAX_GRASPS_TRIED: usize = 24;

/// Why one grasp failed, and whether another displacement could change that.
struct Failure {
    message: String,
    depends_on_displacement: bool,
}

/// Plans the whole pick and place of the target (`points`, `normals`) by `displacement`,
/// among `others` (the points of everything else, which the arm must clear), with the robot
/// base at `world_from_base`. The carried object must clear `carried_clear_of`: `others`
/// without what may belong to the same object (its other parts, which move with it).
pub fn pick_and_place(
    points: &[DVec3],
    normals: &[DVec3],
    others: &Obstacles,
    carried_clear_of: &Obstacles,
    displacement: DVec3,
    world_from_base: &DMat4,
    s: &PickPlaceSettings,
) -> Result<PickPlace, PickPlaceError> {
    let start = Instant::now();
    let candidates = grasps(points, normals, others, world_from_base, &s.grasp);
    if candidates.is_empty() {
        return Err(PickPlaceError::NoGrasp);
    }
    let mut last = String::new();
    let mut displacement_mattered = false;
    let tried = candidates.len().min(MAX_GRASPS_TRIED);
    for (k, grasp) in candidates.iter().enumerate().take(tried) {
        match attempt(
            points,
            (others, carried_clear_of),
            displacement,
            world_from_base,
            grasp,
            s,
        ) {
            Ok((trajectory, length)) => {
                let reference: Vec<TrajectoryPoint> = trajectory.iter().map(|t| t.point).collect();
                let (worst, rms) = track_pd(&reference, s.kp, s.kd, 0.001);
                return Ok(PickPlace {
                    grasp: grasp.clone(),
                    grasps_tried: k + 1,
                    trajectory,
                    planning_seconds: start.elapsed().as_secs_f64(),
                    path_length_rad: length,
                    tracking_error_max_rad: worst,
                    tracking_error_rms_rad: rms,
                });
            }
            Err(e) => {
                displacement_mattered |= e.depends_on_displacement;
                last = e.message;
            }
        }
    }
    if displacement_mattered {
        Err(PickPlaceError::AllFailed { tried, last })
    } else {
        Err(PickPlaceError::NoUsableGrasp { tried, last })
    }
}

/// TCP pose `world_from_tcp` translated by `offset`, as joints (seeded by `seed`).
fn joints_at(
    world_from_base: &DMat4,
    pose: &DMat4,
    offset: DVec3,
    seed: &Joints,
    what: &str,
) -> Result<Joints, String> {
    let target = world_from_base.inverse() * DMat4::from_translation(offset) * *pose;
    solve(&target, seed, &IkSettings::default(), 0).map_err(|e| format!("{what}: {e}"))
}

fn attempt(
    points: &[DVec3],
    (others, carried_clear_of): (&Obstacles, &Obstacles),
    d: DVec3,
    base: &DMat4,
    grasp: &Grasp,
    s: &PickPlaceSettings,
) -> Result<(Vec<Sample>, f64), Failure> {
    // reaching, approaching and lifting do not depend on the displacement: checked first,
    // cheapest first, so a grasp that fails there costs no planning
    let early = |message: String| Failure {
        message,
        depends_on_displacement: false,
    };
    let late = |message: String| Failure {
        message,
        depends_on_displacement: true,
    };
    let pose = &grasp.world_from_tcp;
    let back = -grasp.approach() * s.approach_m;
    let up = DVec3::Z * s.lift_m;
    let q_grasp = grasp.q;
    let q_pre = joints_at(base, pose, back, &q_grasp, "pre-grasp").map_err(early)?;
    let q_lift = joints_at(base, pose, up, &q_grasp, "lift").map_err(early)?;

    // the gripper opens only as far as the grasp needs (1 cm more than the grasp width)
    let half = (0.5 * (grasp.width + 0.01)).min(0.5 * GRIPPER_MAX);
    let arm_is_free = |base: &DMat4, q: &Joints, obstacles: &Obstacles| {
        arm_is_free_opened(base, q, obstacles, half)
    };
    let target = Obstacles::new(points.iter().copied(), 0.02);
    let moved_target = Obstacles::new(points.iter().map(|&p| p + d), 0.02);
    let tcp_of = |q: &Joints| base.transform_point3(tcp(q).w_axis.truncate());
    let grasp_tcp = tcp_of(&q_grasp);
    let step = (points.len() / 200).max(1);
    let carried: Vec<DVec3> = points.iter().step_by(step).copied().collect();
    // points touching something (within CONTACT_REACH clearances: a field's surfaces are a
    // voxel or two thick) where they are picked up or put down are exempt on the way up
    // (lift) and down (descent): they slide along that contact, leaving or making it. The
    // table is something too: a fitted bottom reaches a few mm below it (bowl_with_cube's
    // lowest point was at -6.4 mm, and no grasp could lift it)
    let reach = CONTACT_REACH * s.carry_clearance_m;
    let touching_at = |shift: DVec3| -> Vec<bool> {
        carried
            .iter()
            .map(|&p| {
                let c = p + shift;
                c.z < others.table_z + reach || carried_clear_of.near(c, reach)
            })
            .collect()
    };
    let (at_pick, at_place) = (touching_at(DVec3::ZERO), touching_at(d));
    let none = vec![false; carried.len()];
    let carry_free_except = |exempt: &[bool], q: &Joints| {
        let offset = tcp_of(q) - grasp_tcp;
        arm_is_free(base, q, others)
            && carried.iter().zip(exempt).all(|(&p, &skip)| {
                let c = p + offset;
                skip || (c.z > others.table_z - s.carry_clearance_m
                    && !carried_clear_of.near(c, s.carry_clearance_m))
            })
    };
    let lift_free = |q: &Joints| carry_free_except(&at_pick, q);
    let carry_free = |q: &Joints| carry_free_except(&none, q);
    let descent_free = |q: &Joints| carry_free_except(&at_place, q);
    let free_all = |q: &Joints| arm_is_free(base, q, others) && arm_is_free(base, q, &target);
    let free_after =
        |q: &Joints| arm_is_free(base, q, others) && arm_is_free(base, q, &moved_target);
    let free_hand = |q: &Joints| arm_is_free(base, q, others);
    // a straight joint-space edge, else straight in Cartesian space: the TCP on the line
    // between the two poses (1 cm steps, IK seeded by the previous step), along which a
    // carried object does not swing sideways
    let straight = |a: &Joints, b: &Joints, free: &dyn Fn(&Joints) -> bool, what: &str| {
        if edge_is_free(a, b, s.plan.resolution, free) {
            return Ok(vec![*a, *b]);
        }
        let (pa, pb) = (*base * tcp(a), *base * tcp(b));
        let (ta, tb) = (pa.w_axis.truncate(), pb.w_axis.truncate());
        let steps = ((tb - ta).length() / 0.01).ceil().max(1.0) as usize;
        let mut path = vec![*a];
        for k in 1..steps {
            let pose =
                DMat4::from_translation(ta + (tb - ta) * (k as f64 / steps as f64) - ta) * pa;
            let seed = *path.last().unwrap_or(a);
            let q = joints_at(base, &pose, DVec3::ZERO, &seed, what)?;
            path.push(q);
        }
        path.push(*b);
        if path
            .windows(2)
            .all(|w| edge_is_free(&w[0], &w[1], s.plan.resolution, free))
        {
            Ok(path)
        } else {
            Err(format!("the straight {what} move collides"))
        }
    };
    let planned = |a: &Joints, b: &Joints, free: &dyn Fn(&Joints) -> bool, what: &str| {
        plan(a, b, free, &s.plan).map_err(|e| format!("{what}: {e}"))
    };
    let approach = straight(&q_pre, &q_grasp, &free_hand, "approach").map_err(early)?;
    let lift = straight(&q_grasp, &q_lift, &lift_free, "lift").map_err(early)?;
    let to_pre = planned(&READY, &q_pre, &free_all, "to the pre-grasp").map_err(early)?;
    let q_moved = joints_at(base, pose, up + d, &q_lift, "carry").map_err(late)?;
    let q_place = joints_at(base, pose, d, &q_moved, "place").map_err(late)?;
    let q_retreat = joints_at(base, pose, d + back, &q_place, "retreat").map_err(late)?;
    let segments: Vec<(Vec<Joints>, f64)> = vec![
        (to_pre, GRIPPER_MAX),
        (approach, GRIPPER_MAX),
        (lift, grasp.width - 0.01),
        (
            planned(&q_lift, &q_moved, &carry_free, "carrying").map_err(late)?,
            grasp.width - 0.01,
        ),
        (
            straight(&q_moved, &q_place, &descent_free, "descent").map_err(late)?,
            grasp.width - 0.01,
        ),
        (
            straight(&q_place, &q_retreat, &free_hand, "retreat").map_err(late)?,
            GRIPPER_MAX,
        ),
        (
            planned(&q_retreat, &READY, &free_after, "back to ready").map_err(late)?,
            GRIPPER_MAX,
        ),
    ];
    let mut out: Vec<Sample> = Vec::new();
    let mut length = 0.0;
    for (path, gripper_m) in segments {
        length += path_length(&path);
        let t0 = out.last().map_or(0.0, |p| p.point.t + s.dt);
        out.extend(
            time_parameterise(&path, s.speed, s.dt, t0)
                .into_iter()
                .map(|point| Sample { point, gripper_m }),
        );
    }
    Ok((out, length))
}
