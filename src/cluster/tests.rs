use glam::Vec3;

use super::*;
use crate::rng::Rng;

/// A 12 x 12 patch of surface points (5 mm apart) at each centre, with feature vectors near
/// `feature[k]` (unit-scale noise 0.05) at every level.
fn patches(centres: &[Vec3], feature: &[usize], dim: usize, seed: u64) -> SurfacePoints {
    let mut rng = Rng::new(seed);
    let means: Vec<Vec<f32>> = (0..4)
        .map(|_| (0..dim).map(|_| 2.0 * rng.f32() - 1.0).collect())
        .collect();
    let mut p = SurfacePoints {
        dim,
        voxel_size: 0.005,
        ..Default::default()
    };
    for (&c, &f) in centres.iter().zip(feature) {
        for i in 0..144 {
            let q = c + Vec3::new((i % 12) as f32, (i / 12) as f32, 0.0) * 0.005;
            p.positions.push(q);
            p.normals.push(Vec3::Z);
            p.voxels.push(p.voxels.len() as u32);
            for _ in 0..3 {
                p.features
                    .extend(means[f].iter().map(|m| m + 0.05 * (2.0 * rng.f32() - 1.0)));
            }
        }
    }
    p
}

/// Every patch lies in one cluster of its own.
fn assert_one_cluster_per_patch(labels: &[i32], patches: usize) {
    let mut seen = Vec::new();
    for k in 0..patches {
        let l = &labels[k * 144..(k + 1) * 144];
        assert!(l.iter().all(|&x| x == l[0] && x >= 0), "patch {k}: {l:?}");
        assert!(!seen.contains(&l[0]), "patch {k} shares cluster {}", l[0]);
        seen.push(l[0]);
    }
}

#[test]
fn separate_feature_blobs_become_separate_clusters() {
    let centres = [Vec3::ZERO, Vec3::X * 0.2, Vec3::Y * 0.2];
    let points = patches(&centres, &[0, 1, 2], 8, 1);
    let levels = cluster_points(&points, &ClusterSettings::default()).unwrap();
    assert_eq!(levels.len(), 3);
    for level in &levels {
        assert_eq!(level.clusters, 3, "{}", level.level);
        assert_one_cluster_per_patch(&level.labels, 3);
    }
}

#[test]
fn points_beyond_the_sample_join_their_cluster() {
    let centres = [Vec3::ZERO, Vec3::X * 0.2, Vec3::Y * 0.2];
    let points = patches(&centres, &[0, 1, 2], 8, 2);
    let settings = ClusterSettings {
        max_points: 150,
        ..Default::default()
    };
    let level = &cluster_points(&points, &settings).unwrap()[1];
    assert_eq!(level.sampled_points, 150);
    assert_one_cluster_per_patch(&level.labels, 3);
}

#[test]
fn a_feature_cluster_in_two_places_is_cut_in_two() {
    // patches 0 and 1 share features but lie 20 cm apart
    let centres = [Vec3::ZERO, Vec3::X * 0.2, Vec3::Y * 0.2];
    let points = patches(&centres, &[0, 0, 1], 8, 3);
    let level = &cluster_points(&points, &ClusterSettings::default()).unwrap()[0];
    assert_one_cluster_per_patch(&level.labels, 3);
    let joined = ClusterSettings {
        connect_voxels: 0,
        ..Default::default()
    };
    let level = &cluster_points(&points, &joined).unwrap()[0];
    assert_eq!(level.clusters, 2);
    assert_eq!(level.labels[0], level.labels[144]);
}

#[test]
fn constant_features_give_no_clusters_and_say_why() {
    let mut points = patches(&[Vec3::ZERO, Vec3::X * 0.2], &[0, 1], 4, 4);
    points.features.iter_mut().for_each(|f| *f = 0.5);
    for level in cluster_points(&points, &ClusterSettings::default()).unwrap() {
        assert_eq!(level.clusters, 0);
        assert!(level.labels.iter().all(|&l| l == -1));
        assert!(level.note.unwrap().contains("constant"));
    }
}

#[test]
fn empty_or_featureless_points_are_errors() {
    let settings = ClusterSettings::default();
    let empty = SurfacePoints::default();
    assert!(matches!(
        cluster_points(&empty, &settings),
        Err(ClusterError::NoPoints)
    ));
    let mut bare = patches(&[Vec3::ZERO], &[0], 4, 5);
    bare.dim = 0;
    bare.features.clear();
    assert!(matches!(
        cluster_points(&bare, &settings),
        Err(ClusterError::NoFeatures)
    ));
    let tiny = ClusterSettings {
        min_cluster_size: 1,
        ..Default::default()
    };
    assert!(matches!(
        cluster_points(&bare, &tiny),
        Err(ClusterError::Settings(_))
    ));
}

#[test]
fn one_blob_is_one_cluster() {
    let points = patches(&[Vec3::ZERO, Vec3::X * 0.02], &[0, 0], 8, 6);
    let level = &cluster_points(&points, &ClusterSettings::default()).unwrap()[1];
    assert_eq!(level.clusters, 1, "{:?}", level.note);
    assert!(level.labels.iter().all(|&l| l == 0));
}
