//! Fitting every instance's SE(3) motion to the new views (Levenberg-Marquardt on the 2D
//! Chamfer objective of `chamfer.rs`), from candidate starts, and the checks on fitted motions
//! that identification's splits rely on.

use glam::{Mat4, Vec3};

use super::chamfer::{self, ObservedView, objective, perturb};
use super::{IdentifySettings, answer};

/// Each instance's worst error over the views where at least `MIN_VIEW_RESIDUALS` residuals
/// are charged to it: an instance is one body only if every view it shows in agrees.
pub(super) fn worst_view_errors(
    points: &[Vec<Vec3>],
    t: &[Mat4],
    views: &[ObservedView],
    cap_px: f32,
) -> Vec<f32> {
    let mut worst = vec![0.0f32; points.len()];
    for k in 0..views.len() {
        let o = objective(points, t, &views[k..=k], cap_px, false);
        for (w, c) in worst.iter_mut().zip(&o.instances) {
            if c.forward_n + c.backward_n >= MIN_VIEW_RESIDUALS {
                *w = w.max(c.error_px() as f32);
            }
        }
    }
    worst
}

/// Whether the motions `t` of the point sets `pieces` agree: each piece's centroid moves the
/// same within `snap_m`, and their rotations differ by at most `snap_deg`.
pub(super) fn one_motion(pieces: &[Vec<Vec3>], t: &[Mat4], s: &IdentifySettings) -> bool {
    let motion = |k: usize| {
        let c = pieces[k].iter().copied().sum::<Vec3>() / pieces[k].len().max(1) as f32;
        let (_, r, _) = t[k].to_scale_rotation_translation();
        (t[k].transform_point3(c) - c, r)
    };
    let (d0, r0) = motion(0);
    (1..pieces.len()).all(|k| {
        let (d, r) = motion(k);
        (d - d0).length() <= s.snap_m
            && (r0.inverse() * r).to_axis_angle().1.abs() <= s.snap_deg.to_radians()
    })
}

/// How far `t` moves the centroid of `piece`.
pub(super) fn centroid_shift(piece: &[Vec3], t: &Mat4) -> Vec3 {
    let c = piece.iter().copied().sum::<Vec3>() / piece.len().max(1) as f32;
    t.transform_point3(c) - c
}

/// Whether the centroid of `piece` moved by `t` lands within `EXECUTED_MATCH_M` of where one
/// of the executed `displacements` takes it.
pub(super) fn went_as_executed(piece: &[Vec3], t: &Mat4, displacements: &[Vec3]) -> bool {
    let moved = centroid_shift(piece, t);
    displacements
        .iter()
        .any(|d| (moved - *d).length() <= answer::EXECUTED_MATCH_M)
}

/// Views with fewer residuals than this for an instance do not judge it.
pub const MIN_VIEW_RESIDUALS: usize = 20;

/// Fits every instance's motion from its candidate starts; returns the motions and the
/// objective at the end.
pub(super) fn solve(
    points: &[Vec<Vec3>],
    starts: &[Vec<Mat4>],
    views: &[ObservedView],
    executed: &[Vec3],
    s: &IdentifySettings,
) -> (Vec<Mat4>, chamfer::Objective) {
    // each instance takes the start that lowers the whole objective most, the others held at
    // theirs (greedy, in order); not its own share: a cube lifted out of a bowl costs nothing
    // left where it was (inside the bowl's silhouette) while the pixels where it went are
    // charged to the bowl
    let mut t: Vec<Mat4> = starts.iter().map(|c| c[0]).collect();
    for i in 0..t.len() {
        if starts[i].len() < 2 {
            continue; // nothing to choose (and a whole objective to spare)
        }
        let mut best = (f64::INFINITY, t[i]);
        for &c in &starts[i] {
            t[i] = c;
            let o = objective(points, &t, views, s.cap_px, false);
            if o.squared < best.0 {
                best = (o.squared, c);
            }
        }
        t[i] = best.1;
    }
    let mut lambda = 1e-3;
    let mut current = objective(points, &t, views, s.cap_px, true);
    for _ in 0..s.iterations {
        let proposal: Vec<Mat4> = t
            .iter()
            .enumerate()
            .map(|(i, ti)| {
                let c = points[i]
                    .iter()
                    .map(|&x| ti.transform_point3(x))
                    .sum::<Vec3>()
                    / points[i].len().max(1) as f32;
                match chamfer::damped_step(&current.systems[i], lambda) {
                    Some(d) => perturb(ti, &d, c),
                    None => *ti,
                }
            })
            .collect();
        let next = objective(points, &proposal, views, s.cap_px, true);
        if next.squared < current.squared {
            t = proposal;
            let done = current.squared - next.squared < 1e-6 * current.squared;
            current = next;
            lambda = (lambda * 0.3).max(1e-7);
            if done {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e6 {
                break;
            }
        }
    }
    let mut now = objective(points, &t, views, s.cap_px, false);
    // A rotation that explains the views hardly better than none is none (a symmetric
    // object's spin about its axis is invisible), and so is a small motion: few views leave
    // them loosely pinned, and a pasted copy would blur the object.
    for i in 0..t.len() {
        let c = points[i].iter().copied().sum::<Vec3>() / points[i].len().max(1) as f32;
        let shift = Mat4::from_translation(t[i].transform_point3(c) - c);
        let (_, r, tr) = t[i].to_scale_rotation_translation();
        let small = tr.length() <= s.snap_m && r.to_axis_angle().1.abs() <= s.snap_deg.to_radians();
        // the same without the vertical part: objects are carried level, and few views
        // pin the height loosely
        let level = {
            let t = shift.w_axis.truncate();
            Mat4::from_translation(Vec3::new(t.x, t.y, 0.0))
        };
        // what the robot did, when the fit is near it: the arm knows the displacement to a
        // millimetre, while views that show the object near their border pull it inward
        // (touching_blocks' mug: 7 mm short from 16 views, 2 mm from 2)
        let as_executed = executed
            .iter()
            .find(|d| (shift.w_axis.truncate() - **d).length() <= s.snap_m)
            .map(|&d| Mat4::from_translation(d));
        let simpler = [
            Some(shift),
            Some(level),
            as_executed,
            small.then_some(Mat4::IDENTITY),
        ];
        for candidate in simpler.into_iter().flatten() {
            let mut trial = t.clone();
            trial[i] = candidate;
            let o = objective(points, &trial, views, s.cap_px, false);
            if o.instances[i].error_px() <= now.instances[i].error_px() * 1.1 + 0.05 {
                (t, now) = (trial, o);
            }
        }
    }
    (t, now)
}
