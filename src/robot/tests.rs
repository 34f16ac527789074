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
