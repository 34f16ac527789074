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
    /// What would keep the dataset from training well, in words (empty when nothing does):
    /// no labelled training pixel (at all or at a level), training cameras that do not see
    /// the workspace, image files shared by frames.
    pub warnings: Vec<String>,
}

/// The dataset's summary and what would keep it from training well, as far as the dataset
/// alone tells (`pipeline::check_dataset` adds what the fit's grid would need).
pub fn check(dir: &Path) -> Result<DataSummary, DataError> {
    summarise(&Dataset::open(dir)?)
}

/// `check` of an opened dataset.
pub fn summarise(data: &Dataset) -> Result<DataSummary, DataError> {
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
    let levels = crate::base::LEVELS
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
    let mut warnings = label_warnings(data, &per_frame);
    if data.frames_in(Split::Train).next().is_none() {
        warnings.insert(
            0,
            "no frame has split \"train\": `fit` refuses this dataset".into(),
        );
    }
    warnings.extend(camera_warnings(data));
    warnings.extend(duplicate_warnings(data));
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
        warnings,
    })
}

/// No labelled training pixel, at all (fit refuses it) or at one level (its feature field
/// cannot learn).
fn label_warnings(data: &Dataset, per_frame: &[[(usize, usize); 3]]) -> Vec<String> {
    let train: Vec<usize> = (0..data.frames.len())
        .filter(|&i| data.frames[i].split == Split::Train)
        .collect();
    let labelled = |l: usize| train.iter().map(|&i| per_frame[i][l].1).sum::<usize>();
    let per_level: Vec<usize> = (0..3).map(labelled).collect();
    if per_level.iter().all(|&n| n == 0) {
        return vec![
            "no training pixel is labelled at any mask level: `fit` refuses this dataset".into(),
        ];
    }
    ["coarse", "mid", "fine"]
        .iter()
        .zip(&per_level)
        .filter(|(_, n)| **n == 0)
        .map(|(level, _)| {
            format!(
                "no training pixel is labelled at the {level} level: its feature field cannot learn"
            )
        })
        .collect()
}

/// Training cameras whose image shows none of the workspace box (its corners and centre all
/// behind the camera or outside the image).
fn camera_warnings(data: &Dataset) -> Vec<String> {
    let (lo, hi) = (data.workspace_min, data.workspace_max);
    let probes: Vec<glam::Vec3> = (0..8)
        .map(|c| {
            glam::Vec3::new(
                if c & 1 == 0 { lo.x } else { hi.x },
                if c & 2 == 0 { lo.y } else { hi.y },
                if c & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .chain(std::iter::once(0.5 * (lo + hi)))
        .collect();
    let blind: Vec<usize> = data
        .frames_in(Split::Train)
        .filter(|f| {
            let k = f.camera.intrinsics;
            !probes.iter().any(|&p| {
                let (u, v, depth) = f.camera.project(p);
                depth > 0.0 && (0.0..k.w as f32).contains(&u) && (0.0..k.h as f32).contains(&v)
            })
        })
        .map(|f| f.index)
        .collect();
    let train = data.frames_in(Split::Train).count();
    match blind.len() {
        0 => vec![],
        n if n == train => vec![format!(
            "no training camera sees the workspace ({:?} .. {:?} m): check the poses' convention \
             (OpenGL: the camera looks down its -Z) and ingrid.workspace_min/max",
            lo.to_array(),
            hi.to_array()
        )],
        n => vec![format!(
            "{n} of {train} training cameras do not see the workspace: frames {blind:?}"
        )],
    }
}

/// Image files that more than one frame (or one frame twice) names.
pub fn duplicate_warnings(data: &Dataset) -> Vec<String> {
    let mut users: std::collections::BTreeMap<&Path, Vec<usize>> = Default::default();
    for f in &data.frames {
        let paths = [&f.rgb, &f.normal]
            .into_iter()
            .chain(&f.masks)
            .chain(f.depth.iter())
            .chain(f.instance.iter());
        for p in paths {
            users.entry(p.as_path()).or_default().push(f.index);
        }
    }
    users
        .into_iter()
        .filter(|(_, frames)| frames.len() > 1)
        .map(|(path, frames)| format!("{} is named by frames {frames:?}", path.display()))
        .collect()
}
