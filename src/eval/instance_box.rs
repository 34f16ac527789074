//! The box of an instance as an estimate of its object's box (Table II): the box of the
//! instance's *seen* surface points (surface nowhere in the training views is guessed geometry:
//! contact faces, bottoms, hollows, and fog the views could not carve), clamped to the table
//! (z >= 0) and reaching down to what the instance rests on, since a tabletop object's bottom
//! is never seen: the highest point of anything else under its footprint, or the table.

use glam::Vec3;

use crate::field::points::SurfacePoints;

/// With fewer seen points than this, an instance's box comes from all its points.
pub const MIN_SEEN_POINTS: usize = 8;

/// The estimated object box of `members` (indices into `points`); `seen[i]` says whether
/// point `i` was seen from a training view (all points count when `seen` is `None`).
/// `None` for an instance with no points.
pub fn instance_box(
    points: &SurfacePoints,
    seen: Option<&[bool]>,
    members: &[u32],
) -> Option<(Vec3, Vec3)> {
    let seen_members: Vec<u32> = match seen {
        Some(s) => members.iter().copied().filter(|&i| s[i as usize]).collect(),
        None => members.to_vec(),
    };
    let used = if seen_members.len() >= MIN_SEEN_POINTS {
        &seen_members[..]
    } else {
        members
    };
    // the points sit on the sub-voxel surface, so the box is theirs, not padded by a voxel
    let (mut lo, hi) = used
        .iter()
        .map(|&i| points.positions[i as usize])
        .fold(None, |b: Option<(Vec3, Vec3)>, p| {
            Some(b.map_or((p, p), |(lo, hi)| (lo.min(p), hi.max(p))))
        })?;
    lo.z = lo.z.max(0.0);
    lo.z = support_height(points, members, lo, hi).min(lo.z);
    Some((lo, hi))
}

/// The top of whatever lies under the box's footprint (shrunk by a voxel, so that a neighbour
/// touching its side does not count) below its bottom: other points, else the table (0).
fn support_height(points: &SurfacePoints, members: &[u32], lo: Vec3, hi: Vec3) -> f32 {
    let inset = points.voxel_size;
    let mut is_member = vec![false; points.positions.len()];
    for &i in members {
        is_member[i as usize] = true;
    }
    points
        .positions
        .iter()
        .zip(&is_member)
        .filter(|&(p, &m)| {
            !m && p.z < lo.z
                && (lo.x + inset..=hi.x - inset).contains(&p.x)
                && (lo.y + inset..=hi.y - inset).contains(&p.y)
        })
        .map(|(p, _)| p.z)
        .fold(0.0f32, f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(positions: Vec<Vec3>) -> SurfacePoints {
        SurfacePoints::bare(positions, 0.01)
    }

    /// A 4 x 4 grid of points at height `z` over [x0, x0 + 0.03] x [0, 0.03].
    fn layer(x0: f32, z: f32) -> Vec<Vec3> {
        (0..16)
            .map(|k| Vec3::new(x0 + 0.01 * (k % 4) as f32, 0.01 * (k / 4) as f32, z))
            .collect()
    }

    #[test]
    fn a_box_seen_from_above_reaches_down_to_the_table() {
        // top face at 5 cm seen; a fog point 2 cm under the table, unseen
        let mut p = layer(0.0, 0.05);
        p.push(Vec3::new(0.01, 0.01, -0.02));
        let points = cloud(p);
        let members: Vec<u32> = (0..17).collect();
        let seen: Vec<bool> = (0..17).map(|i| i < 16).collect();
        let (lo, hi) = instance_box(&points, Some(&seen), &members).unwrap();
        // seen points span 0..0.03, the bottom is the table
        assert!((lo - Vec3::new(0.0, 0.0, 0.0)).length() < 1e-6, "{lo}");
        assert!((hi - Vec3::new(0.03, 0.03, 0.05)).length() < 1e-6, "{hi}");
        // without seen flags the unseen fog point is clamped to the table all the same
        let (lo, _) = instance_box(&points, None, &members).unwrap();
        assert_eq!(lo.z, 0.0);
    }

    #[test]
    fn a_box_on_another_object_stops_at_its_top_and_unseen_sides_are_dropped() {
        // the lower object's top at 4 cm, the upper object's top at 8 cm; an unseen point of
        // the upper object sticks out 5 cm sideways
        let mut p = layer(0.0, 0.04); // 0..16: lower object
        p.extend(layer(0.0, 0.08)); // 16..32: upper object, seen
        p.push(Vec3::new(0.08, 0.01, 0.07)); // 32: upper object, unseen
        let points = cloud(p);
        let upper: Vec<u32> = (16..33).collect();
        let seen: Vec<bool> = (0..33).map(|i| i < 32).collect();
        let (lo, hi) = instance_box(&points, Some(&seen), &upper).unwrap();
        assert!((lo.z - 0.04).abs() < 1e-6, "rests on the lower top: {lo}");
        assert!(
            (hi.x - 0.03).abs() < 1e-6,
            "the unseen point is not in: {hi}"
        );
        // a neighbour beside the footprint, not under it, is no support
        let mut p = layer(0.0, 0.08);
        p.extend(layer(0.035, 0.02));
        let points = cloud(p);
        let (lo, _) = instance_box(&points, None, &(0..16).collect::<Vec<_>>()).unwrap();
        assert_eq!(lo.z, 0.0);
        assert!(instance_box(&points, None, &[]).is_none());
    }

    #[test]
    fn too_few_seen_points_fall_back_to_all() {
        let points = cloud(layer(0.0, 0.05));
        let members: Vec<u32> = (0..16).collect();
        let seen = vec![false; 16];
        let (lo, hi) = instance_box(&points, Some(&seen), &members).unwrap();
        assert!((hi.x - 0.03).abs() < 1e-6 && lo.z == 0.0);
    }
}
