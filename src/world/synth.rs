//! Renders a scene into a dataset folder: the training and evaluation rigs, each view with RGB,
//! normals (optionally noisy), three simulated mask levels, depth and instance ids.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

use super::masks::{Groupings, MaskNoise, simulate_masks};
use super::render::{Renderer, ViewRender};
use super::scene::Scene;
use crate::base::camera::RigSettings;
use crate::data::format::IntrinsicsJson;
use crate::data::read::pose_rows;
use crate::data::{
    DataError, DatasetWriter, FrameJson, GtObject, IngridMeta, MaskPaths, RenderSource, Split,
    TransformsJson,
};
use crate::rng::Rng;

#[derive(Debug, Clone, Copy)]
pub struct SynthSettings {
    pub rig: RigSettings,
    pub mask_noise: MaskNoise,
    /// Standard deviation of the angular noise added to each normal, degrees (DSINE stand-in).
    pub normal_noise_deg: f32,
    pub seed: u64,
}

impl SynthSettings {
    pub fn for_scene(scene: &Scene) -> Self {
        let (lo, hi) = scene.workspace();
        Self {
            rig: RigSettings::around(lo, hi),
            mask_noise: MaskNoise { level: 0.5 },
            normal_noise_deg: 0.0,
            seed: 0,
        }
    }
}

impl SynthSettings {
    /// The settings a dataset was rendered with, from its `ingrid.source` (as `render_dataset`
    /// records it), for `scene`; what the source lacks (older datasets) stays at
    /// `for_scene`'s defaults, except the image size, which is `size` (the dataset's width).
    /// The after-dataset of an interaction is rendered so, with a fresh seed, so that it is
    /// as noisy as the dataset before it.
    pub fn from_source(source: &RenderSource, scene: &Scene, size: u32) -> Self {
        let mut s = Self::for_scene(scene);
        let rig = &mut s.rig;
        rig.size = source.size.unwrap_or(size);
        rig.fov_deg = source.fov_deg.unwrap_or(rig.fov_deg);
        rig.radius = source.radius_m.unwrap_or(rig.radius);
        rig.train_views = source.train_views.unwrap_or(rig.train_views);
        rig.eval_views = source.eval_views.unwrap_or(rig.eval_views);
        rig.train_elevation_deg = source
            .train_elevation_deg
            .unwrap_or(rig.train_elevation_deg);
        rig.target = source.target.map_or(rig.target, Vec3::from);
        s.mask_noise.level = source.mask_noise.unwrap_or(s.mask_noise.level);
        s.normal_noise_deg = source.normal_noise_deg.unwrap_or(s.normal_noise_deg);
        s.seed = source.seed.unwrap_or(s.seed);
        s
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct SynthReport {
    pub dir: PathBuf,
    pub train: usize,
    pub eval: usize,
    pub rays: u64,
}

/// Writes the dataset to `out` atomically; `progress(done, total)` after each view.
pub fn render_dataset(
    scene: &Scene,
    settings: &SynthSettings,
    out: &Path,
    overwrite: bool,
    progress: &dyn Fn(usize, usize),
) -> Result<SynthReport, DataError> {
    let writer = DatasetWriter::create(out, overwrite)?;
    let renderer = Renderer::new(scene);
    let groups = Groupings::of(scene);
    let rig = &settings.rig;
    let views: Vec<_> = rig
        .train_cameras()
        .into_iter()
        .map(|c| (Split::Train, c))
        .chain(rig.eval_cameras().into_iter().map(|c| (Split::Eval, c)))
        .collect();
    let mut frames = Vec::with_capacity(views.len());
    let mut counts = [0usize; 2];
    for (k, (split, camera)) in views.iter().enumerate() {
        let slot = &mut counts[(*split == Split::Eval) as usize];
        let name = format!(
            "{}_{:03}",
            if *split == Split::Train {
                "train"
            } else {
                "eval"
            },
            *slot
        );
        *slot += 1;
        let mut view = renderer.render(camera);
        add_normal_noise(
            &mut view,
            settings.normal_noise_deg,
            Rng::fork(settings.seed ^ 0x4E4F, k as u64),
        );
        let masks = simulate_masks(
            &view,
            &renderer,
            &groups,
            settings.mask_noise,
            settings.seed,
            k as u64,
        );
        let (w, h) = (view.width, view.height);
        let rel = |dir: &str| format!("{dir}/{name}.png");
        writer.write_rgb(&rel("images"), w, h, &view.rgb)?;
        writer.write_normals(&rel("normals"), w, h, &view.normal)?;
        for (level, labels) in ["coarse", "mid", "fine"].iter().zip(&masks) {
            writer.write_u16(&rel(&format!("masks/{level}")), w, h, labels)?;
        }
        let depth_mm: Vec<u16> = view
            .depth
            .iter()
            .map(|&d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16)
            .collect();
        writer.write_u16(&rel("depth"), w, h, &depth_mm)?;
        writer.write_u16(&rel("instances"), w, h, &view.object)?;
        frames.push(FrameJson {
            file_path: rel("images"),
            transform_matrix: pose_rows(&camera.world_from_camera),
            normal_path: rel("normals"),
            mask_paths: MaskPaths {
                coarse: rel("masks/coarse"),
                mid: rel("masks/mid"),
                fine: rel("masks/fine"),
            },
            depth_file_path: Some(rel("depth")),
            instance_path: Some(rel("instances")),
            split: *split,
            intrinsics: IntrinsicsJson::default(),
        });
        progress(k + 1, views.len());
    }
    let k = views[0].1.intrinsics;
    let transforms = TransformsJson {
        camera_model: Some("PINHOLE".into()),
        intrinsics: IntrinsicsJson {
            fl_x: Some(k.fl_x),
            fl_y: Some(k.fl_y),
            cx: Some(k.cx),
            cy: Some(k.cy),
            w: Some(k.w),
            h: Some(k.h),
            ..IntrinsicsJson::default()
        },
        frames,
        ingrid: IngridMeta {
            workspace_min: scene.file.workspace_min,
            workspace_max: scene.file.workspace_max,
            gt_objects: gt_objects(scene),
            source: serde_json::to_value(RenderSource {
                generator: Some(RenderSource::GENERATOR.into()),
                scene: Some(scene.file.name.clone()),
                scene_file: Some(scene.source.display().to_string()),
                mask_noise: Some(settings.mask_noise.level),
                normal_noise_deg: Some(settings.normal_noise_deg),
                seed: Some(settings.seed),
                fov_deg: Some(rig.fov_deg),
                radius_m: Some(rig.radius),
                size: Some(rig.size),
                train_views: Some(rig.train_views),
                train_elevation_deg: Some(rig.train_elevation_deg),
                eval_views: Some(rig.eval_views),
                target: Some(rig.target.to_array()),
            })
            .ok(),
        },
    };
    writer.write_transforms(&transforms)?;
    let dir = writer.finish()?;
    let rays = views.len() as u64 * (k.w * k.h) as u64;
    Ok(SynthReport {
        dir,
        train: counts[0],
        eval: counts[1],
        rays,
    })
}

pub fn gt_objects(scene: &Scene) -> Vec<GtObject> {
    scene
        .objects
        .iter()
        .map(|o| {
            let (_, rotation, position) = o.world_from_object.to_scale_rotation_translation();
            GtObject {
                id: o.spec.id,
                name: o.spec.name.clone(),
                bbox_min: o.bbox_min.to_array(),
                bbox_max: o.bbox_max.to_array(),
                position: position.to_array(),
                orientation: rotation.to_array(),
            }
        })
        .collect()
}

/// Tilts each known normal by a Gaussian angle (std `deg`) about a random perpendicular axis.
fn add_normal_noise(view: &mut ViewRender, deg: f32, mut rng: Rng) {
    if deg <= 0.0 {
        return;
    }
    for n in view.normal.iter_mut().filter(|n| **n != Vec3::ZERO) {
        let axis = n.any_orthonormal_vector();
        let axis = Quat::from_axis_angle(*n, rng.range(0.0, std::f32::consts::TAU)) * axis;
        let tilted = Quat::from_axis_angle(axis, (deg * rng.normal()).to_radians()) * *n;
        *n = tilted.normalize();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_come_back_from_the_source_a_dataset_records() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/scenes/touching_blocks.json");
        let scene = Scene::load(&path).unwrap();
        let mut s = SynthSettings::for_scene(&scene);
        s.rig.size = 96;
        s.rig.fov_deg = 40.0;
        s.rig.radius = 0.7;
        s.rig.train_views = 12;
        s.rig.eval_views = 5;
        s.mask_noise.level = 0.3;
        s.normal_noise_deg = 10.0;
        s.seed = 9;
        let rig = &s.rig;
        // the keys render_dataset writes
        let source = RenderSource::of(&serde_json::json!({
            "mask_noise": s.mask_noise.level, "normal_noise_deg": s.normal_noise_deg,
            "seed": s.seed, "fov_deg": rig.fov_deg, "radius_m": rig.radius, "size": rig.size,
            "train_views": rig.train_views, "train_elevation_deg": rig.train_elevation_deg,
            "eval_views": rig.eval_views, "target": rig.target.to_array(),
        }));
        let back = SynthSettings::from_source(&source, &scene, 256);
        assert_eq!(back.rig, s.rig);
        assert_eq!(
            (back.mask_noise.level, back.normal_noise_deg, back.seed),
            (0.3, 10.0, 9)
        );
        // an older source without the rig's size takes the dataset's width
        let old = RenderSource::of(&serde_json::json!({"mask_noise": 0.5}));
        assert_eq!(SynthSettings::from_source(&old, &scene, 128).rig.size, 128);
    }
}
