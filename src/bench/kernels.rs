//! One benchmark per training kernel, each beside its CPU twin on the same inputs, by wall
//! clock (`cargo bench --bench NAME`, NAME the kernel's): the tabletop grid of a real fit
//! (5 mm voxels over the default workspace, 745 k voxels) with its occupancy, and random rays
//! or pairs through it. The GPU side is the kernel's dispatch on inputs already on the
//! device, submitted and waited for (splat's: upload to read-back, as its row says); the
//! fit's own per-pass timestamps are `fit_step`'s.

use std::time::Instant;

use glam::Vec3;

use super::{BenchRow, tabletop_density};
use crate::field::kernels::active_cells::{CellLists, active_cells_cpu, all_trainable};
use crate::field::kernels::adam::{Adam, AdamParams, AdamSettings, TouchedList, adam_cpu};
use crate::field::kernels::feature_step::{
    FeaturePair, FeatureParams, FeatureStep, feature_step_cpu_masked, touched_flags,
};
use crate::field::kernels::geometry_step::{
    GeometryParams, GeometryStep, GeometryWeights, RayLoss, TrainRay, geometry_step_cpu,
};
use crate::field::kernels::live_rays::{LiveRays, live_rays_cpu};
use crate::field::kernels::occupancy::{
    self, OccupancyBuildParams, OccupancyBuilder, OccupancyParams, occupancy_cpu,
};
use crate::field::kernels::raymarch::MarchSettings;
use crate::field::kernels::splat::{SplatPoint, Splatter, splat_cpu};
use crate::field::kernels::tv::{TotalVariation, TvParams, tv_grad_cpu};
use crate::field::{FeatureField, FieldError, GeometryField, GridParams};
use crate::gpu::split::SplitBuffer;
use crate::gpu::{GpuContext, buffers};
use crate::rng::Rng;

/// The fixture: the tabletop field (density and random normals) and its occupancy.
struct Tabletop {
    field: GeometryField,
    /// `field` in the training kernels' layout, as the fit holds it on the device.
    device: Vec<f32>,
    occ: OccupancyParams,
    build: OccupancyBuildParams,
    occupancy: Vec<u32>,
}

fn tabletop() -> Tabletop {
    let density = tabletop_density(0.005, 1);
    let grid = density.params;
    let mut field = GeometryField::new(grid, 0.0);
    let v = grid.voxel_count();
    field.values[..v].copy_from_slice(&density.data);
    let mut rng = Rng::new(2);
    field.values[v..]
        .iter_mut()
        .for_each(|n| *n = rng.range(-2.0, 2.0));
    let occ = OccupancyParams::for_grid(&grid, occupancy::DEFAULT_CELL);
    let march = MarchSettings::for_voxel(grid.voxel_size);
    let build = OccupancyBuildParams::training(grid, occ, &march);
    let device = field.device_values();
    let occupancy = occupancy_cpu(&build, &device);
    Tabletop {
        field,
        device,
        occ,
        build,
        occupancy,
    }
}

/// `n` rays from around the workspace through its centre region: a training batch's spread.
fn rays(grid: &GridParams, n: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let mut rng = Rng::new(seed);
    let centre = 0.5 * (grid.min() + grid.max());
    let size = (grid.max() - grid.min()).length();
    (0..n)
        .map(|_| {
            let dir = Vec3::new(rng.normal(), rng.normal(), rng.normal().abs() - 1.0).normalize();
            let aim = centre + 0.15 * Vec3::new(rng.normal(), rng.normal(), 0.3 * rng.normal());
            (aim - size * dir, dir)
        })
        .collect()
}

fn train_rays(grid: &GridParams, n: usize) -> Vec<TrainRay> {
    let all = rays(grid, n, 3).into_iter().enumerate();
    all.map(|(k, (origin, dir))| TrainRay {
        origin: origin.to_array(),
        t_min: 0.0,
        dir: dir.to_array(),
        t_max: f32::MAX,
        normal: if k % 2 == 0 {
            [0.0, 0.0, 1.0]
        } else {
            [0.0; 3]
        },
        labelled: (k % 2 == 0) as u32 as f32,
    })
    .collect()
}

/// Median-ready wall times of `repeats` runs of `f` after one untimed run (pipelines, caches).
fn times<T>(
    repeats: usize,
    mut f: impl FnMut() -> Result<T, FieldError>,
) -> Result<Vec<f64>, FieldError> {
    let mut out = Vec::new();
    for run in 0..=repeats.max(1) {
        let start = Instant::now();
        std::hint::black_box(f()?);
        if run > 0 {
            out.push(start.elapsed().as_secs_f64());
        }
    }
    Ok(out)
}

/// The GPU row and the twin's, the twin on rayon's threads.
fn pair_rows(
    ctx: &GpuContext,
    name: &str,
    work: (u64, &'static str),
    gpu: Vec<f64>,
    twin: Vec<f64>,
) -> Vec<BenchRow> {
    let threads = format!("CPU twin, rayon x{}", rayon::current_num_threads());
    rows_as(ctx, name, work, gpu, (twin, &threads))
}

/// The GPU row and the twin's, the twin's device as `twin_label` says.
fn rows_as(
    ctx: &GpuContext,
    name: &str,
    (items, unit): (u64, &'static str),
    gpu: Vec<f64>,
    (twin, twin_label): (Vec<f64>, &str),
) -> Vec<BenchRow> {
    vec![
        BenchRow::new(name, &ctx.summary.name, items, unit, gpu),
        BenchRow::new(name, twin_label, items, unit, twin),
    ]
}

/// Submits `encode`'s passes and waits for them.
fn submit(
    ctx: &GpuContext,
    encode: impl FnOnce(&mut wgpu::CommandEncoder),
) -> Result<(), FieldError> {
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encode(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    Ok(ctx.wait()?)
}

/// The occupancy rebuild over the tabletop grid.
pub fn occupancy(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let t = tabletop();
    let v = t.field.grid.voxel_count();
    let builder = OccupancyBuilder::new(ctx)?;
    let params = buffers::uniform(ctx, "occupancy params", &t.build);
    let field = buffers::upload(ctx, "field", &t.device)?;
    let out = buffers::output(ctx, "occupancy", t.occ.cell_count() as u64 * 4)?;
    let group = builder.bind(ctx, &params, &field, &out);
    let cells = t.occ.cell_count() as u32;
    let gpu = times(repeats, || {
        submit(ctx, |e| builder.encode(e, &group, cells))
    })?;
    let twin = times(repeats, || Ok(occupancy_cpu(&t.build, &t.device)))?;
    let name = format!("occupancy rebuild, {cells} cells of a {v}-voxel grid");
    Ok(pair_rows(ctx, &name, (cells as u64, "cells"), gpu, twin))
}

/// The cell lists (occupied and active cells) of the tabletop's occupancy.
pub fn active_cells(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let t = tabletop();
    let occupancy = buffers::upload(ctx, "occupancy", &t.occupancy)?;
    let every = all_trainable(&t.occ);
    let mask = buffers::upload(ctx, "trainable cells", &every)?;
    let lists = CellLists::new(ctx, &t.occ, &occupancy, &mask)?;
    let gpu = times(repeats, || submit(ctx, |e| lists.encode(e)))?;
    let twin = times(repeats, || {
        Ok(active_cells_cpu(&t.occ, &t.occupancy, &every))
    })?;
    let cells = t.occ.cell_count() as u64;
    let name = format!("cell lists of {cells} cells");
    Ok(pair_rows(ctx, &name, (cells, "cells"), gpu, twin))
}

/// The tabletop's values, a small gradient already there, and its cell lists on the device.
struct Optimiser {
    t: Tabletop,
    grads: Vec<f32>,
    lists: CellLists,
    values_buf: wgpu::Buffer,
    grads_buf: wgpu::Buffer,
}

fn optimiser(ctx: &GpuContext) -> Result<Optimiser, FieldError> {
    let t = tabletop();
    let mut rng = Rng::new(4);
    let grads: Vec<f32> = (0..t.field.values.len())
        .map(|_| rng.range(-1e-3, 1e-3))
        .collect();
    let occupancy = buffers::upload(ctx, "occupancy", &t.occupancy)?;
    let mask = buffers::upload(ctx, "trainable cells", &all_trainable(&t.occ))?;
    let lists = CellLists::new(ctx, &t.occ, &occupancy, &mask)?;
    submit(ctx, |e| lists.encode(e))?;
    Ok(Optimiser {
        values_buf: buffers::upload(ctx, "values", &t.device)?,
        grads_buf: buffers::upload(ctx, "grads", &grads)?,
        t,
        grads,
        lists,
    })
}

/// Total variation over the active cells of the tabletop.
pub fn tv(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let o = optimiser(ctx)?;
    let p = TvParams::new(&o.t.field.grid, o.t.occ, 1e-5);
    let tv = TotalVariation::new(ctx)?;
    let params = buffers::uniform(ctx, "tv params", &p);
    let group = tv.bind(ctx, &params, &o.values_buf, &o.lists, &o.grads_buf);
    let gpu = times(repeats, || {
        submit(ctx, |e| tv.encode(e, &group, &o.lists, None))
    })?;
    let mut grads = o.grads.clone();
    let twin = times(repeats, || {
        tv_grad_cpu(&p, &o.t.device, &o.t.occupancy, &mut grads);
        Ok(())
    })?;
    let v = o.t.field.grid.voxel_count() as u64;
    Ok(pair_rows(
        ctx,
        &format!("total variation, {v}-voxel grid"),
        (v, "voxels"),
        gpu,
        twin,
    ))
}

/// The geometry Adam over the active cells of the tabletop.
pub fn adam(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let o = optimiser(ctx)?;
    let grid = o.t.field.grid;
    let settings = AdamSettings::default();
    let p = AdamParams::new(grid, o.t.occ, &settings, &settings, 10);
    let adam = Adam::new(ctx)?;
    let params = buffers::uniform(ctx, "adam params", &p);
    let bytes = o.t.field.values.len() as u64 * 4;
    let (m1, m2) = (
        buffers::zeroed(ctx, "m1", bytes)?,
        buffers::zeroed(ctx, "m2", bytes)?,
    );
    let v = grid.voxel_count();
    let trainable = buffers::upload(ctx, "trainable", &vec![1u32; v])?;
    let inputs = [&params, &o.values_buf, &o.grads_buf, &m1, &m2];
    let group = adam.bind(ctx, inputs, &trainable, &o.lists);
    let gpu = times(repeats, || {
        submit(ctx, |e| adam.encode(e, &group, &o.lists, None))
    })?;
    let mut values = o.t.device.clone();
    let n = values.len();
    let (mut m1, mut m2) = (vec![0.0; n], vec![0.0; n]);
    let every = vec![1u32; v];
    let twin = times(repeats, || {
        let mut grads = o.grads.clone(); // the twin clears what it reads
        adam_cpu(&p, &mut values, &mut grads, &mut m1, &mut m2, &every);
        Ok(())
    })?;
    Ok(pair_rows(
        ctx,
        &format!("geometry Adam, {v}-voxel grid"),
        (n as u64, "parameters"),
        gpu,
        twin,
    ))
}

/// Trilinear splatting of random points into the tabletop grid.
pub fn splat(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let grid = tabletop_density(0.005, 1).params;
    let mut rng = Rng::new(5);
    let (lo, hi) = (grid.min(), grid.max());
    let points: Vec<SplatPoint> = (0..200_000)
        .map(|_| SplatPoint {
            position: [
                rng.range(lo.x, hi.x),
                rng.range(lo.y, hi.y),
                rng.range(lo.z, hi.z),
            ],
            value: rng.range(-1.0, 1.0),
        })
        .collect();
    let splatter = Splatter::new(ctx, ctx.float_atomics)?;
    let gpu = times(repeats, || splatter.splat(ctx, &grid, &points))?;
    let twin = times(repeats, || Ok(splat_cpu(&grid, &points)))?;
    let name = format!("splat {} points (upload to read-back)", points.len());
    let serial = (twin, "CPU twin, 1 thread (sums in order)");
    Ok(rows_as(
        ctx,
        &name,
        (points.len() as u64, "points"),
        gpu,
        serial,
    ))
}

/// The geometry step's batch, its parameters and the fixture.
fn batch(n: usize) -> (Tabletop, GeometryParams, Vec<TrainRay>) {
    let t = tabletop();
    let rays = train_rays(&t.field.grid, n);
    let march = MarchSettings::for_voxel(t.field.grid.voxel_size);
    let weights = GeometryWeights {
        consistency: 0.01,
        distortion: 0.01,
        ..GeometryWeights::default()
    };
    let p = GeometryParams::new(t.field.grid, t.occ, &march, &weights, &rays);
    (t, p, rays)
}

/// The batch's buffers on the device, uploaded once: (params, field, rays, losses, occupancy)
/// and the trainable-cell mask.
fn batch_on_device(
    ctx: &GpuContext,
    (t, p, rays): &(Tabletop, GeometryParams, Vec<TrainRay>),
) -> Result<([wgpu::Buffer; 5], wgpu::Buffer), FieldError> {
    let losses = rays.len() as u64 * std::mem::size_of::<RayLoss>() as u64;
    Ok((
        [
            buffers::uniform(ctx, "geometry params", p),
            buffers::upload(ctx, "field", &t.device)?,
            buffers::upload(ctx, "train rays", rays)?,
            buffers::output(ctx, "ray losses", losses)?,
            buffers::upload(ctx, "occupancy", &t.occupancy)?,
        ],
        buffers::upload(ctx, "trainable cells", &all_trainable(&t.occ))?,
    ))
}

/// The order of an 8,192-ray batch (live rays first).
pub fn live_rays(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let b = batch(8192);
    let ([params, _, rays, _, occupancy], cells) = batch_on_device(ctx, &b)?;
    let kernel = LiveRays::new(ctx, b.2.len())?;
    let group = kernel.bind(ctx, [&params, &rays, &occupancy], &cells);
    let n = b.2.len() as u32;
    let gpu = times(repeats, || {
        submit(ctx, |e| kernel.encode(e, &group, n, None))
    })?;
    let (t, p, rays) = &b;
    let every = all_trainable(&t.occ);
    let twin = times(repeats, || Ok(live_rays_cpu(p, &t.occupancy, &every, rays)))?;
    let name = format!("live rays of {n} rays");
    Ok(pair_rows(ctx, &name, (n as u64, "rays"), gpu, twin))
}

/// The fused geometry step (its batch ordered first, then forward, losses and backward in
/// one pass) on an 8,192-ray batch.
pub fn geometry_step(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let b = batch(8192);
    let (inputs, cells) = batch_on_device(ctx, &b)?;
    let grads = buffers::zeroed(ctx, "grads", b.0.field.values.len() as u64 * 4)?;
    let step = GeometryStep::new(ctx, ctx.float_atomics, b.2.len())?;
    let groups = step.bind(ctx, inputs.each_ref(), &cells, &grads);
    let n = b.2.len() as u32;
    let gpu = times(repeats, || {
        submit(ctx, |e| step.encode(e, &groups, n, None))
    })?;
    let (t, p, rays) = &b;
    let twin = times(repeats, || {
        Ok(geometry_step_cpu(&t.field, p, &t.occupancy, rays))
    })?;
    let name = format!("geometry step, {n} rays");
    Ok(pair_rows(ctx, &name, (n as u64, "rays"), gpu, twin))
}

/// The contrastive feature step: 768 pairs (the fit's 256 per level), 8 channels per level.
pub fn feature_step(ctx: &GpuContext, repeats: usize) -> Result<Vec<BenchRow>, FieldError> {
    let t = tabletop();
    let grid = t.field.grid;
    let features = FeatureField::random(grid, 8, 6);
    let ends: Vec<(Vec3, Vec3)> = rays(&grid, 2 * 768, 7);
    let pairs: Vec<FeaturePair> = ends
        .chunks(2)
        .enumerate()
        .map(|(k, ab)| FeaturePair {
            origin_a: ab[0].0.to_array(),
            level: (k % 3) as u32,
            dir_a: ab[0].1.to_array(),
            positive: (k % 2) as u32,
            origin_b: ab[1].0.to_array(),
            _pad0: 0,
            dir_b: ab[1].1.to_array(),
            _pad1: 0,
        })
        .collect();
    let march = MarchSettings::for_voxel(grid.voxel_size);
    let p = FeatureParams::new(&features, t.occ, &march, 0.5, 1.0, pairs.len());
    let layout = FeatureStep::layout(ctx, &features, None)?;
    let step = FeatureStep::new(ctx, ctx.float_atomics, features.dim, layout)?;
    let density = &t.field.values[..grid.voxel_count()];
    let v = grid.voxel_count();
    let n = pairs.len() as u32;
    let params = buffers::uniform(ctx, "feature params", &p.split(&layout));
    let density_buf = buffers::upload(ctx, "density", density)?;
    let pairs_buf = buffers::upload(ctx, "pairs", &pairs)?;
    let occupancy = buffers::upload(ctx, "occupancy", &t.occupancy)?;
    let on_device = SplitBuffer::upload(ctx, "features", layout, &features.values)?;
    // every voxel trainable (a fit), then selective finetuning's mask: frozen voxels' splats
    // are skipped
    let all = vec![1; v];
    let ninth = super::middle_ninth_trainable(&grid);
    let mut rows = Vec::new();
    for (what, trainable) in [("", &all), (", 12% of voxels trainable", &ninth)] {
        let losses = buffers::output(ctx, "pair losses", pairs.len() as u64 * 4)?;
        let touched = buffers::upload(ctx, "touched", &touched_flags(trainable))?;
        let inputs = [
            &params,
            &density_buf,
            &pairs_buf,
            &occupancy,
            &losses,
            &touched,
        ];
        let list = TouchedList::new(ctx, v)?;
        let grads = SplitBuffer::zeroed(ctx, "feature grads", layout)?;
        let groups = step.bind_step(ctx, inputs, &list, &on_device, &grads);
        let gpu = times(repeats, || {
            submit(ctx, |e| {
                list.clear(e);
                step.encode(e, &groups, n, None)
            })
        })?;
        let twin = times(repeats, || {
            Ok(feature_step_cpu_masked(
                density,
                &features,
                &p,
                &t.occupancy,
                &pairs,
                trainable,
            ))
        })?;
        let name = format!("feature step, {n} pairs{what}");
        rows.extend(pair_rows(ctx, &name, (n as u64, "pairs"), gpu, twin));
    }
    Ok(rows)
}
