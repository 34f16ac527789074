//! The paper's metrics: 3D-box precision and recall and mask recall of instance sets
//! (Table II, Fig. 7). The geometry metrics of the fit are in `field::fit::evaluate`.

mod boxes;
mod masks;
mod methods;

pub use boxes::{BoxScores, box_iou, box_scores, hungarian_max};
pub use masks::{MASK_IOU_THRESHOLD, MIN_GT_PIXELS, MaskRecall, mask_recall, splat_points};
pub use methods::{MethodScores, TreeEval, evaluate_tree};
