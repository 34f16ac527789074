//! Clustering of the surface points per feature level (coarse, mid, fine) with HDBSCAN
//! (hdbscan-rs): features scaled to unit length, averaged over a small spatial neighbourhood
//! and standardised per channel, at most `max_points` points clustered
//! (a seeded sample), the rest assigned to the nearest cluster centroid when they lie within
//! 1.5 times that cluster's radius, then each cluster cut into spatially connected parts (floaters and
//! parts smaller than `min_cluster_size` become noise). See docs/tree.md.

pub(crate) mod spatial;

use std::time::Instant;

use hdbscan_rs::{Hdbscan, HdbscanParams};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::base::Level;
use crate::field::points::SurfacePoints;
use crate::rng::Rng;

pub use spatial::{CellMap, cell_of, smooth_features, split_disconnected};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClusterSettings {
    /// HDBSCAN's smallest cluster, in points (surface voxels: 40 is a 3 x 3 cm patch at 5 mm).
    pub min_cluster_size: usize,
    /// HDBSCAN's density estimate neighbourhood.
    pub min_samples: usize,
    /// HDBSCAN's cluster_selection_epsilon, in standardised feature units.
    pub selection_epsilon: f64,
    /// HDBSCAN may select the root (all points one cluster) when it is more stable than its
    /// children. On by default: off, mug_behind_box's coarse and mid levels separate the box
    /// from the mug (Table II coarse / mid 0.290 -> 0.739 / 0.838) but leave most of the box's points
    /// as noise (mask recall 0), and INGRID's instances barely change (0.723 -> 0.739).
    pub allow_single_cluster: bool,
    /// Points clustered by HDBSCAN; the others are assigned to the nearest cluster.
    pub max_points: usize,
    /// Two points of a cluster are connected when at most this many voxels apart (0: no split).
    pub connect_voxels: u32,
    /// Scale each feature vector to unit length before smoothing and standardising.
    pub unit_length: bool,
    /// Average each point's features over the points this many voxels around (0: off).
    pub smooth_voxels: u32,
    /// Neighbours whose (unit) feature vector lies farther than this are left out of the mean.
    pub smooth_max_distance: f32,
    pub seed: u64,
}

impl Default for ClusterSettings {
    fn default() -> Self {
        Self {
            min_cluster_size: 40,
            min_samples: 30,
            selection_epsilon: 0.0,
            allow_single_cluster: true,
            max_points: 30_000,
            connect_voxels: 2,
            unit_length: true,
            smooth_voxels: 2,
            smooth_max_distance: 1.0,
            seed: 0,
        }
    }
}

/// The clusters of one level.
#[derive(Debug, Clone, Serialize)]
pub struct LevelClusters {
    pub level: Level,
    /// Per point: cluster index (0 is the largest), or -1 for noise.
    #[serde(skip)]
    pub labels: Vec<i32>,
    pub clusters: usize,
    pub noise_points: usize,
    /// How many points HDBSCAN itself saw.
    pub sampled_points: usize,
    pub seconds: f64,
    /// Why the level gave no clusters, when it gave none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl LevelClusters {
    /// The point indices of each cluster.
    pub fn members(&self) -> Vec<Vec<u32>> {
        let mut out = vec![Vec::new(); self.clusters];
        for (i, &l) in self.labels.iter().enumerate() {
            if l >= 0 {
                out[l as usize].push(i as u32);
            }
        }
        out
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ClusterError {
    #[error(
        "no surface points to cluster: the field is empty (did the fit fail, or is the surface threshold too high?)"
    )]
    NoPoints,
    #[error("the surface points carry no feature vectors: fit with --feature-dim greater than 0")]
    NoFeatures,
    #[error("cluster settings: {0}")]
    Settings(String),
    #[error("HDBSCAN on the {level} level: {message}")]
    Hdbscan { level: Level, message: String },
}

impl ClusterSettings {
    pub fn check(&self) -> Result<(), ClusterError> {
        let bad = |m: String| Err(ClusterError::Settings(m));
        if self.min_cluster_size < 2 {
            return bad(format!("min_cluster_size {} < 2", self.min_cluster_size));
        }
        if self.min_samples < 1 {
            return bad("min_samples must be at least 1".into());
        }
        if self.selection_epsilon.is_nan() || self.selection_epsilon < 0.0 {
            return bad(format!("selection_epsilon {} < 0", self.selection_epsilon));
        }
        if self.max_points < self.min_cluster_size.max(self.min_samples) {
            return bad(format!(
                "max_points {} is below min_cluster_size / min_samples",
                self.max_points
            ));
        }
        Ok(())
    }
}

/// Clusters every level of `points` (levels in parallel).
pub fn cluster_points(
    points: &SurfacePoints,
    settings: &ClusterSettings,
) -> Result<Vec<LevelClusters>, ClusterError> {
    settings.check()?;
    if points.positions.is_empty() {
        return Err(ClusterError::NoPoints);
    }
    if points.dim == 0 {
        return Err(ClusterError::NoFeatures);
    }
    let start = Instant::now();
    let smoothed = SurfacePoints {
        features: smooth_features(
            points,
            settings.smooth_voxels,
            settings.smooth_max_distance,
            settings.unit_length,
        ),
        ..points.clone()
    };
    let smoothing = start.elapsed().as_secs_f64();
    Level::ALL
        .into_par_iter()
        .map(|level| {
            let start = Instant::now();
            let features = level_features(&smoothed, level.index());
            let (labels, sampled, note) = cluster_features(&features, points.dim, settings)
                .map_err(|message| ClusterError::Hdbscan { level, message })?;
            let labels = split_disconnected(points, &labels, settings);
            Ok(summarise(
                level,
                labels,
                sampled,
                note,
                smoothing + start.elapsed().as_secs_f64(),
            ))
        })
        .collect()
}

fn summarise(
    level: Level,
    labels: Vec<i32>,
    sampled_points: usize,
    note: Option<String>,
    seconds: f64,
) -> LevelClusters {
    let clusters = labels.iter().map(|&l| l + 1).max().unwrap_or(0) as usize;
    let note = note.or_else(|| (clusters == 0).then(|| "no cluster".into()));
    LevelClusters {
        level,
        noise_points: labels.iter().filter(|&&l| l < 0).count(),
        labels,
        clusters,
        sampled_points,
        seconds,
        note,
    }
}

/// The `dim` features of `level`, point-major.
fn level_features(points: &SurfacePoints, level: usize) -> Vec<f32> {
    let d = points.dim;
    (0..points.positions.len())
        .flat_map(|i| {
            let start = (i * 3 + level) * d;
            points.features[start..start + d].iter().copied()
        })
        .collect()
}

/// HDBSCAN labels of `features` (n x dim), -1 for noise; the sample size; a note when the
/// features cannot be clustered (constant).
pub fn cluster_features(
    features: &[f32],
    dim: usize,
    settings: &ClusterSettings,
) -> Result<(Vec<i32>, usize, Option<String>), String> {
    let n = features.len() / dim.max(1);
    let standard = standardise(features, dim);
    let dims_kept = standard.len() / n.max(1);
    if dims_kept == 0 {
        return Ok((
            vec![-1; n],
            0,
            Some("features are constant: no clusters".into()),
        ));
    }
    if n < settings.min_cluster_size {
        let note = format!("{n} points, fewer than min_cluster_size");
        return Ok((vec![-1; n], 0, Some(note)));
    }
    let sample = sample_indices(n, settings.max_points, settings.seed);
    let rows: Vec<f64> = sample
        .iter()
        .flat_map(|&i| standard[i * dims_kept..(i + 1) * dims_kept].iter().copied())
        .collect();
    let view = ndarray::ArrayView2::from_shape((sample.len(), dims_kept), &rows)
        .map_err(|e| e.to_string())?;
    let params = HdbscanParams {
        min_cluster_size: settings.min_cluster_size,
        min_samples: Some(settings.min_samples.min(sample.len())),
        cluster_selection_epsilon: settings.selection_epsilon,
        allow_single_cluster: settings.allow_single_cluster,
        ..Default::default()
    };
    let mut sample_labels = Hdbscan::new(params)
        .fit_predict(&view)
        .map_err(|e| e.to_string())?;
    // With one blob EOM selects the root, and hdbscan-rs (as scikit-learn) then labels only
    // the points at the root's densest level, often a handful or none: the blob is one
    // cluster (floaters are cut off by the spatial split).
    let mut note = None;
    if sample_labels.iter().all(|&l| l <= 0) {
        sample_labels.iter_mut().for_each(|l| *l = 0);
        note = Some("HDBSCAN selected the root: all points form one cluster".to_string());
    }
    let mut labels = vec![-1; n];
    for (&i, &l) in sample.iter().zip(&sample_labels) {
        labels[i] = l;
    }
    if sample.len() < n {
        assign_to_nearest(&standard, dims_kept, &sample, &mut labels);
    }
    Ok((labels, sample.len(), note))
}

const RADIUS_MARGIN: f64 = 1.5;

/// Per-channel z-scores as f64, channels with (near) zero spread dropped.
fn standardise(features: &[f32], dim: usize) -> Vec<f64> {
    let n = features.len() / dim.max(1);
    let stats: Vec<(usize, f64, f64)> = (0..dim)
        .filter_map(|c| {
            let column = || (0..n).map(|i| features[i * dim + c] as f64);
            let mean = column().sum::<f64>() / n.max(1) as f64;
            let var = column().map(|x| (x - mean).powi(2)).sum::<f64>() / n.max(1) as f64;
            (var.sqrt() > 1e-6).then(|| (c, mean, var.sqrt()))
        })
        .collect();
    (0..n)
        .flat_map(|i| {
            stats
                .iter()
                .map(move |&(c, mean, sd)| (features[i * dim + c] as f64 - mean) / sd)
        })
        .collect()
}

/// All of 0..n when n <= max, else `max` distinct indices drawn with the seed, sorted.
fn sample_indices(n: usize, max: usize, seed: u64) -> Vec<usize> {
    let mut all: Vec<usize> = (0..n).collect();
    if n <= max {
        return all;
    }
    let mut rng = Rng::new(seed);
    for i in 0..max {
        let j = i + (rng.next_u64() % (n - i) as u64) as usize;
        all.swap(i, j);
    }
    all.truncate(max);
    all.sort_unstable();
    all
}

/// Points outside the sample join the cluster with the nearest centroid if they lie within
/// 1.5 times that cluster's radius (its farthest sampled member: a sample's farthest member
/// underestimates the cluster's); otherwise they stay noise.
fn assign_to_nearest(standard: &[f64], dim: usize, sample: &[usize], labels: &mut [i32]) {
    let clusters = labels.iter().map(|&l| l + 1).max().unwrap_or(0) as usize;
    if clusters == 0 {
        return;
    }
    let row = |i: usize| &standard[i * dim..(i + 1) * dim];
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
    let mut centroids = vec![0.0f64; clusters * dim];
    let mut counts = vec![0usize; clusters];
    for &i in sample {
        if let Ok(l) = usize::try_from(labels[i]) {
            counts[l] += 1;
            for (c, x) in centroids[l * dim..(l + 1) * dim].iter_mut().zip(row(i)) {
                *c += x;
            }
        }
    }
    for (l, &count) in counts.iter().enumerate() {
        centroids[l * dim..(l + 1) * dim]
            .iter_mut()
            .for_each(|c| *c /= count.max(1) as f64);
    }
    let centroid = |l: usize| &centroids[l * dim..(l + 1) * dim];
    let mut radius2 = vec![0.0f64; clusters];
    for &i in sample {
        if let Ok(l) = usize::try_from(labels[i]) {
            radius2[l] = radius2[l].max(dist2(row(i), centroid(l)));
        }
    }
    let in_sample: std::collections::HashSet<usize> = sample.iter().copied().collect();
    let assigned: Vec<(usize, i32)> = (0..labels.len())
        .into_par_iter()
        .filter(|i| !in_sample.contains(i))
        .map(|i| {
            let (best, d2) = (0..clusters)
                .map(|l| (l, dist2(row(i), centroid(l))))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((0, f64::INFINITY));
            let inside = d2 <= RADIUS_MARGIN * RADIUS_MARGIN * radius2[best];
            (i, if inside { best as i32 } else { -1 })
        })
        .collect();
    for (i, l) in assigned {
        labels[i] = l;
    }
}

#[cfg(test)]
mod tests;
