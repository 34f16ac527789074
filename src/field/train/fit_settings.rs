//! What a fit is configured by (`fit.json`'s `settings`, `fit --set KEY=VALUE`), its
//! defaults and the checks made before anything is allocated.

use serde::Serialize;

use super::feature_fit::FeatureSettings;
use super::fit::FitError;
use crate::field::kernels::geometry_step::GeometryWeights;
use crate::field::kernels::raymarch::MarchSettings;

/// How much coarser the grid of a coarse to fine fit's first stage is (`coarse_steps`).
pub const COARSE_FACTOR: f32 = 2.0;

/// Everything a fit is configured by; defaults are the predecessors' (see method notes).
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
#[serde(default)] // fit.json from older versions lacks newer keys
pub struct FitSettings {
    pub iters: u32,
    /// Metres per voxel.
    pub voxel: f32,
    pub rays_per_step: u32,
    /// Fraction of each batch drawn from labelled pixels (the rest from all pixels). 0 by
    /// default: on single_mug 0.5 raised eval IoU 0.918 -> 0.931 but doubled the step time
    /// (labelled rays march through the objects) and worsened the expected depth.
    pub labelled_fraction: f32,
    pub seed: u64,
    /// Samples per voxel along a ray (DVGO: 2).
    pub samples_per_voxel: f32,
    pub alpha_init: f32,
    pub w_mask: f32,
    pub w_normal: f32,
    /// 1: the normal loss also moves density (its true gradient); 0: it trains the normal
    /// grid only, and density is shaped by the other terms.
    pub normal_to_density: f32,
    pub w_background: f32,
    /// Density-normal consistency (Eq. 2), switched on after `consistency_start_fraction`
    /// of the iterations: from the first step it fogs the field (method notes).
    pub w_consistency: f32,
    pub consistency_start_fraction: f32,
    /// Distortion (mip-NeRF 360's, voxel units): one thin surface per ray instead of fog.
    pub w_distortion: f32,
    pub w_tv: f32,
    pub lr_density: f32,
    pub lr_normal: f32,
    /// Learning rates decay by 10x over this many steps (DVGO: 20k).
    pub lr_decay_steps: u32,
    /// Space carving before training: voxels that at least this fraction of the views that
    /// see them see as background start empty (0 turns carving off).
    pub carve_fraction: f32,
    /// Coarse to fine (DVGO grows its grid alike): the first `coarse_fraction` of the steps
    /// fit a grid of `COARSE_FACTOR` times the voxel size, without feature fields, and the
    /// coarse field, resampled, starts the rest of the fit at `voxel`. 0 fits at `voxel`
    /// throughout. The default, 2,000 steps with a quarter coarse, matches 6,000 fine steps
    /// (BENCHMARKS.md, 2026-12-25). A fit.json without the key was fitted fine throughout: 0.
    #[serde(default)]
    pub coarse_fraction: f32,
    /// The three contrastive feature fields.
    pub features: FeatureSettings,
    /// Largest storage binding to use (default: the device's); grids above it are split.
    pub max_binding_bytes: Option<u64>,
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            iters: 2000,
            voxel: 0.005,
            rays_per_step: 8192,
            labelled_fraction: 0.0,
            seed: 0,
            samples_per_voxel: 2.0,
            alpha_init: 1e-2,
            w_mask: 1.0,
            w_normal: 0.1,
            normal_to_density: 1.0,
            w_background: 0.01,
            w_consistency: 0.01,
            consistency_start_fraction: 0.5,
            w_distortion: 0.01,
            w_tv: 1e-5,
            lr_density: 0.1,
            lr_normal: 0.1,
            lr_decay_steps: 20_000,
            carve_fraction: 0.2,
            coarse_fraction: 0.25,
            features: FeatureSettings::default(),
            max_binding_bytes: None,
        }
    }
}

impl FitSettings {
    /// The defaults with a front end's common choices (`--iters`, `--voxel`, `--rays`,
    /// `--feature-dim`; each `None` keeps its default) and the batches' seed. A voxel size
    /// must be a positive finite number of metres: a NaN would reach the overrides as JSON
    /// null and be reported as a bad `--set`.
    pub fn with_choices(
        iters: Option<u32>,
        voxel: Option<f32>,
        rays: Option<u32>,
        feature_dim: Option<usize>,
        seed: u64,
    ) -> Result<Self, FitError> {
        if let Some(v) = voxel.filter(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(FitError::Settings(format!(
                "--voxel must be a positive finite number of metres, got {v}"
            )));
        }
        let defaults = FitSettings::default();
        Ok(FitSettings {
            iters: iters.unwrap_or(defaults.iters),
            voxel: voxel.unwrap_or(defaults.voxel),
            rays_per_step: rays.unwrap_or(defaults.rays_per_step),
            seed,
            features: FeatureSettings {
                dim: feature_dim.unwrap_or(defaults.features.dim),
                ..defaults.features
            },
            ..defaults
        })
    }

    /// These settings with `key=value` overrides applied, keys as in fit.json's `settings`
    /// (`w_consistency=0.05`, `features.margin=0.5`).
    pub fn with_overrides(&self, overrides: &[String]) -> Result<Self, FitError> {
        Ok(crate::settings::with_overrides(self, overrides)?)
    }

    /// The settings of a coarse to fine fit's first stage: `COARSE_FACTOR` times the voxel
    /// size, no feature fields (they start on the fine grid), every schedule unchanged.
    pub fn coarse_stage(&self) -> Self {
        FitSettings {
            voxel: self.voxel * COARSE_FACTOR,
            coarse_fraction: 0.0,
            features: FeatureSettings {
                dim: 0,
                ..self.features
            },
            ..*self
        }
    }

    /// The steps of the coarse stage (`coarse_fraction` of `iters`).
    pub fn coarse_steps(&self) -> u32 {
        (self.coarse_fraction * self.iters as f32) as u32
    }

    pub fn march(&self) -> MarchSettings {
        MarchSettings {
            step: self.voxel / self.samples_per_voxel,
            shift: (1.0 / (1.0 - self.alpha_init) - 1.0).ln(),
            ..MarchSettings::for_voxel(self.voxel)
        }
    }

    /// The loss weights at `step` (1-based).
    pub fn weights(&self, step: u32) -> GeometryWeights {
        let consistency_on = step as f32 > self.consistency_start_fraction * self.iters as f32;
        GeometryWeights {
            mask: self.w_mask,
            normal: self.w_normal,
            background: self.w_background,
            consistency: if consistency_on {
                self.w_consistency
            } else {
                0.0
            },
            distortion: self.w_distortion,
            normal_to_density: self.normal_to_density,
        }
    }

    pub(super) fn check(&self) -> Result<(), FitError> {
        let positive = [
            ("iters (--iters)", self.iters as f32),
            ("rays_per_step (--rays)", self.rays_per_step as f32),
            ("voxel (--voxel, metres)", self.voxel),
            ("samples_per_voxel", self.samples_per_voxel),
            ("alpha_init", self.alpha_init),
            ("lr_density", self.lr_density),
            ("lr_normal", self.lr_normal),
        ];
        if let Some((name, v)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Err(FitError::Settings(format!(
                "{name} must be a positive finite number, got {v}"
            )));
        }
        if !(0.0..1.0).contains(&self.coarse_fraction) {
            return Err(FitError::Settings(format!(
                "coarse_fraction must lie in [0, 1), got {}: the fit ends on the fine grid",
                self.coarse_fraction
            )));
        }
        if self.alpha_init >= 1.0 {
            return Err(FitError::Settings("alpha_init must be below 1".into()));
        }
        let weights = [
            ("w_mask", self.w_mask),
            ("w_normal", self.w_normal),
            ("w_background", self.w_background),
            ("w_consistency", self.w_consistency),
            ("w_distortion", self.w_distortion),
            ("w_tv", self.w_tv),
        ];
        if let Some((name, w)) = weights.iter().find(|(_, w)| !(w.is_finite() && *w >= 0.0)) {
            return Err(FitError::Settings(format!(
                "{name} must be a finite weight >= 0, got {w}"
            )));
        }
        let fractions = [
            ("labelled_fraction", self.labelled_fraction),
            ("normal_to_density", self.normal_to_density),
            (
                "consistency_start_fraction",
                self.consistency_start_fraction,
            ),
            ("carve_fraction", self.carve_fraction),
            ("features.start_fraction", self.features.start_fraction),
        ];
        if let Some((name, f)) = fractions.iter().find(|(_, f)| !(0.0..=1.0).contains(f)) {
            return Err(FitError::Settings(format!(
                "{name} must lie in [0, 1], got {f}"
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_set_nested_settings_and_name_unknown_keys() {
        let set = |items: &[&str]| {
            let items: Vec<String> = items.iter().map(|s| s.to_string()).collect();
            FitSettings::default().with_overrides(&items)
        };
        let s = set(&["w_consistency=0.25", "features.margin=0.5", "iters=7"]).unwrap();
        assert_eq!(
            (s.w_consistency, s.features.margin, s.iters),
            (0.25, 0.5, 7)
        );
        let unknown = set(&["w_fog=1"]).unwrap_err().to_string();
        assert!(unknown.contains("no setting `w_fog`"), "{unknown}");
        let bad = set(&["iters=many"]).unwrap_err().to_string();
        assert!(bad.contains("--set iters=many"), "{bad}");
        assert!(set(&["iters"]).is_err());
        // Values that parse but make no sense are refused when the fit starts.
        let bad = set(&["w_distortion=-1"])
            .unwrap()
            .check()
            .unwrap_err()
            .to_string();
        assert!(bad.contains("w_distortion"), "{bad}");
        let bad = set(&["labelled_fraction=2"])
            .unwrap()
            .check()
            .unwrap_err()
            .to_string();
        assert!(bad.contains("labelled_fraction"), "{bad}");
    }
}
