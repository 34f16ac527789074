//! The paper's metrics: 3D-box precision and recall and mask recall of instance sets
//! (Table II, Fig. 7), and the geometry of an updated field on novel views (Table I,
//! `geometry.rs`). The fit's own figures come from the same tallies (`fit_figures`).

mod boxes;
mod features;
mod geometry;
mod instance_box;
mod masks;
mod methods;
mod perfect;
mod spread;

pub use boxes::{BoxScores, box_iou, box_scores, hungarian_max};
pub use features::{FeatureFigures, evaluate_features};
pub use geometry::{
    EvalFigures, GeometryEvalError, GeometryScores, VSD_DELTA_M, VSD_TAU_M, fit_figures,
    score_geometry,
};
pub use instance_box::{MIN_SEEN_POINTS, instance_box};
pub use masks::{
    MASK_IOU_THRESHOLD, MIN_GT_PIXELS, MaskRecall, MaskView, SHOWN_POINT_BEHIND_VOXELS,
    SHOWN_POINT_FRONT_VOXELS, SHOWN_POINT_RADIUS_VOXELS, mask_recall, rendered_front,
    rendered_mask_views, shown_points, splat_points,
};
pub use methods::{
    InstanceSets, MethodScores, PERFECT_GROUPING, PERFECT_GROUPING_ALL, TreeEval, evaluate_tree,
    figure, perfect_grouping_of, score_instances,
};
pub use perfect::{
    DEPTH_TOLERANCE_VOXELS, NEAREST_LABEL_REACH_M, ground_truth_labels, nearest_labels,
    perfect_grouping,
};
pub use spread::Spread;
