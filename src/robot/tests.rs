use glam::DVec3;

use super::ik::{IkSettings, solve};
use super::panda::*;
use crate::rng::Rng;

#[test]
fn forward_kinematics_of_the_reference_pose() {
    let f = frames(&READY);
    let flange = f[JOINTS].w_axis.truncate();
    let tcp_pos = f[JOINTS + 2].w_axis.truncate();
    assert!(
        (flange - DVec3::new(0.3069, 0.0, 0.5903)).length() < 1e-3,
        "flange {flange}"
    );
    assert!(
        (tcp_pos - DVec3::new(0.3069, 0.0, 0.4869)).length() < 1e-3,
        "tcp {tcp_pos}"
    );
    let approach = f[JOINTS + 2].z_axis.truncate();
    assert!(
        approach.dot(-DVec3::Z) > 0.9999,
        "the hand points down: {approach}"
    );
}

#[test]
fn inverse_kinematics_round_trips_random_reachable_poses() {
    let mut rng = Rng::new(3);
    let s = IkSettings::default();
    let mut solved = 0;
    for k in 0..40 {
        let q: Joints =
            std::array::from_fn(|i| Q_MIN[i] + (Q_MAX[i] - Q_MIN[i]) * rng.f32() as f64);
        let target = tcp(&q);
        let got =
            solve(&target, &READY, &s, k).unwrap_or_else(|e| panic!("pose {k} from {q:?}: {e}"));
        assert!(within_limits(&got));
        let reached = tcp(&got);
        let dp = (reached.w_axis - target.w_axis).truncate().length();
        let dz = reached.z_axis.truncate().dot(target.z_axis.truncate());
        assert!(
            dp < 1e-3 && dz > 0.9999,
            "pose {k}: {dp} m, approach dot {dz}"
        );
        solved += 1;
    }
    assert_eq!(solved, 40);
}

#[test]
fn unreachable_poses_fail_with_the_residual() {
    let target = glam::DMat4::from_translation(DVec3::new(2.0, 0.0, 0.3));
    let err = solve(
        &target,
        &READY,
        &IkSettings {
            seeds: 3,
            ..Default::default()
        },
        0,
    )
    .unwrap_err();
    assert!(err.position_m > 0.5, "{err}");
    assert!(err.to_string().contains("no joint configuration"));
}

mod motion {
    use glam::{DMat3, DMat4, DQuat, DVec3};

    use super::super::collision::{Obstacles, arm_is_free, capsules};
    use super::super::default_base;
    use super::super::ik::{IkSettings, solve};
    use super::super::panda::*;
    use super::super::planner::*;

    /// base_from_tcp for a top-down grasp at world point `p`.
    fn top_down(p: DVec3) -> DMat4 {
        let world_from_tcp = DMat4::from_rotation_translation(
            DQuat::from_mat3(&DMat3::from_cols(DVec3::X, -DVec3::Y, -DVec3::Z)),
            p,
        );
        default_base().inverse() * world_from_tcp
    }

    fn wall() -> Obstacles {
        let mut points = Vec::new();
        for iy in -20..=20 {
            for iz in 0..=40 {
                points.push(DVec3::new(0.0, iy as f64 * 0.01, iz as f64 * 0.005));
            }
        }
        Obstacles::new(points, 0.02)
    }

    #[test]
    fn the_table_and_obstacles_are_seen_by_the_capsules() {
        let base = default_base();
        let empty = Obstacles::new([], 0.02);
        assert!(arm_is_free(&base, &READY, &empty));
        // TCP 5 cm into the table
        let q = solve(
            &top_down(DVec3::new(-0.1, 0.0, -0.05)),
            &READY,
            &IkSettings::default(),
            0,
        )
        .unwrap();
        assert!(
            !arm_is_free(&base, &q, &empty),
            "the hand is below the table"
        );
        // a point on the forearm
        let caps = capsules(&base, &READY);
        let on_arm = 0.5 * (caps[4].a + caps[4].b);
        assert!(!arm_is_free(&base, &READY, &Obstacles::new([on_arm], 0.02)));
    }

    #[test]
    fn rrt_connect_goes_over_a_wall_and_the_timed_path_is_tracked() {
        let base = default_base();
        let obstacles = wall();
        let free = |q: &Joints| arm_is_free(&base, q, &obstacles);
        let ik = IkSettings::default();
        let start = solve(&top_down(DVec3::new(-0.15, 0.0, 0.1)), &READY, &ik, 1).unwrap();
        let goal = solve(&top_down(DVec3::new(0.15, 0.0, 0.1)), &start, &ik, 2).unwrap();
        assert!(free(&start) && free(&goal));
        assert!(
            !edge_is_free(&start, &goal, 0.02, &free),
            "the straight move must hit the wall"
        );
        let path =
            plan(&start, &goal, &free, &PlanSettings::default()).expect("a path over the wall");
        assert_eq!((path[0], *path.last().unwrap()), (start, goal));
        // independent dense check, 4x finer than the planner's
        for w in path.windows(2) {
            assert!(
                edge_is_free(&w[0], &w[1], 0.005, &free),
                "a planned edge collides"
            );
        }
        let traj = time_parameterise(&path, 0.5, 0.01, 0.0);
        for p in &traj {
            for (i, (qd, max)) in p.qd.iter().zip(QD_MAX).enumerate() {
                assert!(qd.abs() <= 0.5 * max + 1e-9, "joint {i} at {qd} rad/s");
            }
        }
        assert_eq!(traj.last().unwrap().q, goal);
        let (worst, rms) = track_pd(&traj, 2500.0, 100.0, 0.001);
        assert!(
            worst < 0.01 && rms < worst + 1e-12,
            "PD tracking error {worst} rad (rms {rms})"
        );
        assert!(path_length(&path) > 0.0);
    }

    #[test]
    fn planning_from_a_colliding_start_is_refused() {
        let base = default_base();
        let q = solve(
            &top_down(DVec3::new(0.0, 0.0, 0.1)),
            &READY,
            &IkSettings::default(),
            3,
        )
        .unwrap();
        let free = |q: &Joints| arm_is_free(&base, q, &wall());
        assert_eq!(
            plan(&q, &READY, &free, &PlanSettings::default()),
            Err(PlanError::StartInCollision)
        );
    }
}

mod grasping {
    use glam::DVec3;

    use super::super::collision::Obstacles;
    use super::super::default_base;
    use super::super::grasp::{GraspSettings, grasps};

    /// Surface points (5 mm apart) and outward normals of an axis-aligned cube on the table.
    pub(super) fn cube(centre_xy: (f64, f64), size: f64) -> (Vec<DVec3>, Vec<DVec3>) {
        let n = (size / 0.005).round() as i32;
        let (mut p, mut nrm) = (Vec::new(), Vec::new());
        let c = DVec3::new(centre_xy.0, centre_xy.1, size / 2.0);
        for axis in 0..3 {
            for side in [-1.0, 1.0] {
                for i in 0..=n {
                    for j in 0..=n {
                        let (u, v) = (i as f64 / n as f64 - 0.5, j as f64 / n as f64 - 0.5);
                        let mut q = [u * size, v * size, 0.0];
                        q.rotate_right(axis);
                        let mut o = [0.0, 0.0, side * size / 2.0];
                        o.rotate_right(axis);
                        let mut normal = [0.0, 0.0, side];
                        normal.rotate_right(axis);
                        p.push(c + DVec3::from(q) + DVec3::from(o));
                        nrm.push(DVec3::from(normal));
                    }
                }
            }
        }
        (p, nrm)
    }

    #[test]
    fn a_small_box_is_grasped_from_above_across_two_faces() {
        let (points, normals) = cube((0.05, 0.0), 0.05);
        let others = Obstacles::new([], 0.02);
        let found = grasps(
            &points,
            &normals,
            &others,
            &default_base(),
            &GraspSettings::default(),
        );
        let best = found.first().expect("a grasp");
        assert!((best.width - 0.06).abs() < 0.006, "width {}", best.width);
        assert!(
            best.approach().dot(-DVec3::Z) > 0.99,
            "approach {}",
            best.approach()
        );
        let closing = best.world_from_tcp.y_axis.truncate();
        assert!(
            closing.z.abs() < 0.05,
            "closing axis {closing} is horizontal"
        );
        assert!((best.position() - DVec3::new(0.05, 0.0, 0.025)).length() < 0.03);
        assert!(found.len() > 1, "fallbacks are kept");
    }

    /// Points (5 mm apart) and outward normals of an open cylindrical cup of `radius` and
    /// `height` at `centre_xy`: its outer wall, its inner wall 6 mm inward, its floor.
    fn cup(centre_xy: (f64, f64), radius: f64, height: f64) -> (Vec<DVec3>, Vec<DVec3>) {
        let c = DVec3::new(centre_xy.0, centre_xy.1, 0.0);
        let (mut p, mut nrm) = (Vec::new(), Vec::new());
        let around = (std::f64::consts::TAU * radius / 0.005) as usize;
        for k in 0..around {
            let a = k as f64 / around as f64 * std::f64::consts::TAU;
            let r = DVec3::new(a.cos(), a.sin(), 0.0);
            for j in 0..=(height / 0.005) as usize {
                let z = DVec3::Z * (j as f64 * 0.005);
                p.push(c + r * radius + z);
                nrm.push(r);
                p.push(c + r * (radius - 0.006) + z);
                nrm.push(-r);
            }
        }
        (p, nrm)
    }

    #[test]
    fn a_cup_wider_than_the_gripper_is_pinched_by_its_rim() {
        let (points, normals) = cup((0.1, 0.0), 0.05, 0.08);
        let others = Obstacles::new([], 0.02);
        let found = grasps(
            &points,
            &normals,
            &others,
            &default_base(),
            &GraspSettings::default(),
        );
        let best = found.first().expect("a rim grasp");
        assert!(best.width < 0.03, "a pinch, width {}", best.width);
        assert!(best.approach().dot(-DVec3::Z) > 0.99, "from above");
        let p = best.position();
        let r = (p - DVec3::new(0.1, 0.0, p.z)).length();
        assert!((r - 0.047).abs() < 0.01, "on the wall: {r} m from the axis");
        assert!(p.z > 0.04 && p.z < 0.09, "near the rim: z {}", p.z);
    }

    #[test]
    fn a_box_wider_than_the_gripper_has_no_grasp() {
        let (points, normals) = cube((0.05, 0.0), 0.12);
        let others = Obstacles::new([], 0.02);
        assert!(
            grasps(
                &points,
                &normals,
                &others,
                &default_base(),
                &GraspSettings::default()
            )
            .is_empty()
        );
    }
}

mod pick_and_place_tests {
    use glam::DVec3;

    use super::super::collision::{Obstacles, arm_is_free};
    use super::super::default_base;
    use super::super::pick_place::{PickPlaceSettings, pick_and_place};
    use super::grasping::cube;

    #[test]
    fn a_box_is_picked_moved_15_cm_and_placed() {
        let (points, normals) = cube((0.05, 0.0), 0.05);
        let (other, _) = cube((0.05, -0.15), 0.05);
        let others = Obstacles::new(other.iter().copied(), 0.02);
        let d = DVec3::new(0.0, 0.15, 0.0);
        let s = PickPlaceSettings::default();
        let done = pick_and_place(&points, &normals, &others, &others, d, &default_base(), &s)
            .expect("a pick and place");
        let t = &done.trajectory;
        assert!(t.len() > 100 && t.windows(2).all(|w| w[1].point.t > w[0].point.t));
        // every commanded configuration clears the other box (an independent check per sample)
        assert!(
            t.iter()
                .all(|p| arm_is_free(&default_base(), &p.point.q, &others))
        );
        let closed = t.iter().filter(|p| p.gripper_m < 0.07).count();
        assert!(
            closed > 0 && closed < t.len(),
            "the gripper closes and opens again"
        );
        assert!(
            done.tracking_error_max_rad < 0.01,
            "{}",
            done.tracking_error_max_rad
        );
        assert!(done.path_length_rad > 0.0);
    }

    /// An arm standing across the table, turned to face -x, picks the same box: the grasp is
    /// in the world frame where the box is, and its joints reach it from that base.
    #[test]
    fn a_base_elsewhere_and_turned_picks_the_box_from_its_side() {
        use super::super::RobotBase;
        let (points, normals) = cube((0.05, 0.0), 0.05);
        let none = Obstacles::new(std::iter::empty(), 0.02);
        let d = DVec3::new(0.0, 0.15, 0.0);
        let base = RobotBase::parse("0.45,0.2,0,180").unwrap();
        let world_from_base = base.world_from_base();
        let s = PickPlaceSettings::default();
        let done = pick_and_place(&points, &normals, &none, &none, d, &world_from_base, &s)
            .expect("a pick and place from the far side");
        let g = done.grasp.position();
        assert!(
            (g.truncate() - glam::DVec2::new(0.05, 0.0)).length() < 0.03,
            "the grasp at {g} is on the box"
        );
        let reached = world_from_base * super::super::panda::tcp(&done.grasp.q);
        assert!(
            (reached.w_axis.truncate() - g).length() < 1e-3,
            "the joints reach the grasp from the turned base"
        );
        // the same joints from the default base would put the hand elsewhere
        let elsewhere = super::super::default_base() * super::super::panda::tcp(&done.grasp.q);
        assert!((elsewhere.w_axis.truncate() - g).length() > 0.15);
    }

    #[test]
    fn a_robot_base_is_x_y_z_and_an_optional_yaw() {
        use super::super::RobotBase;
        let b = RobotBase::parse("1, 2, 0.5").unwrap();
        assert_eq!((b.position_m, b.yaw_deg), ([1.0, 2.0, 0.5], 0.0));
        let turned = RobotBase::parse("0,0,0,90").unwrap().world_from_base();
        assert!((turned.transform_vector3(DVec3::X) - DVec3::Y).length() < 1e-12);
        for bad in ["1,2", "1,2,3,4,5", "a,b,c", "nan,0,0", "0,0,0,inf", ""] {
            assert!(RobotBase::parse(bad).is_err(), "{bad:?}");
        }
        assert_eq!(
            RobotBase::default().world_from_base(),
            super::super::default_base()
        );
    }

    /// A fitted bottom reaches a few mm into the table: its points touch the table and leave
    /// it on the way up, as points touching another object do.
    #[test]
    fn a_box_whose_fitted_bottom_dips_below_the_table_is_still_lifted() {
        let (points, normals) = cube((0.05, 0.0), 0.05);
        let sunk: Vec<DVec3> = points.iter().map(|p| *p - DVec3::Z * 0.0065).collect();
        let none = Obstacles::new(std::iter::empty(), 0.02);
        let d = DVec3::new(0.0, 0.15, 0.0);
        let s = PickPlaceSettings::default();
        pick_and_place(&sunk, &normals, &none, &none, d, &default_base(), &s)
            .expect("a pick and place");
    }

    /// A failure that another displacement could avoid (the place is taken) is `AllFailed`;
    /// one that no displacement can (the box cannot be lifted: a shelf hangs over it) is
    /// `NoUsableGrasp`, which execute treats as a target it cannot pick.
    #[test]
    fn failures_say_whether_another_displacement_could_succeed() {
        use super::super::pick_place::PickPlaceError;
        let (points, normals) = cube((0.05, 0.0), 0.05);
        let (taken, _) = cube((0.05, -0.15), 0.05);
        let taken = Obstacles::new(taken.iter().copied(), 0.02);
        let s = PickPlaceSettings::default();
        let into_the_other_box = DVec3::new(0.0, -0.15, 0.0);
        let err = pick_and_place(
            &points,
            &normals,
            &taken,
            &taken,
            into_the_other_box,
            &default_base(),
            &s,
        )
        .unwrap_err();
        assert!(matches!(err, PickPlaceError::AllFailed { .. }), "{err}");

        // a shelf 3.5 cm over the box's top: the arm may pass it (it is not among the arm's
        // obstacles here) but the lifted box may not
        let shelf: Vec<DVec3> = (-30..=30)
            .flat_map(|i| (-30..=30).map(move |j| (i, j)))
            .map(|(i, j)| DVec3::new(0.05 + 0.005 * i as f64, 0.005 * j as f64, 0.085))
            .collect();
        let shelf = Obstacles::new(shelf.iter().copied(), 0.02);
        let none = Obstacles::new(std::iter::empty(), 0.02);
        let err = pick_and_place(
            &points,
            &normals,
            &none,
            &shelf,
            DVec3::new(0.0, 0.15, 0.0),
            &default_base(),
            &s,
        )
        .unwrap_err();
        assert!(matches!(err, PickPlaceError::NoUsableGrasp { .. }), "{err}");
    }
}

mod world {
    use std::path::Path;

    use glam::Vec3;

    use super::super::world_update::{apply_displacement, moved_objects};
    use crate::world::Scene;

    fn stacked_cups() -> Scene {
        Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/stacked_cups.json"))
            .unwrap()
    }

    #[test]
    fn moving_the_top_cup_moves_only_the_top_cup() {
        let mut scene = stacked_cups();
        let names = |s: &Scene, ids: &[usize]| {
            ids.iter()
                .map(|&i| s.objects[i].spec.name.clone())
                .collect::<Vec<_>>()
        };
        // a grasp on the upper cup's rim
        let top = moved_objects(&scene, Vec3::new(0.045, 0.0, 0.112), 0.03).unwrap();
        assert_eq!(names(&scene, &top), ["upper_cup"]);
        // a grasp low on the lower cup carries the upper one resting in it
        let both = moved_objects(&scene, Vec3::new(0.04, 0.0, 0.01), 0.03).unwrap();
        assert_eq!(names(&scene, &both), ["lower_cup", "upper_cup"]);
        let before: Vec<Vec3> = scene.objects.iter().map(|o| o.bbox_min).collect();
        apply_displacement(&mut scene, &top, Vec3::new(0.2, 0.0, 0.0));
        for (i, o) in scene.objects.iter().enumerate() {
            let expected = if top.contains(&i) {
                before[i] + Vec3::new(0.2, 0.0, 0.0)
            } else {
                before[i]
            };
            assert!((o.bbox_min - expected).length() < 1e-6, "{}", o.spec.name);
        }
        // the cube in the bowl (on its 4 mm floor) goes with the bowl
        let bowl = Scene::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/bowl_with_cube.json"),
        )
        .unwrap();
        let both = moved_objects(&bowl, Vec3::new(0.079, 0.0, 0.045), 0.03).unwrap();
        assert_eq!(names(&bowl, &both), ["bowl", "cube"]);
        // a grasp in empty space: the scene disagrees with the run
        let err = moved_objects(&scene, Vec3::new(-0.2, -0.25, 0.05), 0.03).unwrap_err();
        assert!(err.to_string().contains("disagrees"), "{err}");
    }
}

#[test]
fn capsules_enclose_the_collision_meshes() {
    let caps = super::collision::link_capsules();
    for (i, c) in caps.iter().enumerate() {
        assert!(
            c.radius > 0.01 && c.radius < 0.15,
            "capsule {i}: radius {}",
            c.radius
        );
        let vertices = super::collision::mesh_vertices(i);
        assert!(
            vertices.len() > 50,
            "mesh {i} has {} vertices",
            vertices.len()
        );
        let outside = vertices
            .iter()
            .filter(|&&v| super::collision::segment_distance(v, c.a, c.b) > c.radius + 1e-9)
            .count();
        assert_eq!(outside, 0, "capsule {i} leaves {outside} vertices out");
    }
    // the base capsule stands on the table and is about 14 cm tall
    let base = &caps[0];
    let top = base.a.z.max(base.b.z) + base.radius;
    assert!((0.1..0.25).contains(&top), "base top {top}");
}
