//! The contrastive feature step: finite differences on its CPU twin, the kernel against the
//! twin in both float-atomic modes, and finetuning's frozen voxels.

mod common;

use glam::Vec3;
use ingrid::field::FeatureField;
use ingrid::field::GridParams;
use ingrid::field::kernels::feature_step::{
    FeaturePair, FeatureParams, FeatureStep, feature_counters, feature_step_cpu,
    feature_step_cpu_masked,
};
use ingrid::field::kernels::occupancy::OccupancyParams;
use ingrid::field::kernels::raymarch::MarchSettings;
use ingrid::gpu::FloatAtomics;
use ingrid::gpu::harness::{Tolerance, compare, random_vec};
use ingrid::rng::Rng;

struct Case {
    density: Vec<f32>,
    features: FeatureField,
    occ: OccupancyParams,
    occupancy: Vec<u32>,
    pairs: Vec<FeaturePair>,
    settings: MarchSettings,
}

fn case(seed: u64, voxel: f32, n_pairs: usize, dim: usize, empty_cells: bool) -> Case {
    let mut rng = Rng::new(seed);
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.05, 0.04, 0.03), voxel);
    let density = random_vec(&mut rng, grid.voxel_count(), -2.0, 7.0);
    let mut features = FeatureField::random(grid, dim, seed);
    features.values.iter_mut().for_each(|v| *v *= 10.0);
    let occ = OccupancyParams::for_grid(&grid, 2);
    let occupancy = (0..occ.cell_count())
        .map(|_| {
            if empty_cells {
                (rng.below(4) > 0) as u32
            } else {
                1
            }
        })
        .collect();
    let centre = 0.5 * (grid.min() + grid.max());
    let ray = |rng: &mut Rng| {
        let dir = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
        let origin =
            centre - 0.2 * dir + 0.01 * Vec3::new(rng.normal(), rng.normal(), rng.normal());
        (origin.to_array(), dir.to_array())
    };
    let pairs = (0..n_pairs)
        .map(|k| {
            let (a, b) = (ray(&mut rng), ray(&mut rng));
            FeaturePair {
                origin_a: a.0,
                level: (k % 3) as u32,
                dir_a: a.1,
                positive: (k % 2) as u32,
                origin_b: b.0,
                _pad0: 0,
                dir_b: b.1,
                _pad1: 0,
            }
        })
        .collect();
    Case {
        density,
        features,
        occ,
        occupancy,
        pairs,
        settings: MarchSettings::for_voxel(voxel),
    }
}

#[test]
fn gradient_matches_finite_differences() {
    let mut c = case(21, 0.01, 12, 4, false);
    let settings = MarchSettings {
        t_stop: 0.0,
        ..c.settings
    };
    let p = FeatureParams::new(&c.features, c.occ, &settings, 3.0, 12.0, c.pairs.len());
    let out = feature_step_cpu(&c.density, &c.features, &p, &c.occupancy, &c.pairs);
    let (losses, grads) = (out.losses, out.grads);
    let negatives_active = losses.iter().step_by(2).filter(|l| **l > 0.0).count();
    assert!(
        negatives_active >= 3,
        "some negative pairs are inside the margin"
    );
    let total = |f: &FeatureField| -> f64 {
        feature_step_cpu(&c.density, f, &p, &c.occupancy, &c.pairs)
            .losses
            .iter()
            .map(|&l| l as f64)
            .sum()
    };
    let eps = 1e-2;
    let mut checked = 0;
    let candidates: Vec<usize> = (0..grads.len())
        .filter(|&i| grads[i].abs() > 1e-2)
        .collect();
    assert!(
        candidates.len() > 30,
        "{} parameters with gradient",
        candidates.len()
    );
    // and entries whose gradient is small or zero: a splat that lands on the wrong voxel or
    // channel shows there
    let small: Vec<usize> = (0..grads.len())
        .filter(|&i| grads[i].abs() <= 1e-2 && grads[i] != 0.0)
        .collect();
    let zero: Vec<usize> = (0..grads.len()).filter(|&i| grads[i] == 0.0).collect();
    assert!(small.len() > 10, "{} small gradients", small.len());
    let sampled = candidates
        .iter()
        .step_by(candidates.len() / 40 + 1)
        .chain(small.iter().step_by(small.len() / 15 + 1))
        .chain(zero.iter().step_by(zero.len() / 10 + 1));
    for &i in sampled {
        let keep = c.features.values[i];
        c.features.values[i] = keep + eps;
        let up = total(&c.features);
        c.features.values[i] = keep - eps;
        let down = total(&c.features);
        c.features.values[i] = keep;
        let fd = ((up - down) / (2.0 * eps as f64)) as f32;
        assert!(
            (fd - grads[i]).abs() <= 1e-4 + 3e-3 * grads[i].abs(),
            "v_feature[{i}]: analytic {} vs finite difference {fd}",
            grads[i]
        );
        checked += 1;
    }
    assert!(checked >= 40);
}

#[test]
fn kernel_matches_cpu_twin_in_both_atomic_modes_in_one_and_split_bindings() {
    let ctx = common::gpu();
    let c = case(5, 0.005, 600, 8, true);
    let p = FeatureParams::new(&c.features, c.occ, &c.settings, 1.0, 1.0, c.pairs.len());
    let cpu = feature_step_cpu(&c.density, &c.features, &p, &c.occupancy, &c.pairs);
    let (cpu_losses, cpu_grads) = (&cpu.losses, &cpu.grads);
    let scale = cpu_grads.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    // Bindings of a third of the grid: the features and their gradient span three buffers.
    let third = Some(c.features.values.len() as u64 * 4 / 3 + 64);
    let split = FeatureStep::layout(&ctx, &c.features, third).unwrap();
    assert_eq!(split.used, 3, "{split:?}");
    for (mode, max_binding) in [
        (FloatAtomics::CompareExchange, None),
        (FloatAtomics::Native, None),
        (FloatAtomics::CompareExchange, third),
        (FloatAtomics::Native, third),
    ] {
        if mode == FloatAtomics::Native && !ctx.has_feature(wgpu::Features::SHADER_FLOAT32_ATOMIC) {
            continue;
        }
        let layout = FeatureStep::layout(&ctx, &c.features, max_binding).unwrap();
        let step = FeatureStep::new(&ctx, mode, c.features.dim, layout).unwrap();
        let (d, f, o, pairs) = (&c.density, &c.features, &c.occupancy, &c.pairs);
        let gpu = step.run(&ctx, d, f, &p, o, pairs).unwrap();
        let (losses, grads) = (&gpu.losses, &gpu.grads);
        let mode = format!("{mode:?} {max_binding:?}");
        let what = format!("touched voxels {mode:?}");
        ingrid::gpu::harness::compare_exact(&what, &gpu.touched, &cpu.touched).unwrap();
        assert_eq!(gpu.touched_list, cpu.touched_list, "touched list {mode}");
        compare(
            &format!("pair losses {mode:?}"),
            losses,
            cpu_losses,
            Tolerance {
                abs: 1e-7,
                rel: 1e-3,
            },
        )
        .unwrap();
        compare(
            &format!("feature gradient {mode:?}"),
            grads,
            cpu_grads,
            Tolerance {
                abs: 1e-4 * scale,
                rel: 1e-3,
            },
        )
        .unwrap();
    }
    assert!(cpu_grads.iter().filter(|g| **g != 0.0).count() > 1000);
}

#[test]
fn frozen_voxels_get_no_gradient_and_the_others_theirs_unchanged() {
    // finetuning keeps most voxels: the splat skips their atomics, which must leave every
    // trainable voxel's gradient as it was without the freeze
    let ctx = common::gpu();
    let c = case(9, 0.005, 400, 8, true);
    let p = FeatureParams::new(&c.features, c.occ, &c.settings, 1.0, 1.0, c.pairs.len());
    let mut rng = Rng::new(11);
    let trainable: Vec<u32> = (0..c.features.grid.voxel_count())
        .map(|_| (rng.below(4) == 0) as u32)
        .collect();
    let (d, f, o, pairs) = (&c.density, &c.features, &c.occupancy, &c.pairs);
    let all = feature_step_cpu(d, f, &p, o, pairs);
    let cpu = feature_step_cpu_masked(d, f, &p, o, pairs, &trainable);
    let block = 3 * c.features.dim;
    let mut kept = 0;
    for (v, &t) in trainable.iter().enumerate() {
        let is_frozen = t == 0;
        let (g, g_all) = (
            &cpu.grads[v * block..][..block],
            &all.grads[v * block..][..block],
        );
        if is_frozen {
            assert!(
                g.iter().all(|x| *x == 0.0),
                "frozen voxel {v} got a gradient"
            );
            assert_eq!(cpu.touched[v], ingrid::gpu::constants::TOUCHED_FROZEN);
        } else {
            assert_eq!(g, g_all, "trainable voxel {v}: the same sums");
            assert_eq!(cpu.touched[v], all.touched[v]);
            kept += (all.touched[v] == 1) as usize;
        }
    }
    assert!(
        kept > 50 && cpu.touched_list.len() == kept,
        "{kept} trainable voxels touched"
    );
    assert_eq!(
        cpu.losses, all.losses,
        "the loss does not depend on the freeze"
    );
    let scale = all.grads.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    let layout = FeatureStep::layout(&ctx, &c.features, None).unwrap();
    let step =
        FeatureStep::new(&ctx, FloatAtomics::CompareExchange, c.features.dim, layout).unwrap();
    let gpu = step
        .run_masked(&ctx, d, f, &p, o, pairs, &trainable)
        .unwrap();
    ingrid::gpu::harness::compare_exact("touched, frozen", &gpu.touched, &cpu.touched).unwrap();
    assert_eq!(gpu.touched_list, cpu.touched_list);
    let tolerance = Tolerance {
        abs: 1e-4 * scale,
        rel: 1e-3,
    };
    compare(
        "feature gradient, frozen",
        &gpu.grads,
        &cpu.grads,
        tolerance,
    )
    .unwrap();
}

#[test]
fn the_density_reads_the_same_from_the_training_kernels_field() {
    let ctx = common::gpu();
    let c = case(6, 0.005, 200, 8, true);
    let p = FeatureParams::new(&c.features, c.occ, &c.settings, 1.0, 1.0, c.pairs.len());
    let alone = feature_step_cpu(&c.density, &c.features, &p, &c.occupancy, &c.pairs);
    // the normal channels between the densities would saturate any sample that read one
    let field: Vec<f32> = c
        .density
        .iter()
        .flat_map(|&d| [d, 50.0, 50.0, 50.0])
        .collect();
    let p = p.on_training_field();
    let cpu = feature_step_cpu(&field, &c.features, &p, &c.occupancy, &c.pairs);
    assert_eq!((&cpu.losses, &cpu.grads), (&alone.losses, &alone.grads));
    let layout = FeatureStep::layout(&ctx, &c.features, None).unwrap();
    let step = FeatureStep::new(&ctx, FloatAtomics::CompareExchange, c.features.dim, layout);
    let gpu = step
        .unwrap()
        .run(&ctx, &field, &c.features, &p, &c.occupancy, &c.pairs);
    let gpu = gpu.unwrap();
    let tol = Tolerance {
        abs: 1e-7,
        rel: 1e-3,
    };
    compare("pair losses", &gpu.losses, &cpu.losses, tol).unwrap();
    assert!(cpu.grads.iter().any(|g| *g != 0.0));
}

#[test]
fn a_channel_count_not_a_multiple_of_four_reads_the_features_one_by_one() {
    // dim 8 reads vec4s from one binding (VEC4_CHANNELS); dim 6 takes the scalar path
    let ctx = common::gpu();
    let c = case(8, 0.005, 200, 6, true);
    let p = FeatureParams::new(&c.features, c.occ, &c.settings, 1.0, 1.0, c.pairs.len());
    let (d, f, o, pairs) = (&c.density, &c.features, &c.occupancy, &c.pairs);
    let cpu = feature_step_cpu(d, f, &p, o, pairs);
    let scale = cpu.grads.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    let layout = FeatureStep::layout(&ctx, f, None).unwrap();
    assert_eq!(layout.used, 1);
    let step = FeatureStep::new(&ctx, FloatAtomics::CompareExchange, f.dim, layout).unwrap();
    let gpu = step.run(&ctx, d, f, &p, o, pairs).unwrap();
    let losses = Tolerance {
        abs: 1e-7,
        rel: 1e-3,
    };
    compare("pair losses, dim 6", &gpu.losses, &cpu.losses, losses).unwrap();
    let grads = Tolerance {
        abs: 1e-4 * scale,
        rel: 1e-3,
    };
    compare("feature gradient, dim 6", &gpu.grads, &cpu.grads, grads).unwrap();
    assert_eq!(gpu.touched_list, cpu.touched_list);
    assert!(cpu.grads.iter().filter(|g| **g != 0.0).count() > 500);
}

#[test]
fn the_counters_add_up() {
    let c = case(4, 0.005, 64, 8, true);
    let p = FeatureParams::new(&c.features, c.occ, &c.settings, 1.0, 1.0, c.pairs.len());
    let (d, f, o, pairs) = (&c.density, &c.features, &c.occupancy, &c.pairs);
    let n = feature_counters(d, f, &p, o, pairs);
    let losses = feature_step_cpu(d, f, &p, o, pairs).losses;
    assert_eq!(n.pairs, 64);
    assert!(
        n.splat_pairs > 0 && n.splat_pairs <= losses.iter().filter(|l| **l > 0.0).count() as u64
    );
    // a weighted sample's 8 corners join the runs of the sample before it or start new ones:
    // at most 8 runs per weighted sample, and at least the first sample's 8
    assert!(n.weighted > 100 && n.weighted <= n.composite && n.composite <= n.band_walk);
    assert!(n.composite_applied <= 8 * n.weighted && n.composite_applied >= 8);
    assert!(
        n.composite_applied < 4 * n.weighted,
        "runs span consecutive samples"
    );
    assert!(n.splat <= n.composite && n.splat_applied <= n.composite_applied);
    let trips = n.band_walk + n.composite + n.splat;
    assert!(n.simd_trips >= trips && n.simd_applied >= n.composite_applied + n.splat_applied);
    assert!(n.summary().contains("64 pairs"), "{}", n.summary());
}
