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
pub mod mask_split;
pub mod split;
mod views;

pub use answer::{ComponentAnswer, PASSIVE_LEVEL, answer};
pub use file::{InstanceJson, InstancesFile, InstancesFileError, read_instances, write_instances};
pub use views::{farthest_point_views, load_views, views_problem};

use glam::{Mat4, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::field::points::SurfacePoints;
use crate::tree::Tree;
use chamfer::{ObservedView, objective, perturb};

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

/// Each instance's worst error over the views where at least `MIN_VIEW_RESIDUALS` residuals
/// are charged to it: an instance is one body only if every view it shows in agrees.
fn worst_view_errors(
    points: &[Vec<Vec3>],
    t: &[Mat4],
    views: &[ObservedView],
    cap_px: f32,
) -> Vec<f32> {
    let mut worst = vec![0.0f32; points.len()];
    for k in 0..views.len() {
        let o = objective(points, t, &views[k..=k], cap_px, false);
        for (w, c) in worst.iter_mut().zip(&o.instances) {
            if c.forward_n + c.backward_n >= MIN_VIEW_RESIDUALS {
                *w = w.max(c.error_px() as f32);
            }
        }
    }
    worst
}

/// Whether the motions `t` of the point sets `pieces` agree: each piece's centroid moves the
/// same within `snap_m`, and their rotations differ by at most `snap_deg`.
fn one_motion(pieces: &[Vec<Vec3>], t: &[Mat4], s: &IdentifySettings) -> bool {
    let motion = |k: usize| {
        let c = pieces[k].iter().copied().sum::<Vec3>() / pieces[k].len().max(1) as f32;
        let (_, r, _) = t[k].to_scale_rotation_translation();
        (t[k].transform_point3(c) - c, r)
    };
    let (d0, r0) = motion(0);
    (1..pieces.len()).all(|k| {
        let (d, r) = motion(k);
        (d - d0).length() <= s.snap_m
            && (r0.inverse() * r).to_axis_angle().1.abs() <= s.snap_deg.to_radians()
    })
}

/// The split to keep of those that lowered the objective enough. A split at the grasp is what
/// the robot did: it goes before any that only the silhouettes suggest, however close their
/// Chamfer distances, unless the tree's own nodes explain the views as well (within
/// `tolerance`): feature clusters draw an object's boundary better than a growth from the
/// fingers that stops where the motion stops explaining pixels (touching_blocks: 0.751 px
/// with the blocks' fine nodes, 0.756 px grown). Without a grasp split, the lowest wins.
fn choose_split(passed: Vec<Solved>, tolerance: f64) -> Option<Solved> {
    let lowest = |kind: fn(&str) -> bool| {
        passed
            .iter()
            .enumerate()
            .filter(|(_, p)| kind(p.proposal.kind))
            .min_by(|a, b| {
                a.1.objective
                    .chamfer_px
                    .total_cmp(&b.1.objective.chamfer_px)
            })
            .map(|(k, p)| (k, p.objective.chamfer_px))
    };
    let grasp = lowest(|k| k == "grasp");
    let tree = lowest(|k| k.starts_with("children"));
    let any = lowest(|_| true);
    let pick = match (grasp, tree) {
        (Some((_, g)), Some((k, c))) if c <= g * (1.0 + tolerance) => Some(k),
        (Some((k, _)), _) => Some(k),
        _ => any.map(|(k, _)| k),
    }?;
    passed.into_iter().nth(pick)
}

/// How far `t` moves the centroid of `piece`.
fn centroid_shift(piece: &[Vec3], t: &Mat4) -> Vec3 {
    let c = piece.iter().copied().sum::<Vec3>() / piece.len().max(1) as f32;
    t.transform_point3(c) - c
}

/// Whether the centroid of `piece` moved by `t` lands within `EXECUTED_MATCH_M` of where one
/// of the executed `displacements` takes it.
fn went_as_executed(piece: &[Vec3], t: &Mat4, displacements: &[Vec3]) -> bool {
    let moved = centroid_shift(piece, t);
    displacements
        .iter()
        .any(|d| (moved - *d).length() <= answer::EXECUTED_MATCH_M)
}

/// Views with fewer residuals than this for an instance do not judge it.
pub const MIN_VIEW_RESIDUALS: usize = 20;

/// Fits every instance's motion from its candidate starts; returns the motions and the
/// objective at the end.
fn solve(
    points: &[Vec<Vec3>],
    starts: &[Vec<Mat4>],
    views: &[ObservedView],
    executed: &[Vec3],
    s: &IdentifySettings,
) -> (Vec<Mat4>, chamfer::Objective) {
    // each instance takes the start that lowers the whole objective most, the others held at
    // theirs (greedy, in order); not its own share: a cube lifted out of a bowl costs nothing
    // left where it was (inside the bowl's silhouette) while the pixels where it went are
    // charged to the bowl
    let mut t: Vec<Mat4> = starts.iter().map(|c| c[0]).collect();
    for i in 0..t.len() {
        if starts[i].len() < 2 {
            continue; // nothing to choose (and a whole objective to spare)
        }
        let mut best = (f64::INFINITY, t[i]);
        for &c in &starts[i] {
            t[i] = c;
            let o = objective(points, &t, views, s.cap_px, false);
            if o.squared < best.0 {
                best = (o.squared, c);
            }
        }
        t[i] = best.1;
    }
    let mut lambda = 1e-3;
    let mut current = objective(points, &t, views, s.cap_px, true);
    for _ in 0..s.iterations {
        let proposal: Vec<Mat4> = t
            .iter()
            .enumerate()
            .map(|(i, ti)| {
                let c = points[i]
                    .iter()
                    .map(|&x| ti.transform_point3(x))
                    .sum::<Vec3>()
                    / points[i].len().max(1) as f32;
                match chamfer::damped_step(&current.systems[i], lambda) {
                    Some(d) => perturb(ti, &d, c),
                    None => *ti,
                }
            })
            .collect();
        let next = objective(points, &proposal, views, s.cap_px, true);
        if next.squared < current.squared {
            t = proposal;
            let done = current.squared - next.squared < 1e-6 * current.squared;
            current = next;
            lambda = (lambda * 0.3).max(1e-7);
            if done {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e6 {
                break;
            }
        }
    }
    let mut now = objective(points, &t, views, s.cap_px, false);
    // A rotation that explains the views hardly better than none is none (a symmetric
    // object's spin about its axis is invisible), and so is a small motion: few views leave
    // them loosely pinned, and a pasted copy would blur the object.
    for i in 0..t.len() {
        let c = points[i].iter().copied().sum::<Vec3>() / points[i].len().max(1) as f32;
        let shift = Mat4::from_translation(t[i].transform_point3(c) - c);
        let (_, r, tr) = t[i].to_scale_rotation_translation();
        let small = tr.length() <= s.snap_m && r.to_axis_angle().1.abs() <= s.snap_deg.to_radians();
        // the same without the vertical part: objects are carried level, and few views
        // pin the height loosely
        let level = {
            let t = shift.w_axis.truncate();
            Mat4::from_translation(Vec3::new(t.x, t.y, 0.0))
        };
        // what the robot did, when the fit is near it: the arm knows the displacement to a
        // millimetre, while views that show the object near their border pull it inward
        // (touching_blocks' mug: 7 mm short from 16 views, 2 mm from 2)
        let as_executed = executed
            .iter()
            .find(|d| (shift.w_axis.truncate() - **d).length() <= s.snap_m)
            .map(|&d| Mat4::from_translation(d));
        let simpler = [
            Some(shift),
            Some(level),
            as_executed,
            small.then_some(Mat4::IDENTITY),
        ];
        for candidate in simpler.into_iter().flatten() {
            let mut trial = t.clone();
            trial[i] = candidate;
            let o = objective(points, &trial, views, s.cap_px, false);
            if o.instances[i].error_px() <= now.instances[i].error_px() * 1.1 + 0.05 {
                (t, now) = (trial, o);
            }
        }
    }
    (t, now)
}

/// One piece of a proposed split: a node of the tree, or a new node of the given members.
#[derive(Debug, Clone)]
enum Piece {
    Node(usize),
    New {
        members: Vec<u32>,
        level: &'static str,
        provenance: String,
    },
}

/// A proposal solved: the instances' points, motions and objective with it.
struct Solved {
    proposal: Proposal,
    points: Vec<Vec<Vec3>>,
    t: Vec<Mat4>,
    objective: chamfer::Objective,
}

/// A proposed split: the instance at `index` replaced by `pieces`, each with its starts.
struct Proposal {
    index: usize,
    kind: &'static str,
    pieces: Vec<(Piece, Vec<Mat4>)>,
}

/// Points this many voxels beyond the gripper's half opening from its centre are between
/// its fingers (the surface it closed on).
pub const GRASP_SEED_VOXELS: f32 = 2.0;

/// The proposal that replaces `node` by the points that `moved` (with `moved` as its start)
/// and those that stayed; `why` says how the moved ones were found.
fn two_bodies(
    index: usize,
    node: usize,
    kind: &'static str,
    follow: Vec<u32>,
    stay: Vec<u32>,
    moved: Mat4,
    why: &str,
) -> Proposal {
    Proposal {
        index,
        kind,
        pieces: vec![
            (
                Piece::New {
                    members: follow,
                    level: "moved",
                    provenance: format!("the points of node {node} that {why}"),
                },
                vec![moved, Mat4::IDENTITY],
            ),
            (
                Piece::New {
                    members: stay,
                    level: "static",
                    provenance: format!(
                        "the points of node {node} that the new views show in place"
                    ),
                },
                vec![Mat4::IDENTITY, moved],
            ),
        ],
    }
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
                forward_px: (c.forward_sum / c.forward_n.max(1) as f64) as f32,
                backward_px: (c.backward_sum / c.backward_n.max(1) as f64) as f32,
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
