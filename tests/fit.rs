//! Fits on lavapipe: bad input refused, figures that cannot be computed, split feature
//! bindings, frozen voxels, carving (the whole interaction after a fit: `interaction.rs`).

mod common;

use common::fits::{tiny_dataset, tiny_settings};
use ingrid::data::Dataset;
use ingrid::field::FeatureField;
use ingrid::field::GeometryField;
use ingrid::field::train::fit::{self, FitError, FitSettings};
use ingrid::field::train::training_rays::TrainingRays;

#[test]
fn bad_fits_are_refused_with_reasons() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    // No training frames: every frame marked eval.
    let dir = tiny_dataset(tmp.path(), "single_mug", 2, 1);
    let path = dir.join("transforms.json");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"train\"", "\"eval\"");
    std::fs::write(&path, text).unwrap();
    let err = TrainingRays::from_dataset(&Dataset::open(&dir).unwrap())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("transforms.json") && err.contains("train"),
        "{err}"
    );

    // No labelled pixel at any level.
    let dir = tiny_dataset(&tmp.path().join("b"), "single_mug", 2, 1);
    for level in ["coarse", "mid", "fine"] {
        for f in std::fs::read_dir(dir.join("masks").join(level)).unwrap() {
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(64, 64)
                .save(f.unwrap().path())
                .unwrap();
        }
    }
    let err = TrainingRays::from_dataset(&Dataset::open(&dir).unwrap())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("no training pixel is labelled"), "{err}");

    // A grid that cannot fit one storage binding says what it needs and what fits.
    let err = fit::Fitter::new(
        &ctx,
        (glam::Vec3::ZERO, glam::Vec3::splat(1.0)),
        FitSettings {
            voxel: 0.0005,
            ..tiny_settings()
        },
        None,
    )
    .err()
    .unwrap();
    assert!(
        matches!(err, FitError::TooLarge { .. }) && err.to_string().contains("use --voxel"),
        "{err}"
    );
    let err = fit::Fitter::new(
        &ctx,
        (glam::Vec3::ZERO, glam::Vec3::splat(1.0)),
        FitSettings {
            voxel: -1.0,
            ..tiny_settings()
        },
        None,
    )
    .err()
    .unwrap();
    assert!(matches!(err, FitError::Settings(_)), "{err}");

    // Absurd voxel sizes are refused before the grid is allocated (they aborted in an
    // allocation of petabytes, or wrapped to a tiny grid), with a size that fits.
    let dir = tiny_dataset(&tmp.path().join("c"), "single_mug", 2, 1);
    let data = Dataset::open(&dir).unwrap();
    let rays = TrainingRays::from_dataset(&data).unwrap();
    for voxel in [1e-4, 1e-9, 1e-30] {
        let settings = FitSettings {
            voxel,
            ..tiny_settings()
        };
        let err = fit::Fitter::for_dataset(&ctx, &data, &rays, settings)
            .err()
            .unwrap();
        let FitError::TooLarge { suggest, .. } = err else {
            panic!("voxel {voxel}: {err}");
        };
        assert!(
            suggest.is_finite() && suggest > 1e-3,
            "voxel {voxel}: {suggest}"
        );
    }

    // A learning rate that diverges stops training, naming the step and the term, and the
    // stage saves nothing (it saved a field full of NaN and exited 0)
    let run = tmp.path().join("diverged");
    let settings = FitSettings {
        iters: 20,
        lr_density: 1e30,
        ..tiny_settings()
    };
    let err = ingrid::pipeline::run_fit_stage(
        &ctx,
        &data,
        &rays,
        &run,
        settings,
        false,
        0,
        &mut |_, _, _| {},
    )
    .err()
    .unwrap();
    let text = err.to_string();
    assert!(text.contains("diverged") && text.contains("step"), "{text}");
    assert!(
        !run.join("field.safetensors").exists() && !run.join("fit.json").exists(),
        "nothing saved"
    );
}

/// A figure with nothing to measure is None (null in fit.json, "n/a" in text), never a 0 that
/// reads as a perfect depth.
#[test]
fn figures_without_eval_frames_are_none() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    let data = Dataset::open(&tiny_dataset(tmp.path(), "single_mug", 2, 0)).unwrap();
    let grid =
        ingrid::field::grid::GridParams::covering(data.workspace_min, data.workspace_max, 0.01);
    let field = GeometryField::new(grid, 0.0);
    let march = tiny_settings().march();
    let eval = ingrid::eval::fit_figures(&ctx, &data, &field, &march).unwrap();
    assert!(
        eval.frames == 0
            && eval.mask_iou.is_none()
            && eval.depth_l1_m.is_none()
            && eval.depth_median_l1_m.is_none(),
        "{eval:?}"
    );
    let features = FeatureField::random(grid, 8, 1);
    let figures = ingrid::eval::evaluate_features(&ctx, &data, &field, &features, &march).unwrap();
    assert!(
        figures.iter().all(|f| f.nn_accuracy.is_none()),
        "{figures:?}"
    );
}

#[test]
fn feature_grids_split_across_bindings_train_as_in_one() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    let data = Dataset::open(&tiny_dataset(tmp.path(), "stacked_cups", 6, 1)).unwrap();
    let rays = TrainingRays::from_dataset(&data).unwrap();
    let mut settings = tiny_settings();
    settings.features.start_fraction = 0.0;
    let grid =
        ingrid::field::GridParams::covering(data.workspace_min, data.workspace_max, settings.voxel);
    let feature_bytes = grid.voxel_count() as u64 * 3 * 8 * 4;
    let run = |max_binding_bytes| {
        let settings = FitSettings {
            max_binding_bytes,
            ..settings
        };
        let mut fitter = fit::Fitter::for_dataset(&ctx, &data, &rays, settings).unwrap();
        for _ in 0..3 {
            fitter.step(&rays, None);
        }
        let used = fitter.feature_layout().unwrap().used;
        (used, fitter.features().unwrap().unwrap().values)
    };
    let (one, whole) = run(None);
    let (three, split) = run(Some(feature_bytes / 3 + 1024));
    assert_eq!((one, three), (1, 3));
    let initial = ingrid::field::FeatureField::random(grid, 8, settings.seed ^ 0xFEA7);
    let moved = split
        .iter()
        .zip(&initial.values)
        .filter(|(a, b)| a != b)
        .count();
    assert!(moved > 1000, "{moved} features trained");
    // Float atomics sum in a different order each run, so where a gradient cancels to ~0 its
    // sign, and with it Adam's first steps (+-lr), may differ: 0.1-0.3% of the values. Everywhere
    // else the split run is the same computation (a wrong chunk offset in the split Adam leaves
    // about 3% apart).
    let close = split
        .iter()
        .zip(&whole)
        .filter(|(a, b)| (*a - *b).abs() < 1e-4)
        .count();
    assert!(
        close as f64 > 0.99 * whole.len() as f64,
        "{close} of {} agree",
        whole.len()
    );
}

/// Selective finetuning's contract: voxels that are not trainable keep every channel bit for
/// bit while the others train (the freeze lives in the sparse Adam, over listed cells).
#[test]
fn frozen_voxels_stay_bit_exact_while_the_rest_trains() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    let data = Dataset::open(&tiny_dataset(tmp.path(), "single_mug", 8, 1)).unwrap();
    let rays = TrainingRays::from_dataset(&data).unwrap();
    let mut settings = tiny_settings();
    settings.features.dim = 0;
    let mut fitter = fit::Fitter::for_dataset(&ctx, &data, &rays, settings).unwrap();
    for _ in 0..20 {
        fitter.step(&rays, None);
    }
    let before = fitter.field().unwrap();
    let v = before.grid.voxel_count();
    let mut rng = ingrid::rng::Rng::new(6);
    let trainable: Vec<u32> = (0..v).map(|_| rng.chance(0.5) as u32).collect();
    fitter.set_trainable(&trainable).unwrap();
    for _ in 0..20 {
        fitter.step(&rays, None);
    }
    let after = fitter.field().unwrap();
    let channels = |f: &GeometryField, x: usize| -> [u32; 4] {
        std::array::from_fn(|c| f.values[GeometryField::element(v, x, c)].to_bits())
    };
    let (mut kept, mut moved) = (0, 0);
    for (x, &t) in trainable.iter().enumerate() {
        if t == 0 {
            assert_eq!(
                channels(&before, x),
                channels(&after, x),
                "frozen voxel {x}"
            );
            kept += 1;
        } else if channels(&before, x) != channels(&after, x) {
            moved += 1;
        }
    }
    assert!(
        kept > v / 3 && moved > 500,
        "{kept} kept, {moved} trainable voxels moved"
    );
}

/// The same contract for the feature fields, which finetuning starts from the pasted features:
/// frozen voxels keep `set_features`' values bit for bit (the step never lists them for the
/// sparse Adam), trainable ones move.
#[test]
fn frozen_feature_voxels_keep_their_initial_values_while_the_rest_trains() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    let data = Dataset::open(&tiny_dataset(tmp.path(), "single_mug", 8, 1)).unwrap();
    let rays = TrainingRays::from_dataset(&data).unwrap();
    let mut settings = tiny_settings();
    settings.features.start_fraction = 0.0;
    let mut fitter = fit::Fitter::for_dataset(&ctx, &data, &rays, settings).unwrap();
    for _ in 0..30 {
        fitter.step(&rays, None);
    }
    let grid = fitter.grid();
    let init = FeatureField::random(grid, settings.features.dim, 99);
    let mut rng = ingrid::rng::Rng::new(7);
    let trainable: Vec<u32> = (0..grid.voxel_count())
        .map(|_| rng.chance(0.5) as u32)
        .collect();
    fitter.set_features(&init).unwrap();
    fitter.set_trainable(&trainable).unwrap();
    for _ in 0..20 {
        fitter.step(&rays, None);
    }
    let after = fitter.features().unwrap().unwrap();
    let block = 3 * init.dim;
    let bits = |f: &FeatureField, v: usize| -> Vec<u32> {
        f.values[v * block..][..block]
            .iter()
            .map(|x| x.to_bits())
            .collect()
    };
    let (mut kept, mut moved) = (0, 0);
    for (v, &t) in trainable.iter().enumerate() {
        if t == 0 {
            assert_eq!(bits(&init, v), bits(&after, v), "frozen voxel {v}");
            kept += 1;
        } else if bits(&init, v) != bits(&after, v) {
            moved += 1;
        }
    }
    assert!(
        kept > grid.voxel_count() / 3 && moved > 100,
        "{kept} kept, {moved} trainable voxels moved"
    );
    let wrong = FeatureField::random(grid, settings.features.dim + 1, 1);
    assert!(
        fitter.set_features(&wrong).is_err(),
        "a feature grid of another shape"
    );
}

#[test]
fn carving_empties_air_and_keeps_objects() {
    let tmp = tempfile::tempdir().unwrap();
    let data = Dataset::open(&tiny_dataset(tmp.path(), "stacked_cups", 12, 1)).unwrap();
    let rays = TrainingRays::from_dataset(&data).unwrap();
    let grid = ingrid::field::GridParams::covering(data.workspace_min, data.workspace_max, 0.01);
    let empty = rays.carve(&grid, 0.2);
    let (mut inside, mut inside_kept, mut air, mut air_carved) = (0, 0, 0, 0);
    for (v, &carved) in empty.iter().enumerate() {
        let [nx, ny, _] = grid.dims;
        let (x, y, z) = (v as u32 % nx, (v as u32 / nx) % ny, v as u32 / (nx * ny));
        let p = grid.min() + glam::Vec3::new(x as f32, y as f32, z as f32) * grid.voxel_size;
        let near = |o: &ingrid::data::GtObject, margin: f32| {
            p.cmpge(glam::Vec3::from(o.bbox_min) - margin).all()
                && p.cmple(glam::Vec3::from(o.bbox_max) + margin).all()
        };
        // The core of each object's box (its middle half) projects inside every silhouette.
        let core = data.gt_objects.iter().any(|o| {
            let (lo, hi) = (glam::Vec3::from(o.bbox_min), glam::Vec3::from(o.bbox_max));
            let (c, h) = (0.5 * (lo + hi), 0.25 * (hi - lo));
            p.cmpge(c - h).all() && p.cmple(c + h).all()
        });
        if core {
            inside += 1;
            inside_kept += !carved as u32;
        } else if !data.gt_objects.iter().any(|o| near(o, 0.03)) {
            air += 1;
            air_carved += carved as u32;
        }
    }
    assert!(
        inside > 10 && inside_kept == inside,
        "{inside_kept} of {inside} object-core voxels kept"
    );
    assert!(
        air_carved as f32 > 0.7 * air as f32,
        "{air_carved} of {air} air voxels carved"
    );
    // the hull: what carving keeps of what the views see
    let hull = rays.hull(&grid, 0.2);
    assert!(hull.iter().zip(&empty).all(|(&h, &e)| !(h && e)));
    let kept_seen = hull.iter().filter(|&&h| h).count();
    let kept = empty.iter().filter(|&&e| !e).count();
    assert!(kept_seen > 10 && kept_seen <= kept);
    // far above the rig no camera sees: carving keeps it, the hull does not hold it
    let high = ingrid::field::GridParams::covering(
        glam::Vec3::new(-0.1, -0.1, 5.0),
        glam::Vec3::new(0.1, 0.1, 5.2),
        0.05,
    );
    assert!(rays.carve(&high, 0.2).iter().all(|&e| !e));
    assert!(rays.hull(&high, 0.2).iter().all(|&h| !h));
}

/// Coarse to fine: the coarse field resampled onto the fine grid renders as the coarse field
/// did (the hand-over keeps what the coarse stage learnt), and a fit with a coarse stage ends
/// on its own grid, with one history whose steps run on across the hand-over; a fraction that
/// would leave no fine step is refused before anything runs.
#[test]
fn a_coarse_stage_hands_its_field_to_the_fine_grid() {
    let ctx = common::gpu();
    let tmp = tempfile::tempdir().unwrap();
    let data = Dataset::open(&tiny_dataset(tmp.path(), "single_mug", 8, 1)).unwrap();
    let rays = TrainingRays::from_dataset(&data).unwrap();
    let settings = FitSettings {
        iters: 160,
        coarse_fraction: 0.5,
        ..tiny_settings()
    };
    let coarse_settings = settings.coarse_stage();
    assert_eq!(coarse_settings.voxel, 2.0 * settings.voxel);
    assert_eq!(coarse_settings.features.dim, 0);
    // a coarse field that is solid over the mug's box and empty elsewhere
    let coarse_grid = ingrid::field::GridParams::covering(
        data.workspace_min,
        data.workspace_max,
        coarse_settings.voxel,
    );
    let mut coarse = GeometryField::new(coarse_grid, -8.0);
    let mug = &data.gt_objects[0];
    for v in 0..coarse_grid.voxel_count() {
        let p = coarse_grid.centre(v);
        let inside = p.cmpge(glam::Vec3::from(mug.bbox_min)).all()
            && p.cmple(glam::Vec3::from(mug.bbox_max)).all();
        if inside {
            coarse.values[v] = 3.0;
        }
    }
    let fine_grid =
        ingrid::field::GridParams::covering(data.workspace_min, data.workspace_max, settings.voxel);
    let fine = coarse.resampled(fine_grid, settings.march().shift);
    let figures = |field: &GeometryField, march| {
        let e = ingrid::eval::fit_figures(&ctx, &data, field, &march).unwrap();
        (e.mask_iou.unwrap(), e.depth_l1_m.unwrap())
    };
    let (iou_coarse, depth_coarse) = figures(&coarse, coarse_settings.march());
    let (iou_fine, depth_fine) = figures(&fine, settings.march());
    // the box is in view (it is larger than the mug, whose silhouette the IoU is taken with)
    assert!(iou_coarse > 0.2, "the box is seen: IoU {iou_coarse}");
    // the same silhouette to a pixel or two, the same depth to a millimetre (interpolating
    // the density per metre instead of the raw density fattened the box: IoU 0.29 -> 0.41)
    assert!(
        (iou_fine - iou_coarse).abs() < 0.01 && (depth_fine - depth_coarse).abs() < 0.001,
        "resampled: IoU {iou_coarse} -> {iou_fine}, depth {depth_coarse} -> {depth_fine} m"
    );

    let (field, features, report) =
        fit::fit(&ctx, &data, &rays, settings, 10, &mut |_, _, _| {}).unwrap();
    assert_eq!(field.grid, fine_grid, "the fit ends on the fine grid");
    assert_eq!(features.unwrap().grid, fine_grid);
    let steps: Vec<u32> = report.history.iter().map(|l| l.step).collect();
    assert_eq!(steps, (1..=16).map(|k| 10 * k).collect::<Vec<_>>());
    assert_eq!(report.grid_dims, fine_grid.dims);

    let all_coarse = FitSettings {
        coarse_fraction: 1.0,
        ..settings
    };
    let err = fit::fit(&ctx, &data, &rays, all_coarse, 10, &mut |_, _, _| {})
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("coarse_fraction"), "{err}");
}
