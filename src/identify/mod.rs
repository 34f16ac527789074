//! Instance identification (paper IV-C, Eq. 5): which tree nodes are the real instances and
//! how each moved. Starting from the roots, every instance's SE(3) motion is fitted by
//! Levenberg-Marquardt to the 2D Chamfer objective against the new views' foreground
//! (`chamfer.rs`); while some instance's error stays above the threshold, a node is replaced
//! by its children and the set solved again: of all nodes with children, the one whose split
//! lowers the whole objective most (by at least `min_split_gain`); it stops when every error
//! is below the threshold or no split helps. Each instance starts
//! from the better of identity and the executed displacements (the paper starts the acted-on
//! node from the displacement and the rest at identity; trying both also catches what rode
//! along on the moved object), split children also from their parent's motion. Where the
//! robot held something, the node it held also splits at the grasp (`split::grasp_split`).

mod answer;
pub mod chamfer;
pub mod distance;
mod file;
pub mod instance_mesh;
pub mod labelled_ply;
pub mod mask_join;
pub mod mask_split;
mod proposal;
mod solve;
pub mod split;
mod views;

pub use answer::{ComponentAnswer, PASSIVE_LEVEL, answer};
pub use file::{InstanceJson, InstancesFile, InstancesFileError, read_instances, write_instances};
pub use proposal::GRASP_SEED_VOXELS;
pub use solve::MIN_VIEW_RESIDUALS;
pub use views::{farthest_point_views, load_views, views_problem};

use glam::{Mat4, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::field::points::SurfacePoints;
use crate::tree::Tree;
use chamfer::ObservedView;
use proposal::{Piece, Proposal, Solved, choose_split, two_bodies};
use solve::{centroid_shift, one_motion, solve, went_as_executed, worst_view_errors};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IdentifySettings {
    /// Working resolution: the new masks are max-pooled to this width, pixels.
    pub image_size: u32,
    /// Points per instance used by the objective (evenly subsampled).
    pub max_points: usize,
    /// Levenberg-Marquardt iterations per solve.
    pub iterations: u32,
    /// An instance whose mean Chamfer error (pixels at `image_size`) is above this is split.
    pub threshold_px: f32,
    /// Above this after splitting down to the leaves, identification has not converged: an
    /// error, and nothing is updated.
    pub fail_px: f32,
    /// Distances are capped here (outliers stop pulling), pixels.
    pub cap_px: f32,
    pub max_splits: usize,
    /// A split is kept only when it lowers the whole Chamfer distance by this fraction.
    pub min_split_gain: f32,
    /// A fitted motion within these of identity is set to identity, and any motion's rotation
    /// (about the instance's centroid) and then its vertical part are dropped, when that
    /// explains the views nearly as well (10% + 0.05 px).
    pub snap_m: f32,
    pub snap_deg: f32,
    /// Split every instance that the before-interaction training views' mid masks show as
    /// several objects (`mask_split`), each part at least this many points; 0: never.
    pub mask_split_min_points: usize,
}

impl Default for IdentifySettings {
    fn default() -> Self {
        Self {
            image_size: 128,
            max_points: 600,
            iterations: 30,
            threshold_px: 1.5,
            fail_px: 6.0,
            cap_px: 20.0,
            max_splits: 16,
            min_split_gain: 0.05,
            snap_m: 0.02,
            snap_deg: 10.0,
            mask_split_min_points: 100,
        }
    }
}

/// What the robot did in one executed action: the displacement of what it held and, when
/// known, where it held it (the gripper's centre and opening, world metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Executed {
    pub displacement: Vec3,
    pub grasp: Option<Grasped>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasped {
    pub position: Vec3,
    pub width: f32,
}

impl Executed {
    /// A displacement without a known grasp (execution files of one action, synthetic tests).
    pub fn moved_by(displacement: Vec3) -> Self {
        Self {
            displacement,
            grasp: None,
        }
    }
}

/// One identified instance: a tree node and its motion (`new_from_old` maps the node's points
/// before the interaction to where they are after it).
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    pub node: usize,
    pub new_from_old: Mat4,
    pub error_px: f32,
    pub forward_px: f32,
    pub backward_px: f32,
}

impl Instance {
    /// Whether the motion is more than 5 mm or 2 degrees.
    pub fn moved(&self) -> bool {
        Self::moved_by(&self.new_from_old)
    }

    /// Whether `new_from_old` moves more than 5 mm or 2 degrees.
    pub fn moved_by(new_from_old: &Mat4) -> bool {
        let (_, r, t) = new_from_old.to_scale_rotation_translation();
        t.length() > 0.005 || r.to_axis_angle().1.abs() > 2f32.to_radians()
    }
}

/// One solve of the split history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitStep {
    pub instances: Vec<usize>,
    pub errors_px: Vec<f32>,
    /// Each instance's worst error over the views it shows in (the split criterion).
    #[serde(default)]
    pub worst_view_px: Vec<f32>,
    pub chamfer_px: f32,
    /// The node replaced after this solve, and how: "children", "children and remainder"
    /// (with a new node of the points no child holds), "motion" (two new nodes: the points
    /// the new views show moved and those they show in place) or "grasp" (the same, the
    /// moved ones grown from where the robot held them).
    pub split: Option<usize>,
    pub split_kind: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    pub instances: Vec<Instance>,
    pub history: Vec<SplitStep>,
    /// Every instance ended below `threshold_px`.
    pub converged: bool,
    pub chamfer_px: f32,
    pub views: Vec<usize>,
    pub settings: IdentifySettings,
    pub seconds: f64,
    /// Nodes the splits made (ids on from the tree's; `provenance` says how).
    pub added_nodes: Vec<crate::tree::Node>,
    /// The executed displacements identification started from.
    pub executed: Vec<Vec3>,
    /// The instances the training views' masks split (`mask_split`); `None` where that was
    /// not asked (no before-dataset, or `mask_split` off).
    pub mask_splits: Option<Vec<mask_split::MaskSplit>>,
    /// The instances the same masks show as one object, joined (`mask_join`); `None` where
    /// the masks were not asked.
    pub mask_joins: Option<Vec<mask_join::MaskJoin>>,
}

#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error("no new views to identify from")]
    NoViews,
    #[error("the tree has no nodes: nothing to identify")]
    EmptyTree,
    #[error(
        "identification did not converge: after splitting down to the leaves the worst instance (node {node}) is off by {error_px:.2} px (limit {limit_px} px); the new views may not show this scene"
    )]
    NotConverged {
        node: usize,
        error_px: f32,
        limit_px: f32,
    },
}

/// `members`' positions, evenly subsampled to at most `max`.
fn sample(points: &SurfacePoints, members: &[u32], max: usize) -> Vec<Vec3> {
    let stride = members.len().div_ceil(max.max(1)).max(1);
    members
        .iter()
        .step_by(stride)
        .map(|&i| points.positions[i as usize])
        .collect()
}

/// Identifies the instances of `tree` in `views`; `executed` are the executed actions (one per
/// component acted on), when known. Nodes that the splits add are in
/// `added_nodes`, numbered on from the tree's.
pub fn identify(
    points: &SurfacePoints,
    tree: &Tree,
    views: &[ObservedView],
    executed: &[Executed],
    s: &IdentifySettings,
) -> Result<Identification, IdentifyError> {
    let displacements: Vec<Vec3> = executed.iter().map(|e| e.displacement).collect();
    let start = std::time::Instant::now();
    if views.is_empty() {
        return Err(IdentifyError::NoViews);
    }
    if tree.nodes.is_empty() {
        return Err(IdentifyError::EmptyTree);
    }
    let min_points = tree.settings.min_points.max(1);
    let mut work = tree.clone();
    let base_starts = |extra: Option<Mat4>| {
        let mut c = vec![Mat4::IDENTITY];
        c.extend(displacements.iter().copied().map(Mat4::from_translation));
        c.extend(extra);
        c
    };
    let piece_points = |work: &Tree, piece: &Piece| match piece {
        Piece::Node(n) => sample(points, &work.nodes[*n].points, s.max_points),
        Piece::New { members, .. } => sample(points, members, s.max_points),
    };
    // the proposals for the instance at `i` (motion `t[i]`)
    let proposals = |work: &Tree, set: &[usize], t: &[Mat4], i: usize, over: bool| {
        let node = set[i];
        let n = &work.nodes[node];
        let mut out = Vec::new();
        if over && !n.children.is_empty() {
            let mut pieces: Vec<(Piece, Vec<Mat4>)> = n
                .children
                .iter()
                .map(|&c| (Piece::Node(c), base_starts(Some(t[i]))))
                .collect();
            let mut kind = "children";
            if let Some(rest) = split::remainder(work, node, min_points) {
                kind = "children and remainder";
                pieces.push((
                    Piece::New {
                        members: rest,
                        level: "remainder",
                        provenance: format!(
                            "the points of node {node} that none of its children hold"
                        ),
                    },
                    base_starts(Some(t[i])),
                ));
            }
            out.push(Proposal {
                index: i,
                kind,
                pieces,
            });
        }
        // the body the robot held, grown from between its fingers, moved by what it did
        for e in executed {
            let Some(g) = e.grasp else { continue };
            let seed_radius = 0.5 * g.width + GRASP_SEED_VOXELS * points.voxel_size;
            let moved = Mat4::from_translation(e.displacement);
            if let Some((follow, stay)) = split::grasp_split(
                points,
                &n.points,
                g.position,
                seed_radius,
                moved,
                views,
                min_points,
            ) {
                out.push(two_bodies(
                    i,
                    node,
                    "grasp",
                    follow,
                    stay,
                    moved,
                    "the robot held",
                ));
            }
        }
        // its own motion when it moved, and every executed displacement (a node fitted to a
        // compromise, like bowl_with_cube's bowl-and-cube node moved 1.4 cm when only the cube
        // went 19 cm, splits by what the robot did)
        let mut alternatives: Vec<Mat4> = Instance::moved_by(&t[i])
            .then_some(t[i])
            .into_iter()
            .collect();
        alternatives.extend(displacements.iter().copied().map(Mat4::from_translation));
        // tried for every instance once any is over the threshold or moved: the pixels a
        // wrongly unsplit node leaves unexplained are often charged to a static neighbour,
        // and a moved node that carried a still neighbour along can fit the views within the
        // threshold (mug_behind_box's box and mug, 1.2 px)
        for moved in alternatives {
            let splits =
                split::motion_splits(points, &n.points, moved, views, s.cap_px, min_points);
            for (follow, stay) in splits {
                out.push(two_bodies(
                    i,
                    node,
                    "motion",
                    follow,
                    stay,
                    moved,
                    "the new views show moved",
                ));
            }
        }
        out
    };
    let mut set: Vec<usize> = tree.roots.clone();
    let starts: Vec<Vec<Mat4>> = set.iter().map(|_| base_starts(None)).collect();
    let mut pts: Vec<Vec<Vec3>> = set
        .iter()
        .map(|&n| piece_points(&work, &Piece::Node(n)))
        .collect();
    let (mut t, mut o) = solve(&pts, &starts, views, &displacements, s);
    let mut history = Vec::new();
    loop {
        let errors: Vec<f32> = o.instances.iter().map(|c| c.error_px() as f32).collect();
        let worst = worst_view_errors(&pts, &t, views, s.cap_px);
        let over = worst.iter().any(|&e| e > s.threshold_px);
        // the paper splits "one of the nodes": every proposal is tried and the one that
        // lowers the whole Chamfer distance most is kept (an error charged to one instance
        // may come from a neighbour that moved)
        let any_moved = t.iter().any(Instance::moved_by);
        let mut all: Vec<Proposal> = Vec::new();
        if (over || any_moved) && history.len() < s.max_splits {
            for i in 0..set.len() {
                all.extend(proposals(&work, &set, &t, i, over));
            }
        }
        // each proposal solved on its own (in parallel; the order, and so the choice, is kept)
        let passed: Vec<Solved> = all
            .into_par_iter()
            .filter_map(|p| {
                let mut next_pts = pts.clone();
                next_pts.remove(p.index);
                let mut starts: Vec<Vec<Mat4>> = t.iter().map(|&m| vec![m]).collect();
                starts.remove(p.index);
                for (piece, st) in &p.pieces {
                    next_pts.push(piece_points(&work, piece));
                    starts.push(st.clone());
                }
                let (nt, no) = solve(&next_pts, &starts, views, &displacements, s);
                // pieces that end with one motion are no evidence for the split (the gain
                // came from re-solving the others)
                let first = next_pts.len() - p.pieces.len();
                if one_motion(&next_pts[first..], &nt[first..], s) {
                    return None;
                }
                // in one interaction only what the robot moved moves: a piece split off
                // as moved must have gone where an executed action took something (not
                // 2 cm and 44 degrees, a fit to a few stray pixels), and no piece may go
                // farther than the few centimetres of the views' noise elsewhere
                let two = matches!(p.kind, "grasp" | "motion");
                let stray = |k: usize| {
                    !went_as_executed(&next_pts[k], &nt[k], &displacements)
                        && (k == first && two
                            || centroid_shift(&next_pts[k], &nt[k]).length()
                                > answer::EXECUTED_MATCH_M)
                };
                if !displacements.is_empty() && (first..next_pts.len()).any(stray) {
                    return None;
                }
                (no.chamfer_px < o.chamfer_px * (1.0 - s.min_split_gain) as f64).then_some(Solved {
                    proposal: p,
                    points: next_pts,
                    t: nt,
                    objective: no,
                })
            })
            .collect();
        let best = choose_split(passed, s.min_split_gain as f64);
        history.push(SplitStep {
            instances: set.clone(),
            errors_px: errors.clone(),
            worst_view_px: worst.clone(),
            chamfer_px: o.chamfer_px as f32,
            split: best.as_ref().map(|b| set[b.proposal.index]),
            split_kind: best.as_ref().map(|b| b.proposal.kind.to_string()),
        });
        if let Some(b) = best {
            let parent = set.remove(b.proposal.index);
            for (piece, _) in b.proposal.pieces {
                set.push(match piece {
                    Piece::Node(n) => n,
                    Piece::New {
                        members,
                        level,
                        provenance,
                    } => {
                        let id = work.nodes.len();
                        let mut n =
                            crate::tree::build::node(points, id, Some(parent), level, members);
                        n.provenance = Some(provenance);
                        work.nodes.push(n);
                        id
                    }
                });
            }
            (pts, t, o) = (b.points, b.t, b.objective);
            continue;
        }
        let instances: Vec<Instance> = set
            .iter()
            .zip(&t)
            .zip(&o.instances)
            .map(|((&node, &new_from_old), c)| Instance {
                node,
                new_from_old,
                error_px: c.error_px() as f32,
                forward_px: c.forward_px() as f32,
                backward_px: c.backward_px() as f32,
            })
            .collect();
        if let Some(worst) = instances
            .iter()
            .max_by(|a, b| a.error_px.total_cmp(&b.error_px))
            .filter(|w| w.error_px > s.fail_px)
        {
            return Err(IdentifyError::NotConverged {
                node: worst.node,
                error_px: worst.error_px,
                limit_px: s.fail_px,
            });
        }
        return Ok(Identification {
            converged: !over,
            instances,
            history,
            chamfer_px: o.chamfer_px as f32,
            views: views.iter().map(|v| v.frame).collect(),
            settings: *s,
            seconds: start.elapsed().as_secs_f64(),
            added_nodes: work.nodes.split_off(tree.nodes.len()),
            executed: displacements,
            mask_splits: None,
            mask_joins: None,
        });
    }
}

impl Identification {
    /// The node identification accepted for `node`: a mask split's part answers for the
    /// instance it was split from.
    pub fn identified_node(&self, tree: &Tree, node: usize) -> usize {
        match node
            .checked_sub(tree.nodes.len())
            .and_then(|k| self.added_nodes.get(k))
        {
            Some(n) if n.level == "masks" => n.parent.unwrap_or(node),
            _ => node,
        }
    }

    /// `tree` with the nodes this identification added: the tree its instances index.
    pub fn extended_tree(&self, tree: &Tree) -> Tree {
        let mut t = tree.clone();
        t.nodes.extend(self.added_nodes.iter().cloned());
        t
    }
}

#[cfg(test)]
mod tests;
