//! Table II for a tree: the instances of each level alone (passive baselines) and the tree's
//! leaves, scored by box precision / recall and mask recall against the dataset's objects,
//! beside the perfect grouping of the same points (`perfect.rs`), the bound of any grouping, and
//! its twin over every point.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::{
    MaskView, box_scores, ground_truth_labels, instance_box, mask_recall, nearest_labels,
    perfect_grouping,
};
use crate::cluster::LevelClusters;
use crate::data::{DataError, Dataset};
use crate::field::points::SurfacePoints;
use crate::tree::Tree;

/// The method name of the perfect-grouping bound in Table II.
pub const PERFECT_GROUPING: &str = "perfect_grouping";

/// The method name of the perfect grouping of every point (`perfect::nearest_labels`).
pub const PERFECT_GROUPING_ALL: &str = "perfect_grouping_all";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MethodScores {
    pub method: String,
    pub instances: usize,
    /// `None` where it cannot be computed (no instance; no ground-truth object for recall).
    pub precision: Option<f32>,
    pub recall: Option<f32>,
    /// `None` for `perfect_grouping` (not `perfect_grouping_all`): it holds only the points
    /// some training view labels, and pixels that show the others are in none of its masks.
    pub mask_recall: Option<f32>,
    pub precision_one_to_one: Option<f32>,
    pub recall_one_to_one: Option<f32>,
    pub mask_mean_best_iou: Option<f32>,
}

/// `RUN/tree_eval.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TreeEval {
    pub methods: Vec<MethodScores>,
    pub matching: String,
    pub mask_iou_threshold: f32,
    pub mask_pairs: usize,
    pub gt_objects: usize,
}

/// `x` to three decimals, or "n/a" when it cannot be computed.
pub fn figure(x: Option<f32>) -> String {
    x.map_or_else(|| "n/a".into(), |v| format!("{v:.3}"))
}

/// Box precision / recall of `instances` (point index lists) against the dataset's objects
/// and their mask recall over `views` (`rendered_mask_views`), with the number of (view,
/// object) pairs the mask recall counted. Boxes are `instance_box`es: of the seen points
/// (`seen`, when known), down to their support.
pub fn score_instances(
    data: &Dataset,
    points: &SurfacePoints,
    seen: Option<&[bool]>,
    views: &[MaskView],
    method: &str,
    instances: &[Vec<u32>],
) -> (MethodScores, usize) {
    let gt: Vec<(Vec3, Vec3)> = data
        .gt_objects
        .iter()
        .map(|o| (Vec3::from(o.bbox_min), Vec3::from(o.bbox_max)))
        .collect();
    let boxes: Vec<(Vec3, Vec3)> = instances
        .iter()
        .map(|m| instance_box(points, seen, m).unwrap_or((Vec3::ZERO, Vec3::ZERO)))
        .collect();
    let b = box_scores(&boxes, &gt);
    let m = mask_recall(views, points.positions.len(), instances);
    let masks = method != PERFECT_GROUPING;
    (
        MethodScores {
            method: method.to_string(),
            instances: instances.len(),
            precision: b.precision,
            recall: b.recall,
            mask_recall: m.recall.filter(|_| masks),
            precision_one_to_one: b.precision_one_to_one,
            recall_one_to_one: b.recall_one_to_one,
            mask_mean_best_iou: m.mean_best_iou.filter(|_| masks),
        },
        m.total,
    )
}

/// Named instance sets of Table II: (method, each instance's point indices).
pub type InstanceSets = Vec<(String, Vec<Vec<u32>>)>;

/// The two perfect groupings of `points` by `data`'s training views, named as Table II names
/// them (of the verified points; of every point), when the views have instance and depth
/// images.
pub fn perfect_grouping_of(
    data: &Dataset,
    points: &SurfacePoints,
) -> Result<InstanceSets, DataError> {
    Ok(ground_truth_labels(data, points)?
        .map(|labels| {
            vec![
                (PERFECT_GROUPING.into(), perfect_grouping(&labels)),
                (
                    PERFECT_GROUPING_ALL.into(),
                    perfect_grouping(&nearest_labels(points, &labels)),
                ),
            ]
        })
        .unwrap_or_default())
}

/// Scores the instances of each level alone and the tree's leaves, and the two perfect
/// groupings; masks over `views` (`rendered_mask_views`).
pub fn evaluate_tree(
    data: &Dataset,
    points: &SurfacePoints,
    seen: Option<&[bool]>,
    views: &[MaskView],
    levels: &[LevelClusters],
    tree: &Tree,
) -> Result<TreeEval, DataError> {
    let gt: Vec<(Vec3, Vec3)> = data
        .gt_objects
        .iter()
        .map(|o| (Vec3::from(o.bbox_min), Vec3::from(o.bbox_max)))
        .collect();
    let mut sets: InstanceSets = levels
        .iter()
        .map(|l| (l.level.to_string(), l.members()))
        .collect();
    sets.push((
        "leaves".into(),
        tree.leaves().map(|n| n.points.clone()).collect(),
    ));
    sets.extend(perfect_grouping_of(data, points)?);
    let mut methods = Vec::new();
    let mut pairs = 0;
    for (method, instances) in sets {
        let (scores, counted) = score_instances(data, points, seen, views, &method, &instances);
        pairs = counted;
        methods.push(scores);
    }
    Ok(TreeEval {
        methods,
        matching: "precision / recall: best-IoU match per predicted box / per ground-truth box \
                   (matches may repeat); *_one_to_one: Hungarian assignment maximising the summed \
                   IoU, unmatched boxes count 0. Boxes: axis-aligned, an instance's box spans its \
                   seen surface points (visibility >= 0.5, when the run has visibility) and \
                   reaches down to what it rests on (other points under it, or the table); \
                   perfect_grouping: the run's points grouped by the ground-truth object the \
                   training views see at them, the bound of any grouping; perfect_grouping_all: \
                   every point, an unverified one (fog, unseen surface) with the object of the \
                   nearest verified point within 3 cm: a right grouping that drops nothing (a \
                   reference, not a bound: leaving fog out as noise can score above it). Masks: \
                   the pixels of the run's rendered field that show an instance's points (the \
                   first point along each ray, within 1 voxel, from 2 voxels in front of where \
                   the ray reaches opacity 0.5 to 8 behind)."
            .into(),
        mask_iou_threshold: super::MASK_IOU_THRESHOLD,
        mask_pairs: pairs,
        gt_objects: gt.len(),
    })
}
