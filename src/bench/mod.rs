//! Throughput benchmarks shared by `cargo bench` and `ingrid-gpu bench`: each times real work
//! (GPU passes by timestamp queries, CPU twins by wall clock) and reports items per second.

use std::path::Path;
use std::time::Instant;

use glam::Vec3;
use serde::Serialize;

use crate::base::camera::RigSettings;
use crate::field::kernels::raymarch::{MarchSettings, RayMarcher, raymarch_cpu};
use crate::field::{DenseGrid, GpuRay, GridParams};
use crate::gpu::GpuContext;
use crate::gpu::timing::GpuTimer;
use crate::rng::Rng;
use crate::world::Scene;
use crate::world::render::Renderer;

mod fit_step;
mod kernels;
mod stages;

/// Moved to the simulator (`world::oracle`); this path keeps working.
pub use crate::world::oracle::{OracleSweep, oracle_sweep};
pub use fit_step::fit_step;
pub use kernels::{
    active_cells, adam, feature_step, geometry_step, live_rays, occupancy, splat, tv,
};
pub use stages::{robot, sweep, tree, update};

/// Why a stage benchmark could not run: the stage's own error.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Scene(#[from] crate::world::scene::SceneError),
    #[error(transparent)]
    Cluster(#[from] crate::cluster::ClusterError),
    #[error(transparent)]
    Field(#[from] crate::field::FieldError),
    #[error(transparent)]
    Identify(#[from] crate::identify::IdentifyError),
    #[error(transparent)]
    Oracle(#[from] crate::world::oracle::OracleError),
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub name: String,
    pub device: String,
    pub items: u64,
    pub unit: &'static str,
    /// Median over repeats.
    pub seconds: f64,
    pub per_second: f64,
}

impl BenchRow {
    fn new(name: &str, device: &str, items: u64, unit: &'static str, mut times: Vec<f64>) -> Self {
        times.sort_by(f64::total_cmp);
        let seconds = times[times.len() / 2];
        Self {
            name: name.into(),
            device: device.into(),
            items,
            unit,
            seconds,
            per_second: items as f64 / seconds,
        }
    }

    /// A GPU row and its twin's as a Markdown table, with the GPU / twin throughput ratio
    /// (what the per-kernel benches print).
    pub fn table_with_ratio(gpu_and_twin: &[BenchRow]) -> String {
        let mut out = String::from(
            "| benchmark | device | work | median | throughput |\n|---|---|---|---|---|\n",
        );
        for row in gpu_and_twin {
            out += &format!("{}\n", row.markdown());
        }
        if let [gpu, twin, ..] = gpu_and_twin {
            out += &format!(
                "GPU / CPU-twin speed ratio: {:.2}\n",
                gpu.per_second / twin.per_second
            );
        }
        out
    }

    pub fn markdown(&self) -> String {
        let (scale, prefix) = match self.per_second {
            r if r >= 1e6 => (1e-6, "M"),
            r if r >= 1e3 => (1e-3, "k"),
            _ => (1.0, ""),
        };
        format!(
            "| {} | {} | {} {} | {:.2} ms | {:.1} {prefix}{}/s |",
            self.name,
            self.device,
            self.items,
            self.unit,
            self.seconds * 1e3,
            self.per_second * scale,
            self.unit
        )
    }
}

/// Selective finetuning's mask as the benches take it: the middle third of `grid` along x
/// and y trainable (about 12% of the voxels; the built-in scenes' interactions train 40,000-
/// 130,000 of 745,000), 1 per trainable voxel.
pub fn middle_ninth_trainable(grid: &GridParams) -> Vec<u32> {
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let middle = |i: usize, n: usize| (n / 3..n - n / 3).contains(&i);
    (0..grid.voxel_count())
        .map(|v| (middle(v % nx, nx) && middle((v / nx) % ny, ny)) as u32)
        .collect()
}

/// A tabletop-like density grid over the default workspace at `voxel` metres: dense blobs
/// resting on the table in empty air, like a trained field.
pub fn tabletop_density(voxel: f32, seed: u64) -> DenseGrid {
    let params = GridParams::covering(
        Vec3::new(-0.25, -0.3, 0.0),
        Vec3::new(0.25, 0.3, 0.3),
        voxel,
    );
    let mut rng = Rng::new(seed);
    let blobs: Vec<(Vec3, f32)> = (0..8)
        .map(|_| {
            let r = rng.range(0.02, 0.06);
            (
                Vec3::new(rng.range(-0.15, 0.15), rng.range(-0.2, 0.2), r),
                r,
            )
        })
        .collect();
    let mut grid = DenseGrid::filled(params, 1, -10.0);
    let [nx, ny, nz] = params.dims;
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let p = params.min() + Vec3::new(x as f32, y as f32, z as f32) * voxel;
                if blobs.iter().any(|(c, r)| p.distance(*c) < *r) {
                    grid.data[params.index(x, y, z)] = 6.0;
                }
            }
        }
    }
    grid
}

/// All pixel rays of training views of the default rig at `size` x `size`.
pub fn camera_rays(size: u32, views: usize) -> Vec<GpuRay> {
    let rig = RigSettings {
        size,
        ..RigSettings::around(Vec3::new(-0.25, -0.3, 0.0), Vec3::new(0.25, 0.3, 0.3))
    };
    let mut rays = Vec::new();
    for camera in rig.train_cameras().iter().take(views) {
        for y in 0..size {
            for x in 0..size {
                let (o, d) = camera.pixel_ray(x, y);
                rays.push(GpuRay::new(o, d));
            }
        }
    }
    rays
}

/// Ray marcher: GPU kernel against its CPU twin on the same grid and rays.
pub fn raymarch(
    ctx: &GpuContext,
    size: u32,
    views: usize,
    repeats: usize,
) -> Result<Vec<BenchRow>, crate::field::FieldError> {
    let density = tabletop_density(0.005, 1);
    let rays = camera_rays(size, views);
    let settings = MarchSettings::for_voxel(density.params.voxel_size);
    let marcher = RayMarcher::new(ctx)?;
    let job = marcher.prepare(ctx, &density, None, &rays, &settings)?;
    let mut gpu_times = Vec::new();
    for run in 0..=repeats {
        let mut timer = GpuTimer::new(ctx, 1);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let start = Instant::now();
        marcher.encode(
            &mut encoder,
            &job,
            timer.as_mut().and_then(|t| t.next_pass()),
        );
        if let Some(t) = &timer {
            t.resolve(&mut encoder);
        }
        ctx.queue.submit([encoder.finish()]);
        ctx.wait()?;
        let wall = start.elapsed().as_secs_f64();
        let secs = match &timer {
            Some(t) => t.read_seconds(ctx)?[0],
            None => wall,
        };
        if run > 0 {
            gpu_times.push(secs); // run 0 warms caches and pipelines
        }
    }
    let samples: u64 = marcher
        .read(ctx, &job)?
        .results
        .iter()
        .map(|r| r.samples as u64)
        .sum();
    let mut cpu_times = Vec::new();
    for _ in 0..repeats.clamp(1, 3) {
        let start = Instant::now();
        let out = raymarch_cpu(&density, None, &rays, &settings)?;
        cpu_times.push(start.elapsed().as_secs_f64());
        std::hint::black_box(out);
    }
    let device = ctx.summary.name.clone();
    let threads = format!("CPU twin, rayon x{}", rayon::current_num_threads());
    let [nx, ny, nz] = density.params.dims;
    let name = format!("raymarch {} rays, {nx}x{ny}x{nz} grid", rays.len());
    Ok(vec![
        BenchRow::new(&name, &device, samples, "samples", gpu_times),
        BenchRow::new(&name, &threads, samples, "samples", cpu_times),
    ])
}

/// Visibility kernel: GPU against its CPU twin on the tabletop grid and camera rays, by wall
/// clock (the kernel's `run`: upload, occupancy rebuild, one dispatch per ray chunk, readback).
pub fn visibility(
    ctx: &GpuContext,
    size: u32,
    views: usize,
    repeats: usize,
) -> Result<Vec<BenchRow>, crate::field::FieldError> {
    use crate::visibility::{VisibilityKernel, visibility_cpu};
    use std::sync::atomic::AtomicU32;
    let density = tabletop_density(0.005, 1);
    let rays = camera_rays(size, views);
    let settings = MarchSettings::for_voxel(density.params.voxel_size);
    let kernel = VisibilityKernel::new(ctx)?;
    let mut gpu_times = Vec::new();
    for run in 0..=repeats {
        let start = Instant::now();
        let out = kernel.run(ctx, &density, &rays, &settings, &mut |_, _| {})?;
        if run > 0 {
            gpu_times.push(start.elapsed().as_secs_f64()); // run 0 warms the pipelines
        }
        std::hint::black_box(out);
    }
    let mut cpu_times = Vec::new();
    for _ in 0..repeats.clamp(1, 3) {
        let acc: Vec<AtomicU32> = (0..density.params.voxel_count())
            .map(|_| AtomicU32::new(0))
            .collect();
        let start = Instant::now();
        visibility_cpu(&density, &rays, &settings, &acc);
        cpu_times.push(start.elapsed().as_secs_f64());
        std::hint::black_box(acc);
    }
    let device = ctx.summary.name.clone();
    let threads = format!("CPU twin, rayon x{}", rayon::current_num_threads());
    let [nx, ny, nz] = density.params.dims;
    let name = format!("visibility {} rays, {nx}x{ny}x{nz} grid", rays.len());
    let n = rays.len() as u64;
    Ok(vec![
        BenchRow::new(&name, &device, n, "rays", gpu_times),
        BenchRow::new(&name, &threads, n, "rays", cpu_times),
    ])
}

/// The ground-truth renderer (CPU BVH) on a built-in scene.
pub fn render(
    scene_path: &Path,
    size: u32,
    views: usize,
    repeats: usize,
) -> Result<BenchRow, crate::world::scene::SceneError> {
    let scene = Scene::load(scene_path)?;
    let renderer = Renderer::new(&scene);
    let (lo, hi) = scene.workspace();
    let rig = RigSettings {
        size,
        ..RigSettings::around(lo, hi)
    };
    let cameras: Vec<_> = rig.train_cameras().into_iter().take(views).collect();
    let mut times = Vec::new();
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        for c in &cameras {
            std::hint::black_box(renderer.render(c));
        }
        times.push(start.elapsed().as_secs_f64());
    }
    let name = format!(
        "render {} ({} tris), {size}^2 x {views} views",
        scene.file.name,
        renderer.triangle_count()
    );
    let device = format!("CPU BVH, rayon x{}", rayon::current_num_threads());
    Ok(BenchRow::new(
        &name,
        &device,
        (size * size) as u64 * views as u64,
        "rays",
        times,
    ))
}
