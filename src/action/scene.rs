//! What the sweep renders: the field's object voxels split among the tree's leaves, pooled
//! into coarse cells (`cell_voxels` field voxels per edge) that each hold the density and
//! visibility of the leaf that owns most of them and of everything else.

use std::collections::VecDeque;

use glam::Vec3;

use crate::field::GeometryField;
use crate::field::grid::GridParams;
use crate::field::points::SurfacePoints;
use crate::field::ray::softplus;
use crate::tree::Tree;
use crate::visibility::VisibilityField;

/// No leaf owns the cell.
pub const NO_LEAF: u32 = u32::MAX;

/// One coarse cell: the shares of the two leaves with the most density in it and of the
/// rest (a third leaf's share, rare at 1 cm, joins the rest and stays put). Keep in sync with
/// `Cell` in shaders/sweep.wgsl (32 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Cell {
    /// Extinction (1/m) of leaf `owner_a`'s voxels and their mean visibility; likewise b.
    pub sigma_a: f32,
    pub u_a: f32,
    pub sigma_b: f32,
    pub u_b: f32,
    /// Extinction (1/m) of all other voxels, and the mean visibility of their object voxels
    /// (voxels off the objects count as seen).
    pub sigma_rest: f32,
    pub u_rest: f32,
    pub owner_a: u32,
    pub owner_b: u32,
}
const _: () = assert!(std::mem::size_of::<Cell>() == 32);

/// A leaf as the sweep sees it.
#[derive(Debug, Clone)]
pub struct SweepLeaf {
    /// The tree node.
    pub node: usize,
    /// Its object voxels (field voxel indices), for the collision test.
    pub voxels: Vec<u32>,
    /// World box of those voxels.
    pub bbox: (Vec3, Vec3),
}

#[derive(Debug, Clone)]
pub struct SweepScene {
    /// The coarse grid (cell centres on its lattice).
    pub grid: GridParams,
    pub cells: Vec<Cell>,
    pub leaves: Vec<SweepLeaf>,
    /// The field's grid, solid voxels and which leaf (index into `leaves`) owns each.
    pub fine: GridParams,
    pub solid: Vec<bool>,
    pub owner: Vec<u32>,
    /// Per leaf: the leaves that move when it moves (itself and what rests on it).
    pub groups: Vec<Vec<usize>>,
}

/// A leaf rests on another when at least this many of its voxels sit right above the other's.
pub const SUPPORT_VOXELS: usize = 8;

impl SweepScene {
    /// Bitset of each leaf's group, `words()` u32 per leaf (the kernel's `moves`).
    pub fn group_bits(&self) -> Vec<u32> {
        let words = self.words();
        let mut bits = vec![0u32; self.leaves.len().max(1) * words];
        for (k, group) in self.groups.iter().enumerate() {
            for &m in group {
                bits[k * words + m / 32] |= 1 << (m % 32);
            }
        }
        bits
    }

    pub fn words(&self) -> usize {
        self.leaves.len().div_ceil(32).max(1)
    }

    /// Whether moving leaf `k` moves the voxels that leaf `owner` owns.
    pub fn moves(&self, k: usize, owner: u32) -> bool {
        (owner as usize) < self.leaves.len() && self.groups[k].contains(&(owner as usize))
    }

    /// World box of every cell with density (half a cell around the cell centres).
    pub fn occupied(&self) -> (Vec3, Vec3) {
        let g = &self.grid;
        let [nx, ny, _] = g.dims;
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for (i, c) in self.cells.iter().enumerate() {
            if c.sigma_a + c.sigma_b + c.sigma_rest > 0.0 {
                let i = i as u32;
                let p = Vec3::new(
                    (i % nx) as f32,
                    ((i / nx) % ny) as f32,
                    (i / (nx * ny)) as f32,
                );
                let p = g.min() + p * g.voxel_size;
                (lo, hi) = (lo.min(p), hi.max(p));
            }
        }
        let half = Vec3::splat(0.5 * g.voxel_size);
        (lo - half, hi + half)
    }

    /// World box of the voxels moving with leaf `k`.
    /// The node ids of the other leaves that move with leaf `k`.
    pub fn carried_nodes(&self, k: usize) -> Vec<usize> {
        self.groups[k]
            .iter()
            .filter(|&&m| m != k)
            .map(|&m| self.leaves[m].node)
            .collect()
    }

    pub fn group_bbox(&self, k: usize) -> (Vec3, Vec3) {
        self.groups[k].iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &m| (lo.min(self.leaves[m].bbox.0), hi.max(self.leaves[m].bbox.1)),
        )
    }
}

impl SweepScene {
    /// Splits the object voxels of `field` among the leaves of `tree` (each object voxel goes
    /// to the leaf of its nearest surface point, by breadth-first growth through object
    /// voxels; voxels nearest a point outside every leaf go to none) and pools them.
    pub fn build(
        field: &GeometryField,
        shift: f32,
        surface_alpha: f32,
        vis: &VisibilityField,
        points: &SurfacePoints,
        tree: &Tree,
        cell_voxels: u32,
    ) -> Self {
        let fine = field.grid;
        let solid = field.solid(shift, surface_alpha);
        let leaf_nodes = action_targets(tree);
        let owner = grow_owners(&fine, &solid, points, tree, &leaf_nodes);
        let mut leaves: Vec<SweepLeaf> = leaf_nodes
            .iter()
            .map(|&node| SweepLeaf {
                node,
                voxels: Vec::new(),
                bbox: (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            })
            .collect();
        let [nx, ny, _] = fine.dims;
        for (v, &o) in owner.iter().enumerate() {
            if o != NO_LEAF {
                let leaf = &mut leaves[o as usize];
                leaf.voxels.push(v as u32);
                let (x, y, z) = (v as u32 % nx, (v as u32 / nx) % ny, v as u32 / (nx * ny));
                let p = fine.min() + Vec3::new(x as f32, y as f32, z as f32) * fine.voxel_size;
                leaf.bbox = (leaf.bbox.0.min(p), leaf.bbox.1.max(p));
            }
        }
        let half = Vec3::splat(0.5 * fine.voxel_size);
        for leaf in &mut leaves {
            leaf.bbox = (leaf.bbox.0 - half, leaf.bbox.1 + half);
        }
        let (grid, cells) = pool(field, shift, vis, &owner, leaves.len(), cell_voxels.max(1));
        let within: Vec<Vec<usize>> = leaf_nodes
            .iter()
            .map(|&t| {
                (0..leaf_nodes.len())
                    .filter(|&m| is_descendant(tree, leaf_nodes[m], t))
                    .collect()
            })
            .collect();
        let groups = support_groups(&fine, &owner, &within);
        Self {
            grid,
            cells,
            leaves,
            fine,
            solid,
            owner,
            groups,
        }
    }
}

/// Each leaf with everything resting on it, transitively: leaf m rests on leaf k when at least
/// `SUPPORT_VOXELS` of m's voxels have one of k's voxels below them (one or two layers down,
/// at most one voxel sideways; leaves beyond the 64th are not tested) and m's lowest
/// voxel lies more than 2 voxels above k's (side-by-side objects on the table share vertical
/// neighbours along their contact face, but neither carries the other). What rests on a moved
/// object moves with it, as in the robot's simulated world.
fn support_groups(g: &GridParams, owner: &[u32], within: &[Vec<usize>]) -> Vec<Vec<usize>> {
    let leaves = within.len();
    let [nx, ny, _] = g.dims.map(|d| d as usize);
    let layer = nx * ny;
    let mut on = vec![vec![0usize; leaves]; leaves]; // on[m][k]: m's voxels right above k's
    let mut lowest = vec![usize::MAX; leaves];
    for (v, &o) in owner.iter().enumerate() {
        if (o as usize) < leaves {
            lowest[o as usize] = lowest[o as usize].min(v / layer);
        }
        let m = o as usize;
        if m >= leaves {
            continue;
        }
        // the leaves below: one or two layers down, within one voxel sideways
        let (x, y, z) = (v % nx, (v / nx) % ny, v / layer);
        let mut below = [false; 64];
        for dz in 1..=2usize.min(z) {
            for yy in y.saturating_sub(1)..=(y + 1).min(ny - 1) {
                for xx in x.saturating_sub(1)..=(x + 1).min(nx - 1) {
                    let k = owner[(z - dz) * layer + yy * nx + xx] as usize;
                    if k < leaves && k != m && k < 64 {
                        below[k] = true;
                    }
                }
            }
        }
        for (k, &b) in below.iter().enumerate().take(leaves) {
            on[m][k] += b as usize;
        }
    }
    let rests_on = |m: usize, k: usize| on[m][k] >= SUPPORT_VOXELS && lowest[m] > lowest[k] + 2;
    (0..leaves)
        .map(|k| {
            let mut group = vec![k];
            group.extend(&within[k]);
            let mut i = 0;
            while i < group.len() {
                let base = group[i];
                for m in 0..leaves {
                    if rests_on(m, base) && !group.contains(&m) {
                        group.push(m);
                    }
                }
                i += 1;
            }
            group.sort_unstable();
            group
        })
        .collect()
}

/// A target whose leaves cover less than this fraction of its points is a target itself.
pub const MIN_LEAF_COVER: f32 = 0.5;

/// What an action can move: every leaf, and every node whose leaves cover less than
/// `MIN_LEAF_COVER` of its points (a mug whose only child is its handle, a box with a printed
/// panel): moving such a node moves its descendants too. Ascending ids: parents first.
pub fn action_targets(tree: &Tree) -> Vec<usize> {
    tree.nodes
        .iter()
        .filter(|n| {
            if n.is_leaf() {
                return true;
            }
            let mut covered = std::collections::HashSet::new();
            let mut stack = n.children.clone();
            while let Some(c) = stack.pop() {
                if tree.nodes[c].is_leaf() {
                    covered.extend(tree.nodes[c].points.iter().copied());
                }
                stack.extend(&tree.nodes[c].children);
            }
            (covered.len() as f32) < MIN_LEAF_COVER * n.points.len() as f32
        })
        .map(|n| n.id)
        .collect()
}

/// Whether `node` lies strictly below `ancestor`.
fn is_descendant(tree: &Tree, node: usize, ancestor: usize) -> bool {
    let mut n = node;
    while let Some(p) = tree.nodes[n].parent {
        if p == ancestor {
            return true;
        }
        n = p;
    }
    false
}

/// Multi-source breadth-first growth of target labels (each point takes its deepest target) from the surface points through the
/// solid voxels (6-neighbours).
fn grow_owners(
    g: &GridParams,
    solid: &[bool],
    points: &SurfacePoints,
    tree: &Tree,
    leaf_nodes: &[usize],
) -> Vec<u32> {
    const UNSET: u32 = u32::MAX - 1;
    let mut label = vec![UNSET; solid.len()];
    let mut point_leaf = vec![NO_LEAF; points.positions.len()];
    for (k, &node) in leaf_nodes.iter().enumerate() {
        for &p in &tree.nodes[node].points {
            point_leaf[p as usize] = k as u32;
        }
    }
    let mut queue = VecDeque::new();
    for (i, &v) in points.voxels.iter().enumerate() {
        let v = v as usize;
        if v < solid.len() && solid[v] && label[v] == UNSET {
            label[v] = point_leaf[i];
            queue.push_back(v);
        }
    }
    let [nx, ny, nz] = g.dims.map(|d| d as usize);
    while let Some(v) = queue.pop_front() {
        let (x, y, z) = (v % nx, (v / nx) % ny, v / (nx * ny));
        let mut visit = |u: usize| {
            if solid[u] && label[u] == UNSET {
                label[u] = label[v];
                queue.push_back(u);
            }
        };
        if x > 0 {
            visit(v - 1);
        }
        if x + 1 < nx {
            visit(v + 1);
        }
        if y > 0 {
            visit(v - nx);
        }
        if y + 1 < ny {
            visit(v + nx);
        }
        if z > 0 {
            visit(v - nx * ny);
        }
        if z + 1 < nz {
            visit(v + nx * ny);
        }
    }
    label
        .into_iter()
        .map(|l| if l == UNSET { NO_LEAF } else { l })
        .collect()
}

/// Pools the field into cells of `k` voxels per edge: extinction means and visibility means
/// weighted by extinction, per leaf share.
fn pool(
    field: &GeometryField,
    shift: f32,
    vis: &VisibilityField,
    owner: &[u32],
    leaves: usize,
    k: u32,
) -> (GridParams, Vec<Cell>) {
    let fine = field.grid;
    let dims = fine.dims.map(|d| d.div_ceil(k).max(2));
    let cell = fine.voxel_size * k as f32;
    // cell centres: the mean of their voxels' positions
    let origin = fine.min() + Vec3::splat(0.5 * (k as f32 - 1.0) * fine.voxel_size);
    let grid = GridParams {
        origin: origin.to_array(),
        voxel_size: cell,
        dims,
        _pad: 0,
    };
    let n = grid.voxel_count();
    // per cell: extinction and extinction-weighted unseen mass per leaf (sparse: few leaves)
    let mut sums: Vec<Vec<(u32, f32, f32)>> = vec![Vec::new(); n];
    let [nx, ny, nz] = fine.dims;
    let per_voxel = (k * k * k) as f32;
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let v = fine.index(x, y, z);
                let sigma = softplus(field.density()[v] + shift) / fine.voxel_size;
                if sigma < 1e-3 {
                    continue;
                }
                let u = if vis.values[v] >= 0.0 {
                    vis.values[v]
                } else {
                    1.0
                };
                let c = grid.index(x / k, y / k, z / k);
                let o = if (owner[v] as usize) < leaves {
                    owner[v]
                } else {
                    NO_LEAF
                };
                match sums[c].iter_mut().find(|s| s.0 == o) {
                    Some(s) => {
                        s.1 += sigma;
                        s.2 += sigma * u;
                    }
                    None => sums[c].push((o, sigma, sigma * u)),
                }
            }
        }
    }
    let mean = |sigma: f32, u: f32| if sigma > 0.0 { u / sigma } else { 1.0 };
    let cells = sums
        .into_iter()
        .map(|mut s| {
            // leaves by density, largest first; the rest (and the third leaf on) stays put
            s.sort_by(|x, y| {
                (x.0 == NO_LEAF)
                    .cmp(&(y.0 == NO_LEAF))
                    .then(y.1.total_cmp(&x.1))
            });
            let leaf = |i: usize| s.get(i).filter(|e| e.0 != NO_LEAF).copied();
            let (a, b) = (leaf(0), leaf(1).filter(|_| leaf(0).is_some()));
            let (mut rest_sigma, mut rest_u) = (0.0f32, 0.0f32);
            let taken = a.is_some() as usize + b.is_some() as usize;
            for e in &s[taken..] {
                rest_sigma += e.1;
                rest_u += e.2;
            }
            let share = |e: Option<(u32, f32, f32)>| {
                e.map_or((0.0, 1.0, NO_LEAF), |e| {
                    (e.1 / per_voxel, mean(e.1, e.2), e.0)
                })
            };
            let ((sigma_a, u_a, owner_a), (sigma_b, u_b, owner_b)) = (share(a), share(b));
            Cell {
                sigma_a,
                u_a,
                sigma_b,
                u_b,
                sigma_rest: rest_sigma / per_voxel,
                u_rest: mean(rest_sigma, rest_u),
                owner_a,
                owner_b,
            }
        })
        .collect();
    (grid, cells)
}
