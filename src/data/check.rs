//! `check-data`: load every frame of a dataset, validate it, and summarise it.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::{DataError, Dataset, Split};

#[derive(Debug, Clone, Serialize)]
pub struct LevelSummary {
    pub level: &'static str,
    /// Distinct non-zero labels per view.
    pub labels_min: usize,
    pub labels_mean: f32,
    pub labels_max: usize,
    /// Fraction of pixels with a non-zero label.
    pub labelled_fraction: f32,
}

#[derive(Debug, Clone, Serialize)]
pub struct DataSummary {
    pub frames_train: usize,
    pub frames_eval: usize,
    pub width: u32,
    pub height: u32,
    pub levels: Vec<LevelSummary>,
    pub frames_with_depth: usize,
    pub frames_with_instances: usize,
    pub gt_objects: usize,
    pub workspace_min: [f32; 3],
    pub workspace_max: [f32; 3],
}

pub fn check(dir: &Path) -> Result<DataSummary, DataError> {
    let data = Dataset::open(dir)?;
    let per_frame: Vec<[(usize, usize); 3]> = data
        .frames
        .par_iter()
        .map(|frame| {
            let images = data.load_images(frame)?;
            Ok(images.masks.each_ref().map(|labels| {
                let mut seen: Vec<u16> = labels.iter().copied().filter(|&l| l > 0).collect();
                let labelled = seen.len();
                seen.sort_unstable();
                seen.dedup();
                (seen.len(), labelled)
            }))
        })
        .collect::<Result<_, DataError>>()?;
    let pixels: usize = data
        .frames
        .iter()
        .map(|f| (f.camera.intrinsics.w * f.camera.intrinsics.h) as usize)
        .sum();
    let levels = ["coarse", "mid", "fine"]
        .iter()
        .enumerate()
        .map(|(l, &level)| {
            let counts: Vec<usize> = per_frame.iter().map(|f| f[l].0).collect();
            let labelled: usize = per_frame.iter().map(|f| f[l].1).sum();
            LevelSummary {
                level,
                labels_min: counts.iter().copied().min().unwrap_or(0),
                labels_mean: counts.iter().sum::<usize>() as f32 / counts.len().max(1) as f32,
                labels_max: counts.iter().copied().max().unwrap_or(0),
                labelled_fraction: labelled as f32 / pixels.max(1) as f32,
            }
        })
        .collect();
    let k = data.frames[0].camera.intrinsics;
    Ok(DataSummary {
        frames_train: data.frames_in(Split::Train).count(),
        frames_eval: data.frames_in(Split::Eval).count(),
        width: k.w,
        height: k.h,
        levels,
        frames_with_depth: data.frames.iter().filter(|f| f.depth.is_some()).count(),
        frames_with_instances: data.frames.iter().filter(|f| f.instance.is_some()).count(),
        gt_objects: data.gt_objects.len(),
        workspace_min: data.workspace_min.to_array(),
        workspace_max: data.workspace_max.to_array(),
    })
}
