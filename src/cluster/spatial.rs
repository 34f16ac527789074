//! Spatial connectivity of clusters: a feature cluster that falls into separate pieces in
//! space (two look-alike objects apart, or floaters of a noisy field) is not one instance.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use glam::{IVec3, Vec3};
use rayon::prelude::*;

use super::ClusterSettings;
use crate::field::points::SurfacePoints;
use crate::union_find::UnionFind;

/// A hash map keyed by lattice cells with a multiply-xor hash: the spatial split looks up
/// millions of neighbours, where std's SipHash dominated the time (55 s for 1M points).
pub type CellMap<V> = HashMap<IVec3, V, BuildHasherDefault<CellHasher>>;

#[derive(Default)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u32(b as u32);
        }
    }
    fn write_i32(&mut self, i: i32) {
        self.write_u32(i as u32);
    }
    fn write_u32(&mut self, i: u32) {
        self.0 = (self.0.rotate_left(5) ^ i as u64).wrapping_mul(0x51_7C_C1_B7_27_22_0A_95);
    }
}

/// Integer cell of a point on a lattice of `cell` metres.
pub fn cell_of(p: Vec3, cell: f32) -> IVec3 {
    (p / cell).round().as_ivec3()
}

/// Points filed by lattice cells of the search reach, for nearest-point queries within it.
pub struct NearestPoints<'a> {
    positions: &'a [Vec3],
    reach: f32,
    cells: CellMap<Vec<u32>>,
}

impl<'a> NearestPoints<'a> {
    /// The points of `positions` for which `keep` holds, searched within `reach` metres.
    pub fn new(positions: &'a [Vec3], reach: f32, keep: impl Fn(usize) -> bool) -> Self {
        let mut cells: CellMap<Vec<u32>> = CellMap::default();
        for (i, &p) in positions.iter().enumerate() {
            if keep(i) {
                cells.entry(cell_of(p, reach)).or_default().push(i as u32);
            }
        }
        Self {
            positions,
            reach,
            cells,
        }
    }

    /// The index of the kept point nearest to `p` within the reach (ties to the lower index).
    pub fn nearest(&self, p: Vec3) -> Option<u32> {
        let c = cell_of(p, self.reach);
        let reach2 = self.reach * self.reach;
        let mut best: Option<(f32, u32)> = None;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let Some(near) = self.cells.get(&(c + IVec3::new(dx, dy, dz))) else {
                        continue;
                    };
                    for &j in near {
                        let d2 = self.positions[j as usize].distance_squared(p);
                        if d2 <= reach2 && best.is_none_or(|b| (d2, j) < b) {
                            best = Some((d2, j));
                        }
                    }
                }
            }
        }
        best.map(|(_, j)| j)
    }
}

/// Each point's features (all levels) averaged over the points within `radius` voxels per axis
/// (itself included), every vector scaled to unit length first when `unit_length`: a
/// per-voxel feature field scatters around the value its rendered rays were trained to, and
/// the neighbourhood mean removes most of that scatter (on ycb_clutter at 1,000 steps the
/// within-object spread of unit mid features is 0.4-0.7 against centroid distances of 1.0-1.5).
///
/// Edge-preserving (bilateral): per level, a neighbour counts only when its vector lies within
/// `max_distance` of the point's own, so the contact face of two objects does not become a
/// strip of blended features that clusters on its own.
pub fn smooth_features(
    points: &SurfacePoints,
    radius: u32,
    max_distance: f32,
    unit_length: bool,
) -> Vec<f32> {
    let d = points.dim;
    let vectors = 3; // levels
    let mut source = points.features.clone();
    if unit_length {
        for f in source.chunks_exact_mut(d.max(1)) {
            let len = f.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
            f.iter_mut().for_each(|x| *x /= len);
        }
    }
    if radius == 0 {
        return source;
    }
    let mut cells: CellMap<Vec<u32>> = CellMap::default();
    for (i, &p) in points.positions.iter().enumerate() {
        cells
            .entry(cell_of(p, points.voxel_size))
            .or_default()
            .push(i as u32);
    }
    let r = radius as i32;
    let width = vectors * d;
    let mut out = vec![0.0f32; source.len()];
    out.par_chunks_mut(width).enumerate().for_each(|(i, acc)| {
        let c = cell_of(points.positions[i], points.voxel_size);
        let own = &source[i * width..(i + 1) * width];
        let mut n = [0u32; 3];
        for dz in -r..=r {
            for dy in -r..=r {
                for dx in -r..=r {
                    for &j in cells
                        .get(&(c + IVec3::new(dx, dy, dz)))
                        .into_iter()
                        .flatten()
                    {
                        let other = &source[j as usize * width..(j as usize + 1) * width];
                        for (level, count) in n.iter_mut().enumerate() {
                            let span = level * d..(level + 1) * d;
                            let dist2: f32 = own[span.clone()]
                                .iter()
                                .zip(&other[span.clone()])
                                .map(|(a, b)| (a - b) * (a - b))
                                .sum();
                            if dist2 <= max_distance * max_distance {
                                acc[span.clone()]
                                    .iter_mut()
                                    .zip(&other[span])
                                    .for_each(|(a, x)| *a += x);
                                *count += 1;
                            }
                        }
                    }
                }
            }
        }
        for (level, chunk) in acc.chunks_mut(d.max(1)).enumerate() {
            chunk.iter_mut().for_each(|a| *a /= n[level].max(1) as f32);
        }
    });
    out
}

/// `labels` with every cluster cut into its connected pieces (points at most
/// `connect_voxels` voxels apart per axis are neighbours); pieces smaller than
/// `min_cluster_size` become noise (-1); the pieces are renumbered largest first.
pub fn split_disconnected(
    points: &SurfacePoints,
    labels: &[i32],
    settings: &ClusterSettings,
) -> Vec<i32> {
    let r = settings.connect_voxels as i32;
    let mut sets = UnionFind::new(labels.len());
    if r > 0 {
        let mut cells: CellMap<usize> = CellMap::default();
        for (i, _) in labels.iter().enumerate().filter(|(_, l)| **l >= 0) {
            // points sharing a cell (duplicates) join its first point
            let first = *cells
                .entry(cell_of(points.positions[i], points.voxel_size))
                .or_insert(i);
            if labels[first] == labels[i] {
                sets.union(first, i);
            }
        }
        // half the neighbourhood suffices: the other half finds each pair from its side
        let offsets: Vec<IVec3> = (-r..=r)
            .flat_map(|z| (-r..=r).flat_map(move |y| (-r..=r).map(move |x| IVec3::new(x, y, z))))
            .filter(|d| d.to_array() > [0, 0, 0])
            .collect();
        for (&c, &i) in &cells {
            for &d in &offsets {
                if let Some(&j) = cells.get(&(c + d))
                    && labels[j] == labels[i]
                {
                    sets.union(i, j);
                }
            }
        }
    } else {
        // one piece per cluster: join every point to its cluster's first point
        let mut first: HashMap<i32, usize> = HashMap::new();
        for (i, &l) in labels.iter().enumerate().filter(|(_, l)| **l >= 0) {
            let f = *first.entry(l).or_insert(i);
            sets.union(f, i);
        }
    }
    let mut sizes: HashMap<usize, usize> = HashMap::new();
    for (i, &l) in labels.iter().enumerate() {
        if l >= 0 {
            *sizes.entry(sets.find(i)).or_default() += 1;
        }
    }
    let mut pieces: Vec<(usize, usize)> = sizes
        .into_iter()
        .filter(|&(_, n)| n >= settings.min_cluster_size)
        .collect();
    pieces.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let index: HashMap<usize, i32> = pieces
        .iter()
        .enumerate()
        .map(|(k, &(root, _))| (root, k as i32))
        .collect();
    (0..labels.len())
        .map(|i| {
            if labels[i] < 0 {
                return -1;
            }
            index.get(&sets.find(i)).copied().unwrap_or(-1)
        })
        .collect()
}
