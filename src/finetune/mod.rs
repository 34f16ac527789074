//! The geometry update after an interaction (paper IV-D): cut and paste of the identified
//! instances (`paste.rs`), then finetuning with the few new images. Four methods, as in the
//! paper's Table I:
//! - `update`: cut and paste only;
//! - `update+finetune`: then every voxel finetuned with the field's losses;
//! - `update+finetune+visibility` (INGRID): only instances showing surface that was unseen
//!   before (visibility < `keep_visibility`) and is seen now from the new views are finetuned,
//!   and within them only the low-visibility voxels and the empty space around; their
//!   well-seen voxels and every other instance stay exactly as pasted (masked Adam's trainable
//!   mask). The trainable voxels of the stale space (what the cut emptied, where a moved
//!   instance now stands) inside the new views' visual hull start as a fit starts
//!   (`reopen_unknown_space`), so that surface can grow where the old field had none;
//! - `scratch`: a new field trained on the new images alone.

pub mod paste;

use serde::{Deserialize, Serialize};

use crate::field::FeatureField;
use crate::field::GeometryField;
use crate::field::train::fit::{FitError, FitSettings, Fitter, INITIAL_DENSITY};
use crate::field::train::training_rays::TrainingRays;
use crate::gpu::GpuContext;
use crate::visibility::VisibilityField;
use paste::{NO_INSTANCE, Pasted};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Method {
    #[serde(rename = "update")]
    Update,
    #[serde(rename = "update+finetune")]
    UpdateFinetune,
    #[serde(rename = "update+finetune+visibility")]
    UpdateFinetuneVisibility,
    #[serde(rename = "scratch")]
    Scratch,
}

impl Method {
    pub const ALL: [Method; 4] = [
        Method::UpdateFinetuneVisibility,
        Method::UpdateFinetune,
        Method::Update,
        Method::Scratch,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            Method::Update => "update",
            Method::UpdateFinetune => "update+finetune",
            Method::UpdateFinetuneVisibility => "update+finetune+visibility",
            Method::Scratch => "scratch",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }

    pub fn uses_identification(&self) -> bool {
        *self != Method::Scratch
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FinetuneSettings {
    /// Finetuning steps from 2 new views (both finetune methods); `steps_for` scales them
    /// with the number of views.
    pub iters: u32,
    pub rays_per_step: u32,
    /// Adam's rate for every field. Twice the fit's starting rate: a finetuning has 60-170
    /// steps to grow what the new views show. On the seven built-in scenes (noisy 1,000-step
    /// runs, trial 0) U+F+V's mean IoU from 2 / 16 views was 0.899 / 0.924 at 0.05, 0.909 /
    /// 0.932 at 0.1, 0.914 / 0.937 at 0.2 and 0.912 / 0.940 at 0.4, where single_mug fell
    /// from 0.885 (0.05) to 0.862 from 2 views (BENCHMARKS.md, 2026-12-21, tenth session).
    pub lr: f32,
    /// Voxels seen at least this well before (visibility) are kept as pasted.
    pub keep_visibility: f32,
    /// An instance is finetuned when at least this many of its voxels were unseen before and
    /// are seen from the new views.
    pub min_newly_visible: usize,
    /// Empty space this far around a finetuned instance may fill in, metres.
    pub region_pad_m: f32,
    /// Steps of the `scratch` baseline.
    pub scratch_iters: u32,
    /// Contrastive pairs per level per finetuning step (the fit's 256 would double the
    /// finetune's time; 0 leaves the features as pasted).
    pub feature_pairs_per_level: usize,
    /// Raw density that the selective finetuning's stale trainable voxels inside the new
    /// views' visual hull start from at least (`reopen_unknown_space`); the fit's own starting
    /// value by default; one below every density (-100) keeps the pasted field as it is.
    pub unknown_density: f32,
}

impl Default for FinetuneSettings {
    fn default() -> Self {
        Self {
            iters: 60,
            rays_per_step: 4096,
            lr: 0.2,
            keep_visibility: 0.5,
            min_newly_visible: 10,
            region_pad_m: 0.02,
            scratch_iters: 400,
            feature_pairs_per_level: 64,
            unknown_density: INITIAL_DENSITY,
        }
    }
}

impl FinetuneSettings {
    /// Finetuning steps for `views` new views: `iters` at 2 views, growing with the square
    /// root of their number (more views hold more to fit; a batch of the same size still
    /// covers every view each few steps): 60, 85, 120, 170 at 2, 4, 8, 16 views.
    pub fn steps_for(&self, views: usize) -> u32 {
        let scale = (views.max(2) as f32 / 2.0).sqrt();
        ((self.iters as f32 * scale).round() as u32).max(1)
    }
}

/// Per instance: how many of its voxels were unseen before and are seen from the new views.
pub fn newly_visible(
    pasted: &Pasted,
    new_views: &VisibilityField,
    instances: usize,
    s: &FinetuneSettings,
) -> Vec<usize> {
    let mut count = vec![0; instances];
    for (v, &o) in pasted.owner.iter().enumerate() {
        let before = pasted.visibility.values[v];
        if o != NO_INSTANCE
            && (0.0..s.keep_visibility).contains(&before)
            && new_views.values[v] >= s.keep_visibility
        {
            count[o as usize] += 1;
        }
    }
    count
}

/// Per voxel, 1 where finetuning may change it: inside the padded box of a `targets` instance,
/// not owned by another instance, and not seen well before.
pub fn trainable_voxels(pasted: &Pasted, targets: &[bool], s: &FinetuneSettings) -> Vec<u32> {
    let grid = pasted.geometry.grid;
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let pad = (s.region_pad_m / grid.voxel_size).ceil() as i64;
    let mut boxes = vec![([i64::MAX; 3], [i64::MIN; 3]); targets.len()];
    for (v, &o) in pasted.owner.iter().enumerate() {
        if o != NO_INSTANCE && targets[o as usize] {
            let p = [
                (v % nx) as i64,
                ((v / nx) % ny) as i64,
                (v / (nx * ny)) as i64,
            ];
            let b = &mut boxes[o as usize];
            for (a, &x) in p.iter().enumerate() {
                b.0[a] = b.0[a].min(x - pad);
                b.1[a] = b.1[a].max(x + pad);
            }
        }
    }
    (0..grid.voxel_count())
        .map(|v| {
            let p = [
                (v % nx) as i64,
                ((v / nx) % ny) as i64,
                (v / (nx * ny)) as i64,
            ];
            let o = pasted.owner[v];
            let in_region = (0..targets.len()).any(|i| {
                targets[i]
                    && (o == NO_INSTANCE || o == i as u32)
                    && (0..3).all(|a| (boxes[i].0[a]..=boxes[i].1[a]).contains(&p[a]))
            });
            let seen = pasted.visibility.values[v] >= s.keep_visibility;
            (in_region && !seen) as u32
        })
        .collect()
}

/// Per voxel, whether the old field's emptiness there says nothing of the scene after the
/// move: the voxels the cut emptied (`owner_before` held a moved instance there, now nobody
/// does: what the instance hid or touched, such as the face of a cup it sat in) and the
/// region a moved `targets` instance now occupies (its box + `region_pad_m` at its new pose,
/// not owned by another instance: a lifted cup's hidden bottom is empty space where the cup
/// now stands). Everywhere else the old views' empty space still holds (the inside of a bowl
/// the cube left: the new views' masks could not carve that concavity again).
pub fn stale_space(
    pasted: &Pasted,
    owner_before: &[u32],
    instances: &[crate::identify::Instance],
    targets: &[bool],
    s: &FinetuneSettings,
) -> Vec<bool> {
    let moved_targets: Vec<bool> = targets
        .iter()
        .zip(instances)
        .map(|(&t, i)| t && i.moved())
        .collect();
    let around_moved = trainable_voxels(pasted, &moved_targets, s);
    (0..pasted.owner.len())
        .map(|v| {
            let vacated = owner_before[v] != NO_INSTANCE && pasted.owner[v] == NO_INSTANCE;
            vacated || around_moved[v] != 0
        })
        .collect()
}

/// The field a selective finetuning starts from: `pasted` with the density of every
/// `trainable` voxel in `reopen` (the stale space, `stale_space`, inside the new views' visual
/// hull, `TrainingRays::hull`) raised to at least `unknown_density`. That space holds the
/// carved density (-8), which the occupancy grid skips (no ray samples it, no gradient reaches
/// it) and which 60 Adam steps (each moves a parameter by about the rate) could barely raise,
/// so the new views could not grow surface there; the hull keeps what they see as background
/// empty.
pub fn reopen_unknown_space(
    pasted: &GeometryField,
    trainable: &[u32],
    reopen: &[bool],
    unknown_density: f32,
) -> GeometryField {
    let mut start = pasted.clone();
    let density = &mut start.values[..pasted.grid.voxel_count()];
    for ((d, &t), &inside) in density.iter_mut().zip(trainable).zip(reopen) {
        if t != 0 && inside && *d < unknown_density {
            *d = unknown_density;
        }
    }
    start
}

/// Finetunes `init` (and `features`, when given and `settings` keep feature fields) with
/// `rays` (the new images), only the `trainable` voxels when given; `settings` are
/// `finetune_fit_settings`'. Returns the geometry and the features (as given when untrained).
pub fn finetune(
    ctx: &GpuContext,
    workspace: (glam::Vec3, glam::Vec3),
    init: &GeometryField,
    features: Option<&FeatureField>,
    rays: &TrainingRays,
    mut settings: FitSettings,
    trainable: Option<&[u32]>,
) -> Result<(GeometryField, Option<FeatureField>), FitError> {
    if features.is_none() {
        settings.features.dim = 0;
    }
    let features_init = features.filter(|_| settings.features.dim > 0);
    let mut fitter = Fitter::with_features(ctx, workspace, settings, Some(init), features_init)?;
    if let Some(t) = trainable {
        fitter.set_trainable(t)?;
    }
    for _ in 0..settings.iters {
        fitter.step(rays, None);
    }
    let trained = fitter.features()?;
    Ok((fitter.field()?, trained.or_else(|| features.cloned())))
}

/// The fit settings of a finetuning run from `views` new views: the run's own losses, fewer
/// rays, a lower rate for every field, the consistency term and the features on from the start
/// (the surface already exists), `s.steps_for(views)` steps.
pub fn finetune_fit_settings(fit: &FitSettings, s: &FinetuneSettings, views: usize) -> FitSettings {
    let mut f = *fit;
    f.iters = s.steps_for(views);
    f.rays_per_step = s.rays_per_step;
    f.lr_density = s.lr;
    f.lr_normal = s.lr;
    f.consistency_start_fraction = 0.0;
    f.features.start_fraction = 0.0;
    f.features.lr = s.lr;
    f.features.pairs_per_level = s.feature_pairs_per_level;
    if s.feature_pairs_per_level == 0 {
        f.features.dim = 0;
    }
    f
}

#[cfg(test)]
mod tests;
