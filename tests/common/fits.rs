//! A tiny dataset and fit for the fit and interaction tests.

use std::path::{Path, PathBuf};

use ingrid::field::train::feature_fit::FeatureSettings;
use ingrid::field::train::fit::FitSettings;
use ingrid::world::Scene;
use ingrid::world::synth::{SynthSettings, render_dataset};

pub fn tiny_dataset(dir: &Path, scene: &str, train: u32, eval: u32) -> PathBuf {
    let scene = Scene::load(&super::scene_path(scene)).unwrap();
    let mut settings = SynthSettings::for_scene(&scene);
    settings.rig.size = 64;
    settings.rig.train_views = train;
    settings.rig.eval_views = eval;
    settings.mask_noise.level = 0.0;
    let out = dir.join("data");
    render_dataset(&scene, &settings, &out, false, &|_, _| {}).unwrap();
    out
}
pub fn tiny_settings() -> FitSettings {
    let features = FeatureSettings {
        pairs_per_level: 64,
        start_fraction: 0.3,
        ..FeatureSettings::default()
    };
    FitSettings {
        iters: 400,
        voxel: 0.01,
        rays_per_step: 2048,
        features,
        ..FitSettings::default()
    }
}
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}
