//! Spatial connectivity of clusters: a feature cluster that falls into separate pieces in
//! space (two look-alike objects apart, or floaters of a noisy field) is not one instance.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use glam::{IVec3, Vec3};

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
