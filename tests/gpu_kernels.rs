//! Every WGSL kernel against its CPU twin on random inputs, in both float-atomic modes.

mod common;

use glam::Vec3;
use ingrid::field::occupancy::occupancy_cpu;
use ingrid::field::raymarch::{MarchSettings, RayMarcher, raymarch_cpu};
use ingrid::field::splat::{SplatPoint, Splatter, splat_cpu};
use ingrid::field::{DenseGrid, GpuRay, GridParams};
use ingrid::gpu::FloatAtomics;
use ingrid::gpu::harness::{Tolerance, compare, compare_exact, random_vec};
use ingrid::rng::Rng;

/// A random grid of raw densities: a few dense blobs over a mostly empty background, so rays
/// both pass through and terminate early.
fn random_density(rng: &mut Rng, params: GridParams) -> DenseGrid {
    let mut grid = DenseGrid::filled(params, 1, 0.0);
    let blobs: Vec<(Vec3, f32)> = (0..6)
        .map(|_| {
            let c = params.min()
                + (params.max() - params.min()) * Vec3::new(rng.f32(), rng.f32(), rng.f32());
            (c, rng.range(0.01, 0.03))
        })
        .collect();
    let [nx, ny, nz] = params.dims;
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let p = params.min() + Vec3::new(x as f32, y as f32, z as f32) * params.voxel_size;
                let inside = blobs.iter().any(|(c, r)| p.distance(*c) < *r);
                let base = if inside {
                    rng.range(2.0, 8.0)
                } else {
                    rng.range(-12.0, -4.0)
                };
                grid.data[params.index(x, y, z)] = base;
            }
        }
    }
    grid
}

/// The outside of the blobs in the grid's far half (x) as a fit empties space (alpha ~1e-11),
/// so that marchers skip it.
fn empty_far_half(rng: &mut Rng, density: &mut DenseGrid) {
    let params = density.params;
    let [nx, ny, nz] = params.dims;
    for z in 0..nz {
        for y in 0..ny {
            for x in nx / 2..nx {
                let d = &mut density.data[params.index(x, y, z)];
                if *d < 0.0 {
                    *d = rng.range(-30.0, -20.0);
                }
            }
        }
    }
}

/// The march's occupancy grid of `density` has a real share of empty cells.
fn assert_skips(density: &DenseGrid, settings: &MarchSettings) {
    let occupancy = occupancy_cpu(&settings.occupancy_build(density.params), &density.data);
    let empty = occupancy.iter().filter(|&&o| o == 0).count();
    assert!(
        5 * empty > occupancy.len(),
        "{empty} of {} cells empty",
        occupancy.len()
    );
}

fn random_rays(rng: &mut Rng, params: GridParams, n: usize) -> Vec<GpuRay> {
    let centre = 0.5 * (params.min() + params.max());
    (0..n)
        .map(|_| {
            let dir = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let origin =
                centre - 0.3 * dir + 0.04 * Vec3::new(rng.normal(), rng.normal(), rng.normal());
            let mut ray = GpuRay::new(origin, dir);
            ray.t_min = rng.range(0.0, 0.15);
            ray
        })
        .collect()
}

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

        let field = |out: &ingrid::field::raymarch::MarchOutput,
                     f: fn(&ingrid::field::raymarch::RayResult) -> f32| {
            out.results.iter().map(f).collect::<Vec<_>>()
        };
        let tol = Tolerance {
            abs: 2e-4,
            rel: 1e-3,
        };
        type PerRay = fn(&ingrid::field::raymarch::RayResult) -> f32;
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

#[test]
fn sweep_matches_cpu_twin_on_random_scenes() {
    use ingrid::action::scene::{Cell, NO_LEAF, SweepLeaf, SweepScene};
    use ingrid::action::sweep::{
        GpuView, SweepKernel, SweepRender, WorkItem, assign_offsets, base_items, sweep_cpu,
    };
    use ingrid::base::camera::RigSettings;
    let ctx = common::gpu();
    let kernel = SweepKernel::new(&ctx).unwrap();
    let mut rng = Rng::new(11);
    let grid = GridParams::covering(Vec3::new(-0.1, -0.1, 0.0), Vec3::new(0.1, 0.1, 0.12), 0.01);
    let owner = |rng: &mut Rng| match (rng.f32() * 4.0) as u32 {
        3 => NO_LEAF,
        k => k,
    };
    let cells: Vec<Cell> = (0..grid.voxel_count())
        .map(|_| {
            let dense = rng.f32() < 0.3;
            Cell {
                sigma_a: if dense { rng.range(0.0, 400.0) } else { 0.0 },
                u_a: rng.f32(),
                sigma_b: if dense { rng.range(0.0, 100.0) } else { 0.0 },
                u_b: rng.f32(),
                sigma_rest: if rng.f32() < 0.2 {
                    rng.range(0.0, 200.0)
                } else {
                    0.0
                },
                u_rest: rng.f32(),
                owner_a: owner(&mut rng),
                owner_b: owner(&mut rng),
            }
        })
        .collect();
    let leaf = |node| SweepLeaf {
        node,
        voxels: vec![],
        bbox: (Vec3::splat(-0.05), Vec3::splat(0.05)),
    };
    let scene = SweepScene {
        grid,
        cells,
        leaves: vec![leaf(0), leaf(1), leaf(2)],
        fine: grid,
        solid: vec![],
        owner: vec![],
        groups: vec![vec![0, 2], vec![1], vec![2]],
    };
    let rig = RigSettings {
        size: 24,
        train_views: 4,
        ..RigSettings::around(grid.min(), grid.max())
    };
    let views: Vec<GpuView> = rig.train_cameras().iter().map(GpuView::new).collect();
    let r = SweepRender {
        step: 0.01,
        t_stop: 1e-3,
        view_w: 24,
        view_h: 24,
    };
    let base_work = base_items(views.len(), 24, 24);
    let cpu_base = sweep_cpu(&scene, &views, &base_work, None, &r);
    let gpu_base = kernel
        .run(&ctx, &scene, &views, &base_work, None, &r)
        .unwrap();
    let tol = Tolerance {
        abs: 1e-4,
        rel: 1e-3,
    };
    compare("sweep base", &gpu_base, &cpu_base, tol).unwrap();
    assert!(
        cpu_base.iter().filter(|&&v| v > 0.01).count() > 100,
        "the views see the cells"
    );
    let mut items: Vec<WorkItem> = (0..60)
        .map(|_| {
            let (x0, y0) = ((rng.f32() * 16.0) as u32, (rng.f32() * 16.0) as u32);
            WorkItem {
                view: (rng.f32() * 4.0) as u32 % 4,
                leaf: (rng.f32() * 3.0) as u32 % 3,
                x0,
                y0,
                w: 1 + (rng.f32() * (23 - x0) as f32) as u32,
                h: 1 + (rng.f32() * (23 - y0) as f32) as u32,
                dx: rng.range(-0.1, 0.1),
                dy: rng.range(-0.1, 0.1),
                ..Default::default()
            }
        })
        .collect();
    assign_offsets(&mut items);
    let cpu = sweep_cpu(&scene, &views, &items, Some(&cpu_base), &r);
    let gpu = kernel
        .run(&ctx, &scene, &views, &items, Some(&gpu_base), &r)
        .unwrap();
    let agreement = compare("sweep deltas", &gpu, &cpu, tol).unwrap();
    assert!(
        cpu.iter().filter(|v| v.abs() > 1e-3).count() > 100,
        "the moves change pixels"
    );
    eprintln!("sweep: {agreement:?}");
}
