//! Every WGSL kernel against its CPU twin on random inputs, in both float-atomic modes.

mod common;

use glam::Vec3;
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
        let density = random_density(&mut rng, params);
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
        let opacity = compare(
            "opacity",
            &field(&gpu, |r| r.opacity),
            &field(&cpu, |r| r.opacity),
            tol,
        )
        .unwrap();
        compare(
            "depth",
            &field(&gpu, |r| r.depth),
            &field(&cpu, |r| r.depth),
            tol,
        )
        .unwrap();
        compare(
            "transmittance",
            &field(&gpu, |r| r.transmittance),
            &field(&cpu, |r| r.transmittance),
            tol,
        )
        .unwrap();
        compare(
            "median depth",
            &field(&gpu, |r| r.median_depth),
            &field(&cpu, |r| r.median_depth),
            tol,
        )
        .unwrap();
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
fn adam_matches_cpu_twin_over_steps_and_ranges() {
    use ingrid::field::adam::{Adam, AdamParams, AdamSettings, adam_cpu};
    use ingrid::gpu::buffers;
    let ctx = common::gpu();
    let adam = Adam::new(&ctx).unwrap();
    let mut rng = Rng::new(5);
    let n = 5000;
    let mut values = random_vec(&mut rng, n, -1.0, 1.0);
    let (mut m1, mut m2) = (vec![0.0; n], vec![0.0; n]);
    let values_buf = buffers::upload(&ctx, "values", &values).unwrap();
    let grads_buf = buffers::upload(&ctx, "grads", &vec![0.0f32; n]).unwrap();
    let m1_buf = buffers::zeroed(&ctx, "m1", n as u64 * 4).unwrap();
    let m2_buf = buffers::zeroed(&ctx, "m2", n as u64 * 4).unwrap();
    // Two ranges with their own learning rates, as density and normal grids.
    let ranges = [
        (
            0,
            2000,
            AdamSettings {
                lr: 0.1,
                ..Default::default()
            },
        ),
        (
            2000,
            3000,
            AdamSettings {
                lr: 0.01,
                masked: false,
                ..Default::default()
            },
        ),
    ];
    for t in 1..=4 {
        // A fifth of the gradients are exactly zero: masked Adam must skip them.
        let grads: Vec<f32> = (0..n)
            .map(|i| {
                if (i + t) % 5 == 0 {
                    0.0
                } else {
                    rng.range(-2.0, 2.0)
                }
            })
            .collect();
        ctx.queue
            .write_buffer(&grads_buf, 0, bytemuck::cast_slice(&grads));
        for (offset, count, settings) in &ranges {
            let p = AdamParams::new(settings, t as u32, *offset, *count);
            adam_cpu(&p, &mut values, &grads, &mut m1, &mut m2);
            let params = buffers::uniform(&ctx, "adam params", &p);
            let group = adam.bind(&ctx, [&params, &values_buf, &grads_buf, &m1_buf, &m2_buf]);
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            adam.encode(&mut encoder, &group, *count as u32, None);
            ctx.queue.submit([encoder.finish()]);
        }
    }
    let tol = Tolerance {
        abs: 1e-6,
        rel: 1e-5,
    };
    compare(
        "values",
        &buffers::read_back(&ctx, &values_buf, n).unwrap(),
        &values,
        tol,
    )
    .unwrap();
    compare(
        "m1",
        &buffers::read_back(&ctx, &m1_buf, n).unwrap(),
        &m1,
        tol,
    )
    .unwrap();
    compare(
        "m2",
        &buffers::read_back(&ctx, &m2_buf, n).unwrap(),
        &m2,
        tol,
    )
    .unwrap();
    assert!(m2[5 * 100 - 1] > 0.0 && m1.iter().all(|m| m.is_finite()));
}

#[test]
fn total_variation_matches_cpu_twin() {
    use ingrid::field::tv::{TotalVariation, TvParams, tv_grad_cpu};
    use ingrid::gpu::buffers;
    let ctx = common::gpu();
    let mut rng = Rng::new(8);
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.1, 0.07, 0.05), 0.005);
    let v = grid.voxel_count();
    let values = random_vec(&mut rng, 4 * v, -3.0, 3.0);
    let values_buf = buffers::upload(&ctx, "values", &values).unwrap();
    let grads_buf = buffers::zeroed(&ctx, "grads", values.len() as u64 * 4).unwrap();
    // Density (1 channel at 0) and normals (3 channels after it), as the field lays them out.
    // A third of the occupancy cells empty: their voxels get no gradient, on both sides.
    let occ = ingrid::field::occupancy::OccupancyParams::for_grid(&grid, 4);
    let occupancy: Vec<u32> = (0..occ.cell_count())
        .map(|_| (rng.below(3) > 0) as u32)
        .collect();
    let occupancy_buf = buffers::upload(&ctx, "occupancy", &occupancy).unwrap();
    let ranges = [
        TvParams::new(&grid, occ, 0, 1, 1e-2),
        TvParams::new(&grid, occ, v, 3, 5e-3),
    ];
    let mut cpu = vec![0.0; values.len()];
    ranges
        .iter()
        .for_each(|p| tv_grad_cpu(p, &values, &occupancy, &mut cpu));
    let zeros = cpu.iter().filter(|g| **g == 0.0).count();
    assert!(
        zeros > cpu.len() / 8,
        "empty cells skipped: {zeros} of {} zero",
        cpu.len()
    );
    for mode in [FloatAtomics::CompareExchange, FloatAtomics::Native] {
        if mode == FloatAtomics::Native && !ctx.has_feature(wgpu::Features::SHADER_FLOAT32_ATOMIC) {
            continue;
        }
        let tv = TotalVariation::new(&ctx, mode).unwrap();
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&grads_buf, 0, None);
        let params: Vec<_> = ranges
            .iter()
            .map(|p| buffers::uniform(&ctx, "tv params", p))
            .collect();
        for params in &params {
            let groups = tv.bind(&ctx, &[params, &values_buf, &occupancy_buf], &grads_buf);
            tv.encode(&mut encoder, &groups, v as u32, None);
        }
        ctx.queue.submit([encoder.finish()]);
        let gpu: Vec<f32> = buffers::read_back(&ctx, &grads_buf, values.len()).unwrap();
        compare(
            &format!("tv {mode:?}"),
            &gpu,
            &cpu,
            Tolerance {
                abs: 1e-9,
                rel: 1e-4,
            },
        )
        .unwrap();
    }
}

#[test]
fn sparse_block_adam_equals_masked_adam_and_its_twin_over_split_bindings() {
    use ingrid::field::adam::{
        AdamBlocks, AdamBlocksParams, AdamParams, AdamSettings, adam_blocks_cpu, adam_cpu,
    };
    use ingrid::gpu::buffers;
    use ingrid::gpu::split::{SplitBuffer, SplitLayout};
    let ctx = common::gpu();
    let adam = AdamBlocks::new(&ctx).unwrap();
    let mut rng = Rng::new(12);
    let (blocks, block) = (3000, 24);
    let n = blocks * block;
    let start = random_vec(&mut rng, n, -1.0, 1.0);
    let (mut dense, mut sparse) = (start.clone(), start.clone());
    let (mut dm1, mut dm2, mut sm1, mut sm2) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    // The GPU side runs split across two bindings, one pass per binding, as a big grid would.
    let layout = SplitLayout::new("adam test", n, block, 1700 * block as u64 * 4).unwrap();
    assert_eq!(layout.used, 2);
    let values = SplitBuffer::upload(&ctx, "values", layout, &start).unwrap();
    let [grads_buf, m1, m2] =
        ["grads", "m1", "m2"].map(|l| SplitBuffer::zeroed(&ctx, l, layout).unwrap());
    let touched_buf = buffers::zeroed(&ctx, "touched", blocks as u64 * 4).unwrap();
    let settings = AdamSettings::default();
    for t in 1..=3u32 {
        // A tenth of the blocks receive gradient, some of its entries exactly zero.
        let touched: Vec<u32> = (0..blocks).map(|_| rng.chance(0.1) as u32).collect();
        let grads: Vec<f32> = (0..n)
            .map(|i| {
                if touched[i / block] == 1 && !rng.chance(0.1) {
                    rng.range(-1.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect();
        adam_cpu(
            &AdamParams::new(&settings, t, 0, n),
            &mut dense,
            &grads,
            &mut dm1,
            &mut dm2,
        );
        let (mut g, mut flags) = (grads.clone(), touched.clone());
        ctx.queue
            .write_buffer(&touched_buf, 0, bytemuck::cast_slice(&touched));
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        for c in 0..layout.used {
            let r = layout.range(c);
            let p = AdamBlocksParams::new(&settings, t, r.start / block, r.len() / block, block);
            let (v, gc) = (&mut sparse[r.clone()], &mut g[r.clone()]);
            let (a, b) = (&mut sm1[r.clone()], &mut sm2[r.clone()]);
            adam_blocks_cpu(&p, v, gc, a, b, &mut flags);
            ctx.queue
                .write_buffer(&grads_buf.chunks[c], 0, bytemuck::cast_slice(&grads[r]));
            let params = buffers::uniform(&ctx, "p", &p);
            let chunk = [&values, &grads_buf, &m1, &m2].map(|b| &b.chunks[c]);
            let group = adam.bind(
                &ctx,
                [
                    &params,
                    chunk[0],
                    chunk[1],
                    chunk[2],
                    chunk[3],
                    &touched_buf,
                ],
            );
            adam.encode(&mut encoder, &group, p.blocks, None);
        }
        ctx.queue.submit([encoder.finish()]);
        assert!(
            g.iter().all(|x| *x == 0.0) && flags.iter().all(|f| *f == 0),
            "the twin resets what it visits"
        );
    }
    assert_eq!(
        sparse, dense,
        "sparse block Adam is masked Adam, bit for bit"
    );
    let tol = Tolerance {
        abs: 1e-6,
        rel: 1e-5,
    };
    compare("values", &values.read_back(&ctx).unwrap(), &sparse, tol).unwrap();
    compare("m2", &m2.read_back(&ctx).unwrap(), &sm2, tol).unwrap();
    let left: Vec<f32> = grads_buf.read_back(&ctx).unwrap();
    assert!(
        left.iter().all(|g| *g == 0.0),
        "the kernel resets the gradients it consumed"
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
    let density = random_density(&mut rng, params);
    let rays = random_rays(&mut rng, params, 4000);
    let march = MarchSettings::for_voxel(params.voxel_size);
    let gpu = kernel
        .run(&ctx, &density, &rays, &march, &mut |_, _| {})
        .unwrap();
    let acc: Vec<AtomicU32> = (0..params.voxel_count())
        .map(|_| AtomicU32::new(0))
        .collect();
    visibility_cpu(&density, &rays, &march, &acc);
    let cpu: Vec<f32> = acc
        .into_iter()
        .map(|a| f32::from_bits(a.into_inner()))
        .collect();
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
    use ingrid::world::camera::RigSettings;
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

#[test]
fn freeze_matches_cpu_twin_on_random_masks() {
    use ingrid::field::freeze::{Freeze, freeze_cpu};
    use ingrid::gpu::buffers;
    let ctx = common::gpu();
    let mut rng = Rng::new(11);
    let voxels = 3001;
    let trainable: Vec<u32> = (0..voxels).map(|_| (rng.f32() < 0.3) as u32).collect();
    let mut grads = random_vec(&mut rng, 4 * voxels, -1.0, 1.0);
    let grads_buf = buffers::upload(&ctx, "grads", &grads).unwrap();
    let freeze = Freeze::new(&ctx, &trainable, &grads_buf).unwrap();
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    freeze.encode(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    freeze_cpu(&trainable, &mut grads);
    let gpu: Vec<f32> = buffers::read_back(&ctx, &grads_buf, 4 * voxels).unwrap();
    compare_exact(
        "frozen grads",
        &gpu.iter().map(|g| g.to_bits()).collect::<Vec<_>>(),
        &grads.iter().map(|g| g.to_bits()).collect::<Vec<_>>(),
    )
    .unwrap();
    // the trainable voxels keep their gradients, the others have none, in all four channels
    let frozen = (0..voxels).find(|&v| trainable[v] == 0).unwrap();
    let kept = (0..voxels).find(|&v| trainable[v] == 1).unwrap();
    assert_eq!(gpu[frozen], 0.0);
    assert_eq!(gpu[voxels + 3 * frozen + 2], 0.0);
    assert_ne!(gpu[kept], 0.0);
    assert_ne!(gpu[voxels + 3 * kept + 1], 0.0);
}
