//! `shaders/splat.wgsl` against its CPU twin in both float-atomic modes, and the harness's poisoned outputs.

mod common;

use glam::Vec3;
use ingrid::field::GridParams;
use ingrid::field::kernels::splat::{SplatPoint, Splatter, splat_cpu};
use ingrid::gpu::FloatAtomics;
use ingrid::gpu::harness::{Tolerance, compare, compare_exact};
use ingrid::rng::Rng;

#[test]
fn splat_matches_cpu_twin_with_native_and_compare_exchange_atomics() {
    let ctx = common::gpu();
    let mut rng = Rng::new(7);
    let params = GridParams::covering(Vec3::ZERO, Vec3::new(0.04, 0.03, 0.02), 0.005);
    // Many points on few voxels: heavy contention on every atomic.
    let points: Vec<SplatPoint> = (0..20_000)
        .map(|_| SplatPoint {
            position: (Vec3::new(rng.f32(), rng.f32(), rng.f32()) * Vec3::new(0.045, 0.035, 0.025)
                - 0.0025)
                .to_array(),
            value: rng.range(-1.0, 1.0),
        })
        .collect();
    let cpu = splat_cpu(&params, &points);
    let mut modes = vec![FloatAtomics::CompareExchange];
    if ctx.has_feature(wgpu::Features::SHADER_FLOAT32_ATOMIC) {
        modes.push(FloatAtomics::Native);
    } else {
        eprintln!("adapter lacks SHADER_FLOAT32_ATOMIC: only the compare-exchange path runs here");
    }
    for mode in modes {
        let splatter = Splatter::new(&ctx, mode).unwrap();
        assert_eq!(splatter.float_atomics(), mode);
        let gpu = splatter.splat(&ctx, &params, &points).unwrap();
        // Summation order differs (atomics): a few ulps per add over ~300 adds per voxel.
        compare(
            &format!("splat {mode:?}"),
            &gpu,
            &cpu,
            Tolerance {
                abs: 1e-3,
                rel: 1e-4,
            },
        )
        .unwrap();
        let total: f32 = gpu.iter().sum();
        let expected: f32 = points.iter().map(|p| p.value).sum();
        assert!(
            (total - expected).abs() < 1e-2,
            "mass {total} vs {expected}"
        );
    }
}

#[test]
fn poisoned_outputs_are_caught() {
    // A zero-ray job leaves its (poisoned) output untouched; reading it back must show poison.
    let ctx = common::gpu();
    let out = ingrid::gpu::buffers::output(&ctx, "probe", 64).unwrap();
    let words: Vec<u32> = ingrid::gpu::buffers::read_back(&ctx, &out, 16).unwrap();
    assert!(
        compare_exact("probe", &words, &[0; 16])
            .unwrap_err()
            .contains("poison")
    );
}
