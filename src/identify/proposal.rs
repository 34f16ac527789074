//! The splits identification proposes: an instance replaced by tree nodes or by new nodes of
//! its points, each piece with the motions it starts from, and the choice among those solved.

use glam::{Mat4, Vec3};

use super::chamfer;

/// The split to keep of those that lowered the objective enough. A split at the grasp is what
/// the robot did: it goes before any that only the silhouettes suggest, however close their
/// Chamfer distances, unless the tree's own nodes explain the views as well (within
/// `tolerance`): feature clusters draw an object's boundary better than a growth from the
/// fingers that stops where the motion stops explaining pixels (touching_blocks: 0.751 px
/// with the blocks' fine nodes, 0.756 px grown). Without a grasp split, the lowest wins.
pub(super) fn choose_split(passed: Vec<Solved>, tolerance: f64) -> Option<Solved> {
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

/// One piece of a proposed split: a node of the tree, or a new node of the given members.
#[derive(Debug, Clone)]
pub(super) enum Piece {
    Node(usize),
    New {
        members: Vec<u32>,
        level: &'static str,
        provenance: String,
    },
}

/// A proposal solved: the instances' points, motions and objective with it.
pub(super) struct Solved {
    pub(super) proposal: Proposal,
    pub(super) points: Vec<Vec<Vec3>>,
    pub(super) t: Vec<Mat4>,
    pub(super) objective: chamfer::Objective,
}

/// A proposed split: the instance at `index` replaced by `pieces`, each with its starts.
pub(super) struct Proposal {
    pub(super) index: usize,
    pub(super) kind: &'static str,
    pub(super) pieces: Vec<(Piece, Vec<Mat4>)>,
}

/// Points this many voxels beyond the gripper's half opening from its centre are between
/// its fingers (the surface it closed on).
pub const GRASP_SEED_VOXELS: f32 = 2.0;

/// The proposal that replaces `node` by the points that `moved` (with `moved` as its start)
/// and those that stayed; `why` says how the moved ones were found.
pub(super) fn two_bodies(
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
