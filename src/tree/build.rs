//! Building the tree from the clusters of every level.

use glam::{IVec3, Vec3};

use super::{Node, Tree, TreeSettings};
use crate::cluster::{CellMap, LevelClusters, cell_of};
use crate::field::points::SurfacePoints;
use crate::union_find::UnionFind;

/// A node under construction with its sorted cell keys.
struct Draft {
    node: Node,
    cells: Vec<IVec3>,
}

/// The tree of the clusters of `levels` over `points` (see the module documentation).
pub fn build_tree(
    points: &SurfacePoints,
    levels: &[LevelClusters],
    settings: &TreeSettings,
) -> Tree {
    let cell = settings.cell_voxels.max(1) as f32 * points.voxel_size;
    let mut candidates: Vec<(&'static str, Vec<u32>, f32)> = levels
        .iter()
        .flat_map(|l| l.members().into_iter().map(move |m| (l.level.name(), m)))
        .map(|(level, m)| {
            let (min, max) = bbox(points, &m);
            (level, m, (max - min).element_product())
        })
        .collect();
    // largest box first; ties broken by size, then by the level order of `levels`
    candidates.sort_by(|a, b| b.2.total_cmp(&a.2).then(b.1.len().cmp(&a.1.len())));

    let mut drafts: Vec<Draft> = Vec::new();
    for (level, members, _) in candidates {
        let cells = cells_of(points, &members, cell);
        if let Some(d) = duplicate_of(&drafts, (0..drafts.len()).collect(), &cells, settings) {
            mark_duplicate(&mut drafts[d].node, level);
            continue;
        }
        let parent = (0..drafts.len())
            .filter(|&d| containment(&cells, &drafts[d].cells) >= settings.containment)
            .min_by_key(|&d| drafts[d].cells.len());
        let (members, cells) = match parent {
            Some(p) => {
                let kept = intersect(&members, &drafts[p].node.points);
                if kept.len() < settings.min_points {
                    continue;
                }
                let cells = cells_of(points, &kept, cell);
                let mut family = drafts[p].node.children.clone();
                family.push(p);
                if let Some(d) = duplicate_of(&drafts, family, &cells, settings) {
                    mark_duplicate(&mut drafts[d].node, level);
                    continue;
                }
                (kept, cells)
            }
            None => (members, cells),
        };
        let id = drafts.len();
        if let Some(p) = parent {
            drafts[p].node.children.push(id);
        }
        drafts.push(Draft {
            node: node(points, id, parent, level, members),
            cells,
        });
    }
    let roots: Vec<usize> = (0..drafts.len())
        .filter(|&d| drafts[d].node.parent.is_none())
        .collect();
    let components = touching_components(&drafts, &roots, settings.touch_cells as i32);
    Tree {
        nodes: drafts.into_iter().map(|d| d.node).collect(),
        roots,
        components,
        settings: *settings,
    }
}

fn mark_duplicate(node: &mut Node, level: &str) {
    if node.level != level && !node.also_levels.iter().any(|l| l == level) {
        node.also_levels.push(level.to_string());
    }
}

/// The draft among `among` with the highest IoU with `cells`, if above the threshold.
fn duplicate_of(
    drafts: &[Draft],
    among: Vec<usize>,
    cells: &[IVec3],
    settings: &TreeSettings,
) -> Option<usize> {
    among
        .into_iter()
        .map(|d| (d, iou(cells, &drafts[d].cells)))
        .filter(|&(_, v)| v > settings.duplicate_iou)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(d, _)| d)
}

/// A node of `members` with its box and centroid (no children, no other levels).
pub fn node(
    points: &SurfacePoints,
    id: usize,
    parent: Option<usize>,
    level: &str,
    members: Vec<u32>,
) -> Node {
    let (min, max) = bbox(points, &members);
    let sum: Vec3 = members.iter().map(|&i| points.positions[i as usize]).sum();
    Node {
        id,
        parent,
        children: Vec::new(),
        level: level.to_string(),
        also_levels: Vec::new(),
        bbox_min: min.to_array(),
        bbox_max: max.to_array(),
        centroid: (sum / members.len().max(1) as f32).to_array(),
        point_count: members.len(),
        points: members,
        provenance: None,
    }
}

/// Axis-aligned box of the points' voxels (points sit at voxel centres: half a voxel around).
pub fn bbox(points: &SurfacePoints, members: &[u32]) -> (Vec3, Vec3) {
    let half = Vec3::splat(0.5 * points.voxel_size);
    let (min, max) = members.iter().map(|&i| points.positions[i as usize]).fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    );
    (min - half, max + half)
}

/// The sorted, distinct cells of the points.
fn cells_of(points: &SurfacePoints, members: &[u32], cell: f32) -> Vec<IVec3> {
    let mut cells: Vec<IVec3> = members
        .iter()
        .map(|&i| cell_of(points.positions[i as usize], cell))
        .collect();
    cells.sort_unstable_by_key(|c| c.to_array());
    cells.dedup();
    cells
}

/// |a ∩ b| for sorted, distinct cells.
fn common(a: &[IVec3], b: &[IVec3]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].to_array().cmp(&b[j].to_array()) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

pub fn iou(a: &[IVec3], b: &[IVec3]) -> f32 {
    let inter = common(a, b);
    inter as f32 / (a.len() + b.len() - inter).max(1) as f32
}

/// The fraction of `inner`'s cells that lie in `outer`.
pub fn containment(inner: &[IVec3], outer: &[IVec3]) -> f32 {
    common(inner, outer) as f32 / inner.len().max(1) as f32
}

/// The members of `a` that are also in `b` (both ascending).
fn intersect(a: &[u32], b: &[u32]) -> Vec<u32> {
    let set: std::collections::HashSet<u32> = b.iter().copied().collect();
    a.iter().copied().filter(|i| set.contains(i)).collect()
}

/// Groups of roots whose cells come within `reach` cells of each other.
fn touching_components(drafts: &[Draft], roots: &[usize], reach: i32) -> Vec<Vec<usize>> {
    let mut sets = UnionFind::new(roots.len());
    let mut owner: CellMap<usize> = CellMap::default();
    for (k, &r) in roots.iter().enumerate() {
        for &c in &drafts[r].cells {
            if let Some(&other) = owner.get(&c) {
                sets.union(k, other);
            } else {
                owner.insert(c, k);
            }
        }
    }
    for (k, &r) in roots.iter().enumerate() {
        for &c in &drafts[r].cells {
            for dz in -reach..=reach {
                for dy in -reach..=reach {
                    for dx in -reach..=reach {
                        if let Some(&other) = owner.get(&(c + IVec3::new(dx, dy, dz))) {
                            sets.union(k, other);
                        }
                    }
                }
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); roots.len()];
    for k in 0..roots.len() {
        groups[sets.find(k)].push(roots[k]);
    }
    groups.retain(|g| !g.is_empty());
    groups
}
