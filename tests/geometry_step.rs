//! The geometry training step: finite-difference check of its hand-written gradient (CPU twin),
//! and the WGSL kernel against the twin on random inputs in both float-atomic modes.

mod common;

use common::train_rays::{random_rays, small_grid, two_thirds_occupied};
use glam::Vec3;
use ingrid::field::kernels::occupancy::OccupancyParams;

use ingrid::field::GeometryField;
use ingrid::field::GridParams;
use ingrid::field::kernels::active_cells::{all_trainable, trainable_cells};
use ingrid::field::kernels::geometry_step::{
    GeometryParams, GeometryStep, GeometryWeights, geometry_step_cpu, total_loss,
};
use ingrid::field::kernels::live_rays::live_rays_cpu;
use ingrid::field::kernels::raymarch::MarchSettings;
use ingrid::gpu::FloatAtomics;
use ingrid::gpu::harness::{Tolerance, compare, random_vec};
use ingrid::rng::Rng;

fn random_field(rng: &mut Rng, grid: GridParams) -> GeometryField {
    let v = grid.voxel_count();
    let mut field = GeometryField::new(grid, 0.0);
    field.values[..v].copy_from_slice(&random_vec(rng, v, -2.0, 7.0));
    field.values[v..].copy_from_slice(&random_vec(rng, 3 * v, -2.0, 2.0));
    field
}

/// Checks the analytic gradient of one weighting of the losses against central differences.
fn finite_difference_check(weights: GeometryWeights, seed: u64) {
    let mut rng = Rng::new(seed);
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.05, 0.04, 0.03), 0.01);
    let mut field = random_field(&mut rng, grid);
    let rays = random_rays(&mut rng, grid, 12);
    // No early termination: the loss is then smooth in every parameter.
    let settings = MarchSettings {
        t_stop: 0.0,
        ..MarchSettings::for_voxel(grid.voxel_size)
    };
    let occ = OccupancyParams::for_grid(&grid, 2);
    let occupancy = occ.all_occupied();
    let p = GeometryParams::new(grid, occ, &settings, &weights, &rays);
    let (_, grads) = geometry_step_cpu(&field, &p, &occupancy, &rays);

    let nv = grid.voxel_count();
    let mut checked = [0usize; 2];
    let eps = 1e-2;
    let mut order: Vec<usize> = (0..field.values.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i as u32 + 1) as usize);
    }
    // entries with a clear gradient, and some whose gradient is small: a contribution added to
    // the wrong voxel or channel shows there
    let clear = order.iter().filter(|&&i| grads[i].abs() > 1e-2).take(80);
    let small = order
        .iter()
        .filter(|&&i| grads[i] != 0.0 && grads[i].abs() <= 1e-2)
        .take(20);
    assert!(
        small.clone().count() >= 10,
        "{weights:?}: few small gradients"
    );
    for &i in clear.chain(small) {
        let keep = field.values[i];
        field.values[i] = keep + eps;
        let up = total_loss(&geometry_step_cpu(&field, &p, &occupancy, &rays).0);
        field.values[i] = keep - eps;
        let down = total_loss(&geometry_step_cpu(&field, &p, &occupancy, &rays).0);
        field.values[i] = keep;
        let fd = ((up - down) / (2.0 * eps as f64)) as f32;
        let what = if i < nv { "density" } else { "normal" };
        assert!(
            (fd - grads[i]).abs() <= 1e-4 + 3e-3 * grads[i].abs(),
            "{weights:?}: v_{what}[{i}]: analytic {} vs finite difference {fd}",
            grads[i]
        );
        checked[(i >= nv) as usize] += 1;
    }
    assert!(
        checked[0] >= 10,
        "{weights:?}: checked {checked:?} density/normal entries"
    );
    if weights.normal > 0.0 {
        assert!(
            checked[1] >= 10,
            "{weights:?}: checked {checked:?} density/normal entries"
        );
    }
}

#[test]
fn gradient_of_each_loss_matches_finite_differences() {
    // Weights of order one per ray, so that gradients stand well above the f32 noise of the
    // finite differences (~3e-5 here); each term alone, then all together. Densities are high
    // enough that transmittance falls along every ray, so each compositing term matters.
    let only = |mask, normal, background, consistency, distortion| GeometryWeights {
        mask,
        normal,
        background,
        consistency,
        distortion,
        normal_to_density: 1.0,
    };
    finite_difference_check(only(12.0, 0.0, 0.0, 0.0, 0.0), 11);
    finite_difference_check(only(0.0, 3.0, 0.0, 0.0, 0.0), 12);
    finite_difference_check(only(0.0, 0.0, 6.0, 0.0, 0.0), 13);
    finite_difference_check(only(0.0, 0.0, 0.0, 3.0, 0.0), 15);
    finite_difference_check(only(0.0, 0.0, 0.0, 0.0, 3.0), 16);
    finite_difference_check(only(12.0, 3.0, 1.5, 3.0, 3.0), 14);
}

#[test]
fn normal_loss_can_be_kept_from_the_density() {
    let mut rng = Rng::new(21);
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.05, 0.04, 0.03), 0.01);
    let field = random_field(&mut rng, grid);
    let rays = random_rays(&mut rng, grid, 12);
    let settings = MarchSettings::for_voxel(grid.voxel_size);
    let occ = OccupancyParams::for_grid(&grid, 2);
    let run = |normal_to_density| {
        let w = GeometryWeights {
            mask: 0.0,
            normal: 3.0,
            background: 0.0,
            normal_to_density,
            ..GeometryWeights::default()
        };
        let p = GeometryParams::new(grid, occ, &settings, &w, &rays);
        geometry_step_cpu(&field, &p, &occ.all_occupied(), &rays).1
    };
    let (full, normals_only) = (run(1.0), run(0.0));
    let v = grid.voxel_count();
    assert!(
        full[..v].iter().any(|g| *g != 0.0),
        "the normal loss moves density"
    );
    assert!(
        normals_only[..v].iter().all(|g| *g == 0.0),
        "unless told not to"
    );
    assert_eq!(
        full[v..],
        normals_only[v..],
        "the normal grid's gradient is the same"
    );
}

#[test]
fn kernel_matches_cpu_twin_in_both_atomic_modes() {
    let ctx = common::gpu();
    let mut rng = Rng::new(3);
    let grid = small_grid();
    let field = random_field(&mut rng, grid);
    let mut rays = random_rays(&mut rng, grid, 2000);
    // Rays that miss the grid, among the others: dead rays, which the step orders last.
    for k in 0..300 {
        let mut r = rays[k * 5];
        r.dir = [-r.dir[0], -r.dir[1], -r.dir[2]];
        rays.insert(k * 7, r);
    }
    let settings = MarchSettings::for_voxel(grid.voxel_size);
    // A third of the occupancy cells empty: skipped samples must be skipped alike.
    let (occ, occupancy) = two_thirds_occupied(&mut rng, &grid);
    let weights = GeometryWeights {
        consistency: 0.05,
        distortion: 0.02,
        normal_to_density: 0.5, // any scale, so that both sides must apply it
        ..GeometryWeights::default()
    };
    let p = GeometryParams::new(grid, occ, &settings, &weights, &rays);
    let (cpu_losses, cpu_grads) = geometry_step_cpu(&field, &p, &occupancy, &rays);
    let all = occ.all_occupied();
    let (dense_losses, _) = geometry_step_cpu(&field, &p, &all, &rays);
    assert_ne!(
        total_loss(&cpu_losses),
        total_loss(&dense_losses),
        "skipping changes what rays see"
    );
    let scale = cpu_grads.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    let flat = |l: &[ingrid::field::kernels::geometry_step::RayLoss]| -> Vec<f32> {
        l.iter()
            .flat_map(|r| {
                [
                    r.mask,
                    r.normal,
                    r.background,
                    r.consistency,
                    r.distortion,
                    r.opacity,
                ]
            })
            .collect()
    };
    let every_cell = all_trainable(&occ);
    let twin = live_rays_cpu(&p, &occupancy, &every_cell, &rays);
    let dead = rays.len() - twin.live;
    assert!(
        dead >= 300 && twin.order.len() == rays.len(),
        "{dead} dead rays"
    );
    for mode in [FloatAtomics::CompareExchange, FloatAtomics::Native] {
        if mode == FloatAtomics::Native && !ctx.has_feature(wgpu::Features::SHADER_FLOAT32_ATOMIC) {
            continue;
        }
        let (losses, grads, live) = GeometryStep::new(&ctx, mode, rays.len())
            .unwrap()
            .run(&ctx, &field, &p, [&occupancy, &every_cell], &rays)
            .unwrap();
        assert_eq!(live as usize, twin.live, "live rays {mode:?}");
        compare(
            &format!("ray losses {mode:?}"),
            &flat(&losses),
            &flat(&cpu_losses),
            Tolerance {
                abs: 1e-6,
                rel: 1e-3,
            },
        )
        .unwrap();
        compare(
            &format!("gradient {mode:?}"),
            &grads,
            &cpu_grads,
            Tolerance {
                abs: 1e-4 * scale,
                rel: 1e-3,
            },
        )
        .unwrap();
    }
    assert!(
        cpu_grads.iter().filter(|g| **g != 0.0).count() > grid.voxel_count(),
        "rays reach most voxels"
    );
}

/// Selective finetuning: with only a block of voxels trainable, the step marches only the rays
/// that can send one of them gradient (live_rays against its twin), and the gradient of every
/// trainable voxel is the one that marching every ray gives.
#[test]
fn a_partial_trainable_mask_skips_rays_and_keeps_the_trainable_gradient() {
    let ctx = common::gpu();
    let mut rng = Rng::new(12);
    let grid = small_grid();
    let field = random_field(&mut rng, grid);
    let rays = random_rays(&mut rng, grid, 1500);
    let (occ, occupancy) = two_thirds_occupied(&mut rng, &grid);
    let weights = GeometryWeights {
        consistency: 0.05,
        distortion: 0.02,
        ..GeometryWeights::default()
    };
    let settings = MarchSettings::for_voxel(grid.voxel_size);
    let p = GeometryParams::new(grid, occ, &settings, &weights, &rays);
    // the voxels of one corner block, a few of them left frozen
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let v = grid.voxel_count();
    let trainable: Vec<u32> = (0..v)
        .map(|i| (i % nx < 4 && (i / nx) % ny < 4 && i % 7 != 0) as u32)
        .collect();
    let cells = trainable_cells(&grid, &occ, &trainable);
    let every = live_rays_cpu(&p, &occupancy, &all_trainable(&occ), &rays);
    let twin = live_rays_cpu(&p, &occupancy, &cells, &rays);
    assert!(
        twin.live > 20 && twin.live * 2 < every.live,
        "{} of {} live rays kept",
        twin.live,
        every.live
    );
    let (_, cpu_grads) = geometry_step_cpu(&field, &p, &occupancy, &rays);
    let at_trainable = |g: &[f32]| -> Vec<f32> {
        (0..v)
            .filter(|&i| trainable[i] != 0)
            .flat_map(|i| [g[i], g[v + 3 * i], g[v + 3 * i + 1], g[v + 3 * i + 2]])
            .collect()
    };
    let expected = at_trainable(&cpu_grads);
    assert!(
        expected.iter().filter(|g| **g != 0.0).count() > expected.len() / 2,
        "rays reach the trainable block"
    );
    let scale = expected.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    let (_, grads, live) = GeometryStep::new(&ctx, FloatAtomics::CompareExchange, rays.len())
        .unwrap()
        .run(&ctx, &field, &p, [&occupancy, &cells], &rays)
        .unwrap();
    assert_eq!(live as usize, twin.live);
    compare(
        "gradient of the trainable voxels",
        &at_trainable(&grads),
        &expected,
        Tolerance {
            abs: 1e-4 * scale,
            rel: 1e-3,
        },
    )
    .unwrap();
}
