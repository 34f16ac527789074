//! The "perfect grouping" bound of Table II: every surface point of the run is given the
//! ground-truth object that the training views see at it (the instance image where the
//! point's depth agrees with the ground-truth depth), and the points of each object form one
//! instance. Its box scores are the most any grouping of these points can reach, so a low
//! Table II row is a grouping error only as far as it falls below this row.
//!
//! The bound drops every point no view verifies, fog over a surface included, so it also
//! removes the points' geometry errors. Its twin keeps every point (`nearest_labels`: an
//! unverified point goes to the object of the nearest verified one, as fog goes with the
//! face it floats over): the boxes of a right grouping that drops nothing. The gap between
//! the two is what the unverified points cost; a grouping that leaves fog out (HDBSCAN's
//! noise) can score above the twin, so it is a reference, not a bound.

use crate::cluster::spatial::NearestPoints;
use crate::data::{DataError, Dataset, Split};
use crate::field::points::SurfacePoints;

/// A point counts as seen at a pixel when its depth is within this many voxels of the
/// ground-truth depth there.
pub const DEPTH_TOLERANCE_VOXELS: f32 = 1.5;

/// The ground-truth object of each point (0: no training view sees it), by majority over the
/// training views that have instance and depth images. `None` when no training view has both.
pub fn ground_truth_labels(
    data: &Dataset,
    points: &SurfacePoints,
) -> Result<Option<Vec<u16>>, DataError> {
    let n = points.positions.len();
    let objects = data.gt_objects.iter().map(|o| o.id).max().unwrap_or(0) as usize + 1;
    let mut votes = vec![0u32; n * objects];
    let mut views = 0;
    let tolerance = DEPTH_TOLERANCE_VOXELS * points.voxel_size;
    for frame in data.frames_in(Split::Train) {
        let (Some(depth), Some(ids)) = (data.load_depth(frame)?, data.load_instance(frame)?) else {
            continue;
        };
        views += 1;
        let k = frame.camera.intrinsics;
        for (i, &p) in points.positions.iter().enumerate() {
            let (u, v, z) = frame.camera.project(p);
            if !(z > 1e-4 && u >= 0.0 && v >= 0.0 && u < k.w as f32 && v < k.h as f32) {
                continue;
            }
            let j = v as usize * k.w as usize + u as usize;
            let id = ids[j] as usize;
            if id != 0 && id < objects && (depth[j] - z).abs() <= tolerance {
                votes[i * objects + id] += 1;
            }
        }
    }
    if views == 0 {
        return Ok(None);
    }
    Ok(Some(
        votes
            .chunks_exact(objects)
            .map(|v| {
                let (id, &count) = v
                    .iter()
                    .enumerate()
                    .max_by_key(|&(id, &c)| (c, std::cmp::Reverse(id)))
                    .unwrap_or((0, &0));
                if count > 0 { id as u16 } else { 0 }
            })
            .collect(),
    ))
}

/// An unverified point (label 0) within this many metres of a verified one takes its label.
pub const NEAREST_LABEL_REACH_M: f32 = 0.03;

/// `labels` with each unlabelled point given the label of the nearest labelled point within
/// `NEAREST_LABEL_REACH_M` (ties to the lower index); points with none in reach stay 0.
pub fn nearest_labels(points: &SurfacePoints, labels: &[u16]) -> Vec<u16> {
    let labelled = NearestPoints::new(&points.positions, NEAREST_LABEL_REACH_M, |i| labels[i] != 0);
    points
        .positions
        .iter()
        .zip(labels)
        .map(|(&p, &l)| match l {
            0 => labelled.nearest(p).map_or(0, |j| labels[j as usize]),
            l => l,
        })
        .collect()
}

/// One instance per ground-truth object: the points labelled with it.
pub fn perfect_grouping(labels: &[u16]) -> Vec<Vec<u32>> {
    let objects = labels.iter().copied().max().unwrap_or(0) as usize;
    let mut groups = vec![Vec::new(); objects + 1];
    for (i, &id) in labels.iter().enumerate() {
        groups[id as usize].push(i as u32);
    }
    groups
        .into_iter()
        .skip(1)
        .filter(|g| !g.is_empty())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_are_grouped_by_their_label_and_unlabelled_ones_dropped() {
        let groups = perfect_grouping(&[2, 0, 1, 2, 0, 1, 3]);
        assert_eq!(groups, vec![vec![2, 5], vec![0, 3], vec![6]]);
        assert!(perfect_grouping(&[0, 0]).is_empty());
    }

    #[test]
    fn unlabelled_points_take_the_nearest_label_in_reach() {
        use glam::Vec3;
        let points = SurfacePoints::bare(
            vec![
                Vec3::ZERO,                 // labelled 1
                Vec3::new(0.05, 0.0, 0.0),  // labelled 2
                Vec3::new(0.02, 0.0, 0.0),  // nearer 1 (0.02) than 2 (0.03)
                Vec3::new(0.034, 0.0, 0.0), // nearer 2 (0.016)
                Vec3::new(0.0, 0.0, 0.2),   // nothing in reach
                Vec3::new(0.0, 0.029, 0.0), // in reach of 1 across a cell boundary
            ],
            0.005,
        );
        assert_eq!(
            nearest_labels(&points, &[1, 2, 0, 0, 0, 0]),
            vec![1, 2, 1, 2, 0, 1]
        );
        assert_eq!(nearest_labels(&points, &[0; 6]), vec![0; 6]);
    }
}
