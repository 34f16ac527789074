//! Instances that the training views' masks show as one object: the converse of `mask_split`.
//! Identification splits a node by what the new views show moving apart, and a silhouette
//! cannot tell an object from a neighbour that lands on the same pixels when moved, so a split
//! can cut one object in two:
//! - nested_ycb_cups: 201 points of the lower cup went with the cup lifted out of it (moved,
//!   they fall inside the lifted cup's new silhouette), while the other 256 stayed;
//! - ycb_clutter: a side of the soup can went with the cracker box beside it;
//! - mug_behind_box: the box came out as two instances with one motion.
//!
//! After `mask_split`, two instances of one connected component whose points the
//! before-interaction training views' mid masks put in one region (pooled over their sampled
//! points' pairs and the views that label both, at least half say "same region": the rule
//! that groups points in `mask_split`) are joined, greedily, the most agreeing pair first.
//! A joined instance is a new node (level "masks") and takes the motion, among its members',
//! that explains the new views best: the whole Chamfer objective with every other instance at
//! its motion, as identification chooses between starts. The new views must accept the join
//! (every member under the threshold in every view, the whole objective up by less than the
//! margin a split needs), else the members moved apart and stay apart. Two parts of one mask
//! split are never joined again (the masks just told them apart), nor are two of the tree's
//! roots alone (that would regroup a component no interaction resolved; `identify::answer`
//! keeps a passive guess there).

use glam::Mat4;
use serde::{Deserialize, Serialize};

use super::chamfer::{InstanceCost, ObservedView, objective};
use super::mask_split::{MIN_GROUP_SAMPLES, MIN_PAIR_LABELS, PointLabels, labelled_samples};
use super::solve::worst_view_errors;
use super::{Identification, Instance, sample};
use crate::field::points::SurfacePoints;
use crate::tree::Tree;

/// Instances that the masks show as one object: their nodes and the new node that joins them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaskJoin {
    pub nodes: Vec<usize>,
    pub joined: usize,
    /// Whether the joined instance moved (its motion is that of one of `nodes`).
    pub moved: bool,
}

/// Per view, the sampled points' mask labels and how many carry each, sorted by label.
type Histograms = Vec<Vec<(u16, u32)>>;

fn histograms(labels: &PointLabels, samples: &[u32]) -> Histograms {
    (0..labels.views)
        .map(|v| {
            let mut seen: Vec<u16> = samples
                .iter()
                .map(|&p| labels.get(v, p as usize))
                .filter(|&l| l != 0)
                .collect();
            seen.sort_unstable();
            seen.chunk_by(|a, b| a == b)
                .map(|run| (run[0], run.len() as u32))
                .collect()
        })
        .collect()
}

/// (same-region pairs, labelled pairs) between two groups' samples over all views.
fn agreement(a: &Histograms, b: &Histograms) -> (u64, u64) {
    let (mut same, mut all) = (0u64, 0u64);
    for (ha, hb) in a.iter().zip(b) {
        let count = |h: &[(u16, u32)]| h.iter().map(|x| x.1 as u64).sum::<u64>();
        all += count(ha) * count(hb);
        let (mut i, mut j) = (0, 0);
        while i < ha.len() && j < hb.len() {
            match ha[i].0.cmp(&hb[j].0) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    same += ha[i].1 as u64 * hb[j].1 as u64;
                    i += 1;
                    j += 1;
                }
            }
        }
    }
    (same, all)
}

fn merged(a: &Histograms, b: &Histograms) -> Histograms {
    a.iter()
        .zip(b)
        .map(|(ha, hb)| {
            let mut h: Vec<(u16, u32)> = ha.iter().chain(hb).copied().collect();
            h.sort_unstable_by_key(|x| x.0);
            let mut out: Vec<(u16, u32)> = Vec::with_capacity(h.len());
            for (l, n) in h {
                match out.last_mut() {
                    Some(last) if last.0 == l => last.1 += n,
                    _ => out.push((l, n)),
                }
            }
            out
        })
        .collect()
}

/// One group of instances being joined.
struct Group {
    members: Vec<usize>, // indices into the identification's instances
    histograms: Histograms,
    /// Its connected component (`None`: in none, never joined).
    component: Option<usize>,
    /// Only tree roots: joined with another such group it would regroup a passive component.
    roots_only: bool,
    /// The instances whose mask split gave the group's members: two groups that share one are
    /// never joined (the masks just told those parts apart).
    splits: Vec<usize>,
}

/// The groups of `id`'s instances that the masks show as one object (indices into
/// `id.instances`), each with at least two members; `extended` is `id.extended_tree(tree)`.
fn agreeing_instances(
    id: &Identification,
    tree: &Tree,
    extended: &Tree,
    labels: &PointLabels,
) -> Vec<Vec<usize>> {
    let component_of = |node: usize| {
        let root = extended.root_of(node);
        tree.components.iter().position(|c| c.contains(&root))
    };
    let mut groups: Vec<Group> = id
        .instances
        .iter()
        .enumerate()
        .filter_map(|(k, inst)| {
            let samples = labelled_samples(labels, &extended.nodes[inst.node].points);
            (samples.len() >= MIN_GROUP_SAMPLES).then(|| Group {
                members: vec![k],
                histograms: histograms(labels, &samples),
                component: component_of(inst.node),
                roots_only: tree.roots.contains(&inst.node),
                splits: (extended.nodes[inst.node].level == "masks")
                    .then(|| id.identified_node(tree, inst.node))
                    .into_iter()
                    .collect(),
            })
        })
        .collect();
    loop {
        let mut best: Option<(usize, usize, f64)> = None;
        for i in 0..groups.len() {
            for j in i + 1..groups.len() {
                let (a, b) = (&groups[i], &groups[j]);
                let parts_of_one_split = a.splits.iter().any(|s| b.splits.contains(s));
                if a.component.is_none()
                    || a.component != b.component
                    || (a.roots_only && b.roots_only)
                    || parts_of_one_split
                {
                    continue;
                }
                let (same, all) = agreement(&a.histograms, &b.histograms);
                if all < MIN_PAIR_LABELS as u64 {
                    continue;
                }
                let share = same as f64 / all as f64;
                if share >= 0.5 && best.is_none_or(|b| share > b.2) {
                    best = Some((i, j, share));
                }
            }
        }
        let Some((i, j, _)) = best else { break };
        let b = groups.remove(j);
        let a = &mut groups[i];
        a.members.extend(b.members);
        a.histograms = merged(&a.histograms, &b.histograms);
        a.roots_only &= b.roots_only;
        a.splits.extend(b.splits);
    }
    groups
        .into_iter()
        .filter(|g| g.members.len() > 1)
        .map(|g| g.members)
        .collect()
}

/// The motions with each of `groups` (indices into the instances) moved as one: at whichever
/// member's motion explains `views` best (the groups in order, the others at theirs). The
/// members keep their own point samples, so that the objective compares like with like.
fn shared_motions(
    pts: &[Vec<glam::Vec3>],
    t: &[Mat4],
    groups: &[Vec<usize>],
    views: &[ObservedView],
    cap_px: f32,
) -> Vec<Mat4> {
    let mut t = t.to_vec();
    for g in groups {
        let mut best = (f64::INFINITY, t[g[0]]);
        for &m in g.iter() {
            let candidate = t[m];
            let mut trial = t.clone();
            for &k in g.iter() {
                trial[k] = candidate;
            }
            let o = objective(pts, &trial, views, cap_px, false);
            if o.squared < best.0 {
                best = (o.squared, candidate);
            }
        }
        for &k in g.iter() {
            t[k] = best.1;
        }
    }
    t
}

/// Joins the instances of `id` that the masks show as one object (the module's rule) into new
/// nodes, each moved as whichever of its members' motions explains `views` best, where every
/// member's error then stays under `threshold_px` in every view and the whole Chamfer distance
/// rises by less than `min_split_gain` (the margin identification asks of a split): else the
/// new views say the members moved apart (touching_blocks' two blocks, which the mid masks
/// merge, after the robot moved one) and they stay apart. The other instances keep their
/// motions; every instance's errors are those of the final set. Returns the joins.
pub fn join_instances(
    id: &mut Identification,
    tree: &Tree,
    points: &SurfacePoints,
    labels: &PointLabels,
    views: &[ObservedView],
) -> Vec<MaskJoin> {
    let extended = id.extended_tree(tree);
    let s = id.settings;
    let size = |k: usize| extended.nodes[id.instances[k].node].points.len();
    let mut groups: Vec<Vec<usize>> = agreeing_instances(id, tree, &extended, labels);
    for g in &mut groups {
        g.sort_by_key(|&k| std::cmp::Reverse(size(k))); // the largest names the parent
    }
    if groups.is_empty() {
        return Vec::new();
    }
    let pts: Vec<_> = id
        .instances
        .iter()
        .map(|i| sample(points, &extended.nodes[i.node].points, s.max_points))
        .collect();
    let t: Vec<Mat4> = id.instances.iter().map(|i| i.new_from_old).collect();
    // each join on its own against none: the new views must accept it
    let apart = objective(&pts, &t, views, s.cap_px, false).chamfer_px;
    groups.retain(|g| {
        let joined = shared_motions(&pts, &t, std::slice::from_ref(g), views, s.cap_px);
        let o = objective(&pts, &joined, views, s.cap_px, false);
        let worst = worst_view_errors(&pts, &joined, views, s.cap_px);
        g.iter().all(|&k| worst[k] <= s.threshold_px)
            && o.chamfer_px <= apart * (1.0 + s.min_split_gain as f64)
    });
    if groups.is_empty() {
        return Vec::new();
    }
    let t = shared_motions(&pts, &t, &groups, views, s.cap_px);
    let o = objective(&pts, &t, views, s.cap_px, false);
    let grouped = |k: usize| groups.iter().any(|g| g.contains(&k));
    // a joined instance's errors pool its members' residuals
    let errors = |i: &mut Instance, members: &[usize]| {
        let c = members
            .iter()
            .fold(InstanceCost::default(), |c, &k| c.pooled(&o.instances[k]));
        i.error_px = c.error_px() as f32;
        i.forward_px = c.forward_px() as f32;
        i.backward_px = c.backward_px() as f32;
    };
    let mut kept: Vec<Instance> = Vec::new();
    for k in (0..id.instances.len()).filter(|&k| !grouped(k)) {
        let mut i = id.instances[k].clone();
        errors(&mut i, &[k]);
        kept.push(i);
    }
    let mut joins = Vec::new();
    for g in groups {
        let nodes: Vec<usize> = g.iter().map(|&m| id.instances[m].node).collect();
        let members = extended.points_of(nodes.iter().copied());
        let node = tree.nodes.len() + id.added_nodes.len();
        let mut n = crate::tree::build::node(points, node, Some(nodes[0]), "masks", members);
        n.provenance = Some(format!(
            "the points of nodes {nodes:?} that the training views' mid masks show as one object"
        ));
        id.added_nodes.push(n);
        let mut i = Instance {
            node,
            new_from_old: t[g[0]],
            ..id.instances[g[0]].clone()
        };
        errors(&mut i, &g);
        kept.push(i);
        joins.push(MaskJoin {
            nodes,
            joined: node,
            moved: Instance::moved_by(&t[g[0]]),
        });
    }
    id.instances = kept;
    id.chamfer_px = o.chamfer_px as f32;
    joins
}

#[cfg(test)]
#[path = "mask_join_tests.rs"]
mod tests;
