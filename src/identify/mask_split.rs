//! Instances that the training views' masks show as several objects. An identified instance is
//! one body to the new views, but what moved as one (a nested cup lifted with a rim of the cup
//! it sat in) or stayed as one (a cup and the plate it touches, which no motion separates) can
//! still be several objects, and the before-interaction training views' object-level (mid)
//! masks say so in nearly every view. The feature fields learnt this from the same masks, but
//! HDBSCAN often selects the root over them (nested_ycb_cups: one node at every level), so the
//! masks are asked directly:
//!
//! 1. each surface point takes, per training view, the mask region it projects to where it is
//!    the front surface (`labels_in_view`: a z-buffer of the points themselves, and a normal
//!    that faces the camera);
//! 2. a sample of the instance's points seen in `MIN_LABELLED_VIEWS` views is grouped bottom up
//!    while the masks agree: two groups merge while, over all their pairs and the views that
//!    label both, at least half say "same region" (mask merges, splits and wobbly boundaries
//!    are each a minority of views);
//! 3. every member joins the group whose region it is in, in most views; members no view
//!    labels join their nearest labelled member, and a part under `min_part_points` points is a
//!    mask artefact or a rim the grasp took, so its points rejoin their nearest part.
//!
//! Each part keeps the instance's motion (the new views fitted them as one body); `mask_join`
//! then joins a part with another instance where the same masks show them as one object.

use glam::{IVec3, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::Identification;
use crate::base::camera::Camera;
use crate::cluster::spatial::{CellMap, cell_of};
use crate::data::{DataError, Dataset, Split};
use crate::field::points::SurfacePoints;
use crate::tree::Tree;

/// The mask level asked: mid, objects (`docs/dataset-format.md`).
pub const MASK_LEVEL: usize = 1;
/// The points' z-buffer has cells of this many pixels square: the points lie about a voxel
/// apart, so a pixel-sized buffer would let points behind show through the gaps.
pub const ZBUFFER_CELL_PX: usize = 4;
/// A point within this many voxels behind its cell's nearest point is front surface.
pub const FRONT_TOLERANCE_VOXELS: f32 = 5.0;
/// Points labelled in fewer views than this are not sampled for grouping.
pub const MIN_LABELLED_VIEWS: usize = 5;
/// Two groups are compared only over at least this many (pair, view) labels.
pub const MIN_PAIR_LABELS: u32 = 5;
/// Points sampled per instance for the grouping (its memory and time grow with their square).
pub const SAMPLES: usize = 600;
/// A group of fewer samples than this, or than `MIN_GROUP_SHARE` of them, is a mask's noise.
pub const MIN_GROUP_SAMPLES: usize = 10;
pub const MIN_GROUP_SHARE: f32 = 0.02;
/// A group's region in a view is its samples' majority label where at least this many of
/// them are labelled there.
pub const MIN_REGION_SAMPLES: usize = 3;

/// Each surface point's mask label in each training view (0: not front surface there, or no
/// region), view-major.
#[derive(Debug, Clone, PartialEq)]
pub struct PointLabels {
    pub views: usize,
    pub points: usize,
    labels: Vec<u16>,
}

impl PointLabels {
    pub fn new(per_view: Vec<Vec<u16>>, points: usize) -> Self {
        Self {
            views: per_view.len(),
            points,
            labels: per_view.concat(),
        }
    }

    pub fn get(&self, view: usize, point: usize) -> u16 {
        self.labels[view * self.points + point]
    }

    fn labelled_views(&self, point: usize) -> usize {
        (0..self.views).filter(|&v| self.get(v, point) != 0).count()
    }
}

/// The label of `mask` (row-major, the camera's size) under each point of `points` that is
/// the front surface in `camera`'s view; 0 elsewhere.
pub fn labels_in_view(camera: &Camera, mask: &[u16], points: &SurfacePoints) -> Vec<u16> {
    let k = camera.intrinsics;
    let (w, h) = (k.w as usize, k.h as usize);
    let (cw, ch) = (w.div_ceil(ZBUFFER_CELL_PX), h.div_ceil(ZBUFFER_CELL_PX));
    let eye = camera.world_from_camera.w_axis.truncate();
    // (pixel, depth) of each point that faces the camera inside the image
    let hits: Vec<Option<(usize, usize, f32)>> = points
        .positions
        .iter()
        .zip(&points.normals)
        .map(|(&p, &n)| {
            let (u, v, z) = camera.project(p);
            let inside = z > 1e-4 && u >= 0.0 && v >= 0.0 && u < w as f32 && v < h as f32;
            (inside && n.dot(eye - p) > 0.0).then(|| {
                let (x, y) = (u as usize, v as usize);
                (
                    y * w + x,
                    (y / ZBUFFER_CELL_PX) * cw + x / ZBUFFER_CELL_PX,
                    z,
                )
            })
        })
        .collect();
    let mut nearest = vec![f32::INFINITY; cw * ch];
    for &(_, cell, z) in hits.iter().flatten() {
        nearest[cell] = nearest[cell].min(z);
    }
    let tolerance = FRONT_TOLERANCE_VOXELS * points.voxel_size;
    hits.iter()
        .map(|hit| match *hit {
            Some((pixel, cell, z)) if z <= nearest[cell] + tolerance => mask[pixel],
            _ => 0,
        })
        .collect()
}

/// The labels of every point in the training views of `data` at mask `level`.
pub fn point_labels(
    data: &Dataset,
    points: &SurfacePoints,
    level: usize,
) -> Result<PointLabels, DataError> {
    let frames: Vec<_> = data.frames_in(Split::Train).collect();
    let per_view = frames
        .par_iter()
        .map(|f| {
            Ok(labels_in_view(
                &f.camera,
                &data.load_mask(f, level)?,
                points,
            ))
        })
        .collect::<Result<Vec<_>, DataError>>()?;
    Ok(PointLabels::new(per_view, points.positions.len()))
}

/// Pooled same-region and other-region counts between groups of samples, symmetric.
struct Agreement {
    n: usize,
    same: Vec<u32>,
    other: Vec<u32>,
}

impl Agreement {
    fn of(labels: &PointLabels, samples: &[u32]) -> Self {
        let n = samples.len();
        let (mut same, mut other) = (vec![0u32; n * n], vec![0u32; n * n]);
        for v in 0..labels.views {
            let l: Vec<u16> = samples.iter().map(|&p| labels.get(v, p as usize)).collect();
            for i in 0..n {
                if l[i] == 0 {
                    continue;
                }
                // the upper triangle only, row by row (the lower is mirrored once below)
                for j in i + 1..n {
                    if l[j] != 0 {
                        let m = if l[i] == l[j] { &mut same } else { &mut other };
                        m[i * n + j] += 1;
                    }
                }
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                same[j * n + i] = same[i * n + j];
                other[j * n + i] = other[i * n + j];
            }
        }
        Self { n, same, other }
    }

    /// The share of "same region" between `i` and `j`, when they have enough labels.
    fn ratio(&self, i: usize, j: usize) -> Option<f32> {
        let (s, o) = (self.same[i * self.n + j], self.other[i * self.n + j]);
        (s + o >= MIN_PAIR_LABELS).then(|| s as f32 / (s + o) as f32)
    }

    /// Folds group `j` into group `i`.
    fn merge(&mut self, i: usize, j: usize) {
        let n = self.n;
        for k in 0..n {
            for m in [&mut self.same, &mut self.other] {
                m[i * n + k] += m[j * n + k];
                m[k * n + i] = m[i * n + k];
                m[j * n + k] = 0;
                m[k * n + j] = 0;
            }
        }
    }
}

/// Groups `samples` bottom up while the masks agree (the module's step 2); each group as
/// indices into `samples`, largest first. Each group keeps its best partner (highest share,
/// then lowest index), so a merge costs a row, not a scan of all pairs.
fn agreeing_groups(labels: &PointLabels, samples: &[u32]) -> Vec<Vec<usize>> {
    let n = samples.len();
    let mut a = Agreement::of(labels, samples);
    let mut groups: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
    let better = |x: (usize, f32), y: Option<(usize, f32)>| {
        y.is_none_or(|y| x.1 > y.1 || (x.1 == y.1 && x.0 < y.0))
    };
    let best_of = |a: &Agreement, groups: &[Vec<usize>], i: usize| {
        let mut best: Option<(usize, f32)> = None;
        for j in (0..n).filter(|&j| j != i && !groups[j].is_empty()) {
            match a.ratio(i, j) {
                Some(r) if better((j, r), best) => best = Some((j, r)),
                _ => {}
            }
        }
        best
    };
    let mut best: Vec<Option<(usize, f32)>> = (0..n).map(|i| best_of(&a, &groups, i)).collect();
    loop {
        let top = (0..n).filter_map(|i| best[i].map(|(j, r)| (i, j, r))).fold(
            None,
            |acc: Option<(usize, usize, f32)>, x| match acc {
                Some(y) if !better((x.0, x.2), Some((y.0, y.2))) => Some(y),
                _ => Some(x),
            },
        );
        let Some((i, j, _)) = top.filter(|t| t.2 >= 0.5) else {
            break;
        };
        let (i, j) = (i.min(j), i.max(j));
        a.merge(i, j);
        let moved = std::mem::take(&mut groups[j]);
        groups[i].extend(moved);
        best[j] = None;
        best[i] = best_of(&a, &groups, i);
        for k in (0..n).filter(|&k| k != i && !groups[k].is_empty()) {
            best[k] = match best[k] {
                // the share with the merged group did not fall: it is still the best (the
                // others are unchanged, and on a tie `i`, the lower of the two, wins)
                Some((p, r)) if p == i || p == j => match a.ratio(k, i) {
                    Some(now) if now >= r => Some((i, now)),
                    _ => best_of(&a, &groups, k),
                },
                current => match a.ratio(k, i) {
                    Some(r) if better((i, r), current) => Some((i, r)),
                    _ => current,
                },
            };
        }
    }
    groups.retain(|g| !g.is_empty());
    groups.sort_by_key(|g| std::cmp::Reverse(g.len()));
    groups
}

/// The label most of `group`'s samples carry in `view`, if enough are labelled there.
fn region(labels: &PointLabels, samples: &[u32], group: &[usize], view: usize) -> u16 {
    let mut seen: Vec<u16> = group
        .iter()
        .map(|&s| labels.get(view, samples[s] as usize))
        .filter(|&l| l != 0)
        .collect();
    if seen.len() < MIN_REGION_SAMPLES {
        return 0;
    }
    seen.sort_unstable();
    let mut best = (0, 0u16);
    for run in seen.chunk_by(|a, b| a == b) {
        if run.len() > best.0 {
            best = (run.len(), run[0]);
        }
    }
    best.1
}

/// Gives every member without a part (`None`) the part of its nearest member with one.
fn join_nearest(points: &SurfacePoints, members: &[u32], part: &mut [Option<usize>]) {
    let placed: Vec<(Vec3, usize)> = members
        .iter()
        .zip(part.iter())
        .filter_map(|(&m, p)| p.map(|p| (points.positions[m as usize], p)))
        .collect();
    if placed.is_empty() {
        return;
    }
    let nearest: Vec<Option<usize>> = members
        .par_iter()
        .zip(part.par_iter())
        .map(|(&m, p)| {
            p.or_else(|| {
                let x = points.positions[m as usize];
                placed
                    .iter()
                    .min_by(|a, b| a.0.distance_squared(x).total_cmp(&b.0.distance_squared(x)))
                    .map(|a| a.1)
            })
        })
        .collect();
    part.copy_from_slice(&nearest);
}

/// An island of a part farther than this many voxels per axis from the part's largest piece is
/// detached from it.
pub const ISLAND_GAP_VOXELS: i32 = 4;

/// Hands every detached island of a part (a set of its points connected through neighbours
/// within a voxel per axis, more than `ISLAND_GAP_VOXELS` from the part's largest piece) to the
/// part whose points it touches most, when it touches another part: a cup's rim that the masks
/// gave to the plate behind it in most views, or a few of the plate's points given to the cup,
/// lie away from the rest of their part and against the part they belong to. Islands near
/// their part (a can's side broken by a contact) stay.
fn absorb_islands(points: &SurfacePoints, members: &[u32], part: &mut [Option<usize>]) {
    let cell = points.voxel_size.max(f32::MIN_POSITIVE);
    let position = |k: usize| points.positions[members[k] as usize];
    let mut cells: CellMap<Vec<usize>> = CellMap::default();
    for k in 0..members.len() {
        cells.entry(cell_of(position(k), cell)).or_default().push(k);
    }
    let neighbours = |k: usize| {
        let c = cell_of(position(k), cell);
        let cells = &cells;
        (-1..=1).flat_map(move |z| {
            (-1..=1).flat_map(move |y| {
                (-1..=1).flat_map(move |x| {
                    cells
                        .get(&(c + IVec3::new(x, y, z)))
                        .into_iter()
                        .flatten()
                        .copied()
                })
            })
        })
    };
    // the connected pieces of every part, through neighbours of the same part
    let mut piece = vec![usize::MAX; members.len()];
    let mut pieces: Vec<(usize, Vec<usize>)> = Vec::new(); // (part, members)
    for start in 0..members.len() {
        let Some(p) = part[start] else { continue };
        if piece[start] != usize::MAX {
            continue;
        }
        let id = pieces.len();
        let (mut queue, mut held) = (vec![start], vec![start]);
        piece[start] = id;
        while let Some(k) = queue.pop() {
            for j in neighbours(k) {
                if piece[j] == usize::MAX && part[j] == Some(p) {
                    piece[j] = id;
                    queue.push(j);
                    held.push(j);
                }
            }
        }
        pieces.push((p, held));
    }
    let parts = part.iter().flatten().max().map_or(0, |&m| m + 1);
    let mut largest = vec![usize::MAX; parts];
    for (id, (p, held)) in pieces.iter().enumerate() {
        if largest[*p] == usize::MAX || held.len() > pieces[largest[*p]].1.len() {
            largest[*p] = id;
        }
    }
    let near_main = |k: usize, main: usize| {
        let c = cell_of(position(k), cell);
        let r = ISLAND_GAP_VOXELS;
        (-r..=r).any(|z| {
            (-r..=r).any(|y| {
                (-r..=r).any(|x| {
                    let at = cells.get(&(c + IVec3::new(x, y, z)));
                    at.is_some_and(|v| v.iter().any(|&j| piece[j] == main))
                })
            })
        })
    };
    let moves: Vec<(usize, usize)> = pieces
        .iter()
        .enumerate()
        .filter(|(id, (p, held))| {
            largest[*p] != *id && !held.iter().any(|&k| near_main(k, largest[*p]))
        })
        .filter_map(|(id, (p, held))| {
            let mut touches = vec![0usize; parts];
            for &k in held {
                for j in neighbours(k) {
                    match part[j] {
                        Some(q) if q != *p => touches[q] += 1,
                        _ => {}
                    }
                }
            }
            let (best, n) = touches
                .iter()
                .enumerate()
                .fold((0, 0), |b, (q, &n)| if n > b.1 { (q, n) } else { b });
            (n > 0).then_some((id, best))
        })
        .collect();
    for (id, to) in moves {
        for &k in &pieces[id].1 {
            part[k] = Some(to);
        }
    }
}

/// At most `SAMPLES` of `members`, evenly spaced among those labelled in at least
/// `MIN_LABELLED_VIEWS` views.
pub(super) fn labelled_samples(labels: &PointLabels, members: &[u32]) -> Vec<u32> {
    let candidates: Vec<u32> = members
        .iter()
        .copied()
        .filter(|&m| labels.labelled_views(m as usize) >= MIN_LABELLED_VIEWS)
        .collect();
    let stride = candidates.len().div_ceil(SAMPLES).max(1);
    candidates.into_iter().step_by(stride).collect()
}

/// The parts of `members` that the masks show as separate objects (the module's steps 2-3),
/// each sorted, largest first; `members` alone when they are one.
pub fn mask_parts(
    points: &SurfacePoints,
    labels: &PointLabels,
    members: &[u32],
    min_part_points: usize,
) -> Vec<Vec<u32>> {
    let whole = || vec![members.to_vec()];
    let samples = labelled_samples(labels, members);
    if samples.len() < 2 * MIN_GROUP_SAMPLES {
        return whole();
    }
    let min_group = MIN_GROUP_SAMPLES.max((MIN_GROUP_SHARE * samples.len() as f32).ceil() as usize);
    let groups: Vec<Vec<usize>> = agreeing_groups(labels, &samples)
        .into_iter()
        .filter(|g| g.len() >= min_group)
        .collect();
    if groups.len() < 2 {
        return whole();
    }
    let regions: Vec<Vec<u16>> = groups
        .iter()
        .map(|g| {
            (0..labels.views)
                .map(|v| region(labels, &samples, g, v))
                .collect()
        })
        .collect();
    // each member votes, view by view, for the groups whose region it is in
    let mut part: Vec<Option<usize>> = members
        .iter()
        .map(|&m| {
            let votes = regions.iter().map(|r| {
                (0..labels.views)
                    .filter(|&v| r[v] != 0 && labels.get(v, m as usize) == r[v])
                    .count()
            });
            let (g, n) = votes.enumerate().fold(
                (0, 0),
                |best, (g, n)| if n > best.1 { (g, n) } else { best },
            );
            (n > 0).then_some(g)
        })
        .collect();
    join_nearest(points, members, &mut part);
    let mut sizes = vec![0usize; groups.len()];
    for p in part.iter().flatten() {
        sizes[*p] += 1;
    }
    for p in part.iter_mut() {
        if p.is_some_and(|g| sizes[g] < min_part_points) {
            *p = None;
        }
    }
    if sizes.iter().filter(|&&s| s >= min_part_points).count() < 2 {
        return whole();
    }
    join_nearest(points, members, &mut part);
    absorb_islands(points, members, &mut part);
    let mut parts: Vec<Vec<u32>> = (0..groups.len())
        .map(|g| {
            members
                .iter()
                .zip(&part)
                .filter(|(_, p)| **p == Some(g))
                .map(|(&m, _)| m)
                .collect::<Vec<u32>>()
        })
        .filter(|p| !p.is_empty())
        .collect();
    for p in &mut parts {
        p.sort_unstable();
    }
    parts.sort_by_key(|p| std::cmp::Reverse(p.len()));
    parts
}

/// One instance that the masks split: its node and the new nodes of its parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaskSplit {
    pub node: usize,
    pub parts: Vec<usize>,
}

/// Replaces every instance of `id` that the masks show as several objects by its parts, new
/// nodes (level "masks") with the instance's motion and errors; returns the splits.
pub fn split_instances(
    id: &mut Identification,
    tree: &Tree,
    points: &SurfacePoints,
    labels: &PointLabels,
    min_part_points: usize,
) -> Vec<MaskSplit> {
    let extended = id.extended_tree(tree);
    let mut splits = Vec::new();
    let mut instances = Vec::new();
    for instance in std::mem::take(&mut id.instances) {
        let members = &extended.nodes[instance.node].points;
        let parts = mask_parts(points, labels, members, min_part_points);
        if parts.len() < 2 {
            instances.push(instance);
            continue;
        }
        let mut ids = Vec::new();
        for members in parts {
            let node = tree.nodes.len() + id.added_nodes.len();
            let mut n =
                crate::tree::build::node(points, node, Some(instance.node), "masks", members);
            n.provenance = Some(format!(
                "the points of node {} that the training views' mid masks show as one object",
                instance.node
            ));
            id.added_nodes.push(n);
            ids.push(node);
            instances.push(super::Instance { node, ..instance });
        }
        splits.push(MaskSplit {
            node: instance.node,
            parts: ids,
        });
    }
    id.instances = instances;
    splits
}

#[cfg(test)]
#[path = "mask_split_tests.rs"]
pub(super) mod tests;
