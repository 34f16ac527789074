//! `shaders/visibility.wgsl` against its CPU twin (`visibility_cpu`) on random grids with empty space.

mod common;

use glam::Vec3;
use ingrid::field::GridParams;
use ingrid::field::kernels::raymarch::MarchSettings;
use ingrid::gpu::harness::{Tolerance, compare};
use ingrid::rng::Rng;

use common::grids::*;

#[test]
fn visibility_matches_cpu_twin_on_random_grids() {
    use ingrid::visibility::{VisibilityKernel, visibility_cpu};
    use std::sync::atomic::AtomicU32;
    let ctx = common::gpu();
    let kernel = VisibilityKernel::new(&ctx).unwrap();
    let mut rng = Rng::new(7);
    let params = GridParams::covering(Vec3::ZERO, Vec3::new(0.2, 0.16, 0.12), 0.005);
    let mut density = random_density(&mut rng, params);
    empty_far_half(&mut rng, &mut density);
    let rays = random_rays(&mut rng, params, 4000);
    let march = MarchSettings::for_voxel(params.voxel_size);
    assert_skips(&density, &march);
    let gpu = kernel
        .run(&ctx, &density, &rays, &march, &mut |_, _| {})
        .unwrap();
    let twin = |march: &MarchSettings| -> Vec<f32> {
        let acc: Vec<AtomicU32> = (0..params.voxel_count())
            .map(|_| AtomicU32::new(0))
            .collect();
        visibility_cpu(&density, &rays, march, &acc);
        acc.into_iter()
            .map(|a| f32::from_bits(a.into_inner()))
            .collect()
    };
    let cpu = twin(&march);
    // Skipping changes no object voxel's visibility beyond float noise: against a dense march,
    // on the voxels `mask_to_objects` keeps (alpha over a voxel >= 0.5).
    let dense = twin(&MarchSettings {
        skip_alpha: 0.0,
        ..march
    });
    let on_objects = |u: &[f32]| -> Vec<f32> {
        u.iter()
            .zip(&density.data)
            .map(|(&u, &d)| {
                let alpha = 1.0 - (-ingrid::field::ray::softplus(d + march.shift)).exp();
                if alpha >= 0.5 { u } else { -1.0 }
            })
            .collect()
    };
    let objects = on_objects(&cpu);
    assert!(objects.iter().filter(|&&u| u > 0.01).count() > 100);
    compare(
        "visibility of object voxels, skipping against dense",
        &objects,
        &on_objects(&dense),
        Tolerance {
            abs: 1e-3,
            rel: 1e-3,
        },
    )
    .unwrap();
    let reached = cpu.iter().filter(|&&u| u > 0.01).count();
    assert!(
        reached > 1000,
        "only {reached} voxels seen: the test would prove little"
    );
    let agreement = compare(
        "visibility",
        &gpu,
        &cpu,
        Tolerance {
            abs: 1e-5,
            rel: 1e-4,
        },
    )
    .unwrap();
    eprintln!("visibility: {agreement:?}, {reached} voxels seen");
}
