//! `shaders/raymarch.wgsl` against its CPU twin (`raymarch_cpu`) on random grids with empty space, and against the closed form of a uniform slab.

mod common;

use glam::Vec3;
use ingrid::field::kernels::raymarch::{MarchSettings, RayMarcher, raymarch_cpu};
use ingrid::field::{DenseGrid, GpuRay, GridParams};
use ingrid::gpu::harness::{Tolerance, compare, random_vec};
use ingrid::rng::Rng;

use common::grids::*;

#[test]
fn raymarch_matches_cpu_twin_on_random_grids() {
    let ctx = common::gpu();
    let marcher = RayMarcher::new(&ctx).unwrap();
    let mut rng = Rng::new(42);
    for trial in 0..3 {
        let params = GridParams::covering(
            Vec3::new(-0.1, -0.08, 0.0),
            Vec3::new(0.1, 0.08, 0.12),
            0.005,
        );
        let mut density = random_density(&mut rng, params);
        empty_far_half(&mut rng, &mut density);
        let channels = [0, 3, 8][trial];
        let values = (channels > 0).then(|| DenseGrid {
            params,
            channels,
            data: random_vec(&mut rng, params.voxel_count() * channels, -1.0, 1.0),
        });
        let rays = random_rays(&mut rng, params, 3000);
        let settings = MarchSettings::for_voxel(params.voxel_size);
        // The 8-channel grid goes through bindings of 3 channels, as one too large for a
        // binding would: marched in channel groups of 3, 3 and 2.
        let limit = match channels {
            8 => params.voxel_count() as u64 * 3 * 4,
            _ => u64::MAX,
        };
        let gpu = marcher
            .march_within(&ctx, &density, values.as_ref(), &rays, &settings, limit)
            .unwrap();
        let cpu = raymarch_cpu(&density, values.as_ref(), &rays, &settings).unwrap();

        let field =
            |out: &ingrid::field::kernels::raymarch::MarchOutput,
             f: fn(&ingrid::field::kernels::raymarch::RayResult) -> f32| {
                out.results.iter().map(f).collect::<Vec<_>>()
            };
        let tol = Tolerance {
            abs: 2e-4,
            rel: 1e-3,
        };
        type PerRay = fn(&ingrid::field::kernels::raymarch::RayResult) -> f32;
        let per_ray: [(&str, PerRay); 4] = [
            ("opacity", |r| r.opacity),
            ("depth", |r| r.depth),
            ("transmittance", |r| r.transmittance),
            ("median depth", |r| r.median_depth),
        ];
        let agreements: Vec<_> = per_ray
            .iter()
            .map(|(name, f)| compare(name, &field(&gpu, *f), &field(&cpu, *f), tol).unwrap())
            .collect();
        let opacity = &agreements[0];
        compare(
            "values",
            &gpu.values,
            &cpu.values,
            Tolerance {
                abs: 1e-3,
                rel: 1e-3,
            },
        )
        .unwrap();
        // Skipping really skips, and changes no figure by more than float noise: against a
        // dense march (skip_alpha 0) of the same rays.
        assert_skips(&density, &settings);
        let dense = MarchSettings {
            skip_alpha: 0.0,
            ..settings
        };
        let cpu_dense = raymarch_cpu(&density, values.as_ref(), &rays, &dense).unwrap();
        for (name, f) in &per_ray[..2] {
            let what = format!("{name}, skipping against dense");
            compare(&what, &field(&cpu, *f), &field(&cpu_dense, *f), tol).unwrap();
        }
        // Sample counts may differ by one only where transmittance sits on the stop threshold.
        let off = gpu
            .results
            .iter()
            .zip(&cpu.results)
            .filter(|(g, c)| g.samples != c.samples)
            .count();
        assert!(
            off <= rays.len() / 100,
            "{off} rays took a different number of samples"
        );
        // The inputs exercise every path: misses, rays that pass through, early termination.
        let stopped = cpu
            .results
            .iter()
            .filter(|r| r.transmittance < settings.t_stop)
            .count();
        let passed = cpu
            .results
            .iter()
            .filter(|r| r.samples > 0 && r.opacity < 0.5)
            .count();
        let missed = cpu.results.iter().filter(|r| r.samples == 0).count();
        assert!(
            stopped > 30 && passed > 30 && missed > 10,
            "stopped {stopped}, passed {passed}, missed {missed}"
        );
        eprintln!(
            "trial {trial}: {channels} channels, opacity max error {:.2e}",
            opacity.max_abs_error
        );
    }
}

#[test]
fn raymarch_of_a_uniform_slab_matches_the_closed_form() {
    // Constant raw density d: alpha per step is 1 - exp(-softplus(d + shift) * step / voxel);
    // a ray through length L of it keeps T = exp(-softplus(d + shift) * L / voxel).
    let ctx = common::gpu();
    let params = GridParams::covering(Vec3::ZERO, Vec3::splat(0.1), 0.01);
    let density = DenseGrid::filled(params, 1, -3.0);
    let settings = MarchSettings {
        t_stop: 0.0,
        ..MarchSettings::for_voxel(0.01)
    };
    let rays = [GpuRay::new(Vec3::new(0.05, 0.05, -1.0), Vec3::Z)];
    let out = RayMarcher::new(&ctx)
        .unwrap()
        .march(&ctx, &density, None, &rays, &settings)
        .unwrap();
    let sigma = ingrid::field::ray::softplus(-3.0 + settings.shift);
    let expected = (-sigma * 0.1 / 0.01).exp();
    let r = out.results[0];
    assert_eq!(r.samples, 20);
    assert!(
        (r.transmittance - expected).abs() < 1e-4,
        "{} vs {expected}",
        r.transmittance
    );
    assert!((r.opacity + r.transmittance - 1.0).abs() < 1e-5);
    assert_eq!(r.median_depth, 0.0, "opacity never reaches 0.5");

    // Denser: opacity reaches 0.5 after L = voxel ln 2 / sigma of slab, entered at t = 1.
    let dense = DenseGrid::filled(params, 1, 2.0);
    let out = RayMarcher::new(&ctx)
        .unwrap()
        .march(&ctx, &dense, None, &rays, &settings)
        .unwrap();
    let sigma = ingrid::field::ray::softplus(2.0 + settings.shift);
    let expected = 1.0 + 0.01 * std::f32::consts::LN_2 / sigma;
    let median = out.results[0].median_depth;
    assert!(
        (median - expected).abs() < 0.2 * settings.step,
        "median depth {median} vs {expected}"
    );

    // no rays (a frame without an object pixel): an empty result, not a zero-sized binding
    let values = DenseGrid::filled(params, 3, 0.5);
    let out = RayMarcher::new(&ctx)
        .unwrap()
        .march(&ctx, &dense, Some(&values), &[], &settings)
        .unwrap();
    assert!(out.results.is_empty() && out.values.is_empty());
}
