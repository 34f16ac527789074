//! Throughput benchmarks shared by `cargo bench` and `ingrid-gpu bench`: each times real work
//! (GPU passes by timestamp queries, CPU twins by wall clock) and reports items per second.

use std::path::Path;
use std::time::Instant;

use glam::Vec3;
use serde::Serialize;

use crate::field::raymarch::{MarchSettings, RayMarcher, raymarch_cpu};
use crate::field::{DenseGrid, GpuRay, GridParams};
use crate::gpu::GpuContext;
use crate::gpu::timing::GpuTimer;
use crate::rng::Rng;
use crate::world::Scene;
use crate::world::camera::RigSettings;
use crate::world::render::Renderer;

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

/// Training steps on a dataset's rays, in three phases: geometry only (after `warm_up` untimed
/// steps), then with the contrastive feature step, then with features and only the middle
/// ninth of the voxels trainable (selective finetuning's masked step). Each phase gives the
/// GPU passes by timestamps and the wall clock of a whole step (encode, submit, wait for
/// completion); then the CPU twins of one step with features, by wall clock, and what the
/// rays' lattice walk does (`MarchCounters`).
pub fn fit_step(
    ctx: &GpuContext,
    data: &crate::data::Dataset,
    settings: crate::field::fit::FitSettings,
    warm_up: u32,
    steps: u32,
) -> Result<(Vec<BenchRow>, crate::field::geometry_step::MarchCounters), crate::field::fit::FitError>
{
    use crate::field::fit::{FitError, Fitter};
    use crate::field::training_rays::TrainingRays;

    let steps = steps.max(1);
    let rays = TrainingRays::from_dataset(data)?;
    // Consistency from the first step; features from the second phase, so that every pass of
    // the default fit's last quarter is timed.
    const FEATURE_WARM_UP: u32 = 4;
    let geometry_steps = warm_up + steps;
    let mut settings = settings;
    settings.consistency_start_fraction = 0.0;
    settings.iters = 2 * geometry_steps;
    settings.features.start_fraction = 0.5;
    let mut fitter = Fitter::for_dataset(ctx, data, &rays, settings)?;
    let device = ctx.summary.name.clone();
    let n = settings.rays_per_step as u64;
    let mut rows = Vec::new();
    let phase = |fitter: &mut Fitter,
                 label: &str,
                 warm_up: u32,
                 names: &[&str]|
     -> Result<Vec<BenchRow>, FitError> {
        let mut passes = vec![Vec::new(); names.len()];
        let mut wall = Vec::new();
        for i in 0..warm_up + steps {
            let mut timer = GpuTimer::new(ctx, 7);
            let start = Instant::now();
            fitter.step(&rays, timer.as_mut());
            ctx.wait()?;
            let seconds = start.elapsed().as_secs_f64();
            fitter.last_losses()?;
            if i < warm_up {
                continue;
            }
            wall.push(seconds);
            if let Some(t) = &timer {
                let s = t.read_seconds(ctx)?;
                // passes: geometry step, TV, Adam, then the feature step and its Adam
                for (k, times) in passes.iter_mut().enumerate() {
                    times.push(s.get(k).copied().unwrap_or(0.0));
                }
            }
        }
        let mut out: Vec<BenchRow> = names
            .iter()
            .zip(&passes)
            .filter(|(_, t)| !t.is_empty())
            .map(|(name, t)| {
                BenchRow::new(
                    &format!("fit step ({label}): {name}"),
                    &device,
                    n,
                    "rays",
                    t.clone(),
                )
            })
            .collect();
        if passes.iter().all(|t| !t.is_empty()) {
            let total = (0..steps as usize)
                .map(|i| passes.iter().map(|t| t[i]).sum())
                .collect();
            out.push(BenchRow::new(
                &format!("fit step ({label}): all passes, timestamps"),
                &device,
                n,
                "rays",
                total,
            ));
        }
        out.push(BenchRow::new(
            &format!("fit step ({label}): wall clock, submit to completion"),
            &device,
            n,
            "rays",
            wall,
        ));
        Ok(out)
    };
    let geometry = ["forward+backward (fused)", "total variation", "Adam"];
    rows.extend(phase(&mut fitter, "geometry", warm_up, &geometry)?);
    let features = [
        geometry[0],
        geometry[1],
        geometry[2],
        "contrastive step (768 pairs)",
        "feature Adam",
    ];
    rows.extend(phase(
        &mut fitter,
        "with features",
        FEATURE_WARM_UP,
        &features,
    )?);
    // Selective finetuning trains a few percent of the voxels (40,000-130,000 of 745,000 after
    // the built-in scenes' interactions): here the middle third of the grid along x and y.
    let grid = fitter.grid();
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let middle = |i: usize, n: usize| (n / 3..n - n / 3).contains(&i);
    let trainable: Vec<u32> = (0..grid.voxel_count())
        .map(|v| (middle(v % nx, nx) && middle((v / nx) % ny, ny)) as u32)
        .collect();
    fitter.set_trainable(&trainable)?;
    let share = 100.0 * trainable.iter().sum::<u32>() as f64 / trainable.len() as f64;
    let label = format!("selective finetuning, {share:.0}% of voxels trainable");
    rows.extend(phase(&mut fitter, &label, FEATURE_WARM_UP, &features)?);
    let (twin, counters) = twin_step(&fitter, &rays, &settings)?;
    rows.push(twin);
    Ok((rows, counters))
}

/// The CPU twins of one training step with features, on the trained field and a fresh batch
/// (the median of three runs: the first pays for touching fresh buffers), and the lattice
/// counters of that batch.
fn twin_step(
    fitter: &crate::field::fit::Fitter,
    rays: &crate::field::training_rays::TrainingRays,
    settings: &crate::field::fit::FitSettings,
) -> Result<(BenchRow, crate::field::geometry_step::MarchCounters), crate::field::fit::FitError> {
    use crate::field::adam::{
        AdamBlocksParams, AdamParams, AdamSettings, adam_blocks_cpu, adam_cpu,
    };
    use crate::field::feature_step::{FeatureParams, feature_step_cpu_into};
    use crate::field::geometry_step::{GeometryParams, geometry_step_cpu, march_counters};
    use crate::field::tv::{TvParams, tv_grad_cpu};

    let n = settings.rays_per_step as usize;
    let mut field = fitter.field()?;
    let mut rng = Rng::new(9);
    let mut batch = Vec::new();
    rays.sample_batch(&mut rng, n, settings.labelled_fraction, &mut batch);
    let weights = settings.weights(settings.iters);
    let (occ, occupancy) = fitter.occupancy()?;
    let p = GeometryParams::new(field.grid, occ, &settings.march(), &weights, &batch);
    let counters = march_counters(&field, &p, &occupancy, &batch);
    let v = field.grid.voxel_count();
    let (mut m1, mut m2) = (vec![0.0; field.values.len()], vec![0.0; field.values.len()]);
    let trainable = vec![1u32; v];
    let mut features = fitter.features()?;
    let mut pairs = Vec::new();
    rays.sample_pairs(&mut rng, settings.features.pairs_per_level, &mut pairs);
    let (mut f1, mut f2) = match &features {
        Some(f) => (vec![0.0; f.values.len()], vec![0.0; f.values.len()]),
        None => (Vec::new(), Vec::new()),
    };
    // persistent, as on the device: the feature Adam resets what the step wrote
    let mut feature_grads = vec![0.0; f1.len()];
    let mut feature_touched = vec![0u32; v];
    let mut cpu = Vec::new();
    for _ in 0..3 {
        let start = Instant::now();
        if let Some(f) = features.as_mut() {
            let fs = settings.features;
            let fp =
                FeatureParams::new(f, occ, &settings.march(), fs.margin, fs.weight, pairs.len());
            let (grads, touched) = (&mut feature_grads, &mut feature_touched);
            feature_step_cpu_into(&field.values, f, &fp, &occupancy, &pairs, grads, touched);
            let blocks =
                AdamBlocksParams::new(&AdamSettings::default(), 1, 0, v, f.values.len() / v);
            adam_blocks_cpu(&blocks, &mut f.values, grads, &mut f1, &mut f2, touched);
        }
        let (_, mut grads) = geometry_step_cpu(&field, &p, &occupancy, &batch);
        let tv = TvParams::new(&field.grid, occ, settings.w_tv);
        tv_grad_cpu(&tv, &field.values, &occupancy, &mut grads);
        let adam = AdamSettings::default();
        let adam = AdamParams::new(field.grid, occ, &adam, &adam, 1);
        let (values, m1, m2) = (&mut field.values, &mut m1, &mut m2);
        adam_cpu(&adam, values, &mut grads, m1, m2, &trainable);
        cpu.push(start.elapsed().as_secs_f64());
    }
    let threads = format!("CPU twins, rayon x{}", rayon::current_num_threads());
    let name = "fit step (with features): all passes, wall clock";
    Ok((
        BenchRow::new(name, &threads, n as u64, "rays", cpu),
        counters,
    ))
}

/// Clustering (all three levels) and tree building on oracle points of `scene`, at voxel sizes
/// that give about `target` points each: one row for clustering, one for the tree, per size.
pub fn tree(scene: &Path, targets: &[usize]) -> Result<Vec<BenchRow>, String> {
    use crate::cluster::{ClusterSettings, cluster_points};
    use crate::tree::{TreeSettings, build_tree};
    use crate::world::oracle::oracle_points;
    let scene = Scene::load(scene).map_err(|e| e.to_string())?;
    let base = oracle_points(&scene, 0.005, 8, 0.05, 0).0.positions.len() as f32;
    let mut rows = Vec::new();
    for &target in targets {
        // surface points scale with 1 / voxel^2
        let voxel = 0.005 * (base / target as f32).sqrt();
        let (points, _) = oracle_points(&scene, voxel, 8, 0.05, 0);
        let n = points.positions.len() as u64;
        let start = Instant::now();
        let levels =
            cluster_points(&points, &ClusterSettings::default()).map_err(|e| e.to_string())?;
        let cluster_s = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let tree = build_tree(&points, &levels, &TreeSettings::default());
        let tree_s = start.elapsed().as_secs_f64();
        let name = |what: &str| {
            format!(
                "{what} ({} nodes, voxel {:.1} mm)",
                tree.nodes.len(),
                voxel * 1000.0
            )
        };
        rows.push(BenchRow::new(
            &name("HDBSCAN x 3 levels"),
            "CPU",
            n,
            "points",
            vec![cluster_s],
        ));
        rows.push(BenchRow::new(
            &name("tree building"),
            "CPU",
            n,
            "points",
            vec![tree_s],
        ));
    }
    Ok(rows)
}

/// A scene's oracle field and tree with the visibility of a 24-view training circle
/// (64 x 64): what `plan` would see after a perfect fit.
pub struct OracleSweep {
    pub scene: Scene,
    pub sweep: crate::action::SweepScene,
    pub tree: crate::tree::Tree,
    /// Ground-truth object id of each surface point.
    pub ids: Vec<u16>,
}

pub fn oracle_sweep(scene: &Path, cell_voxels: u32) -> Result<OracleSweep, String> {
    use crate::cluster::{ClusterSettings, cluster_points};
    use crate::tree::{TreeSettings, build_tree};
    use crate::visibility::{mask_to_objects, visibility_cpu};
    use crate::world::oracle::{oracle_field, oracle_points};
    use std::sync::atomic::AtomicU32;
    let scene = Scene::load(scene).map_err(|e| e.to_string())?;
    let voxel = 0.005;
    let field = oracle_field(&scene, voxel);
    let (ws_min, ws_max) = scene.workspace();
    let rig = RigSettings {
        size: 64,
        train_views: 24,
        ..RigSettings::around(ws_min, ws_max)
    };
    let rays: Vec<GpuRay> = rig
        .train_cameras()
        .iter()
        .flat_map(|c| (0..64 * 64).map(move |p| c.pixel_ray(p % 64, p / 64)))
        .map(|(o, d)| GpuRay::new(o, d))
        .collect();
    let march = MarchSettings::for_voxel(voxel);
    let acc: Vec<AtomicU32> = (0..field.grid.voxel_count())
        .map(|_| AtomicU32::new(0))
        .collect();
    visibility_cpu(&field.density_grid(), &rays, &march, &acc);
    let raw = acc
        .into_iter()
        .map(|a| f32::from_bits(a.into_inner()))
        .collect();
    let vis = mask_to_objects(&field, march.shift, 0.5, raw);
    let (points, ids) = oracle_points(&scene, voxel, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default()).map_err(|e| e.to_string())?;
    let tree = build_tree(&points, &levels, &TreeSettings::default());
    let sweep = crate::action::SweepScene::build(
        &field,
        march.shift,
        0.5,
        &vis,
        &points,
        &tree,
        cell_voxels,
    );
    Ok(OracleSweep {
        scene,
        sweep,
        tree,
        ids,
    })
}

/// The action sweep over every target of a scene's oracle tree, on the GPU and on the CPU
/// twin: actions/s (feasible actions scored per second of rendering) and the wall time.
pub fn sweep(ctx: &GpuContext, scene: &Path, repeats: usize) -> Result<Vec<BenchRow>, String> {
    use crate::action::{ActionSettings, plan_actions};
    let o = oracle_sweep(scene, 2)?;
    let s = ActionSettings::default();
    let ws = o.scene.workspace();
    let name = o.scene.file.name.clone();
    let mut rows = Vec::new();
    for gpu in [true, false] {
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..repeats.max(1) {
            let plan = plan_actions(gpu.then_some(ctx), &o.sweep, &o.tree, ws, &s)
                .map_err(|e| e.to_string())?;
            times.push(plan.render_seconds);
            last = Some(plan);
        }
        let plan = last.expect("one repeat");
        let what = format!(
            "action sweep {name}: {} targets x {} actions x {} views at {} px, {} feasible, {} pixels ({:.2} s with collisions)",
            plan.leaves.len(),
            s.actions_per_leaf(),
            s.views,
            s.view_size,
            plan.feasible_actions,
            plan.work_pixels,
            plan.seconds
        );
        let device = if gpu {
            ctx.summary.name.clone()
        } else {
            "CPU twin (rayon)".to_string()
        };
        rows.push(BenchRow::new(
            &what,
            &device,
            plan.feasible_actions as u64,
            "actions",
            times,
        ));
    }
    Ok(rows)
}

/// Panda IK solves/s on random reachable poses, and RRT-Connect planning time per query past
/// a 20 cm wall (`repeats` queries), both on the CPU.
pub fn robot(repeats: usize) -> Vec<BenchRow> {
    use crate::robot::collision::{Obstacles, arm_is_free};
    use crate::robot::default_base;
    use crate::robot::ik::{IkSettings, solve};
    use crate::robot::panda::{Joints, Q_MAX, Q_MIN, READY, tcp};
    use crate::robot::planner::{PlanSettings, plan};
    use glam::{DMat3, DMat4, DQuat, DVec3};
    let mut rng = Rng::new(5);
    let targets: Vec<DMat4> = (0..200)
        .map(|_| {
            let q: Joints =
                std::array::from_fn(|i| Q_MIN[i] + (Q_MAX[i] - Q_MIN[i]) * rng.f32() as f64);
            tcp(&q)
        })
        .collect();
    let start = Instant::now();
    let solved = targets
        .iter()
        .enumerate()
        .filter(|(k, t)| solve(t, &READY, &IkSettings::default(), *k as u64).is_ok())
        .count();
    let ik = BenchRow::new(
        &format!(
            "Panda IK (damped least squares, up to 12 seeds), {solved} of 200 random reachable poses solved"
        ),
        "CPU, 1 thread",
        200,
        "solves",
        vec![start.elapsed().as_secs_f64()],
    );
    let base = default_base();
    let wall: Vec<DVec3> = (-20..=20)
        .flat_map(|y| (0..=40).map(move |z| DVec3::new(0.0, y as f64 * 0.01, z as f64 * 0.005)))
        .collect();
    let obstacles = Obstacles::new(wall, 0.02);
    let down = |p: DVec3| {
        base.inverse()
            * DMat4::from_rotation_translation(
                DQuat::from_mat3(&DMat3::from_cols(DVec3::X, -DVec3::Y, -DVec3::Z)),
                p,
            )
    };
    let a = solve(
        &down(DVec3::new(-0.15, 0.0, 0.1)),
        &READY,
        &IkSettings::default(),
        1,
    )
    .ok();
    let b = a.and_then(|a| {
        solve(
            &down(DVec3::new(0.15, 0.0, 0.1)),
            &a,
            &IkSettings::default(),
            2,
        )
        .ok()
    });
    let mut times = Vec::new();
    if let (Some(a), Some(b)) = (a, b) {
        let free = |q: &Joints| arm_is_free(&base, q, &obstacles);
        for k in 0..repeats.max(1) {
            let t = Instant::now();
            let _ = plan(
                &a,
                &b,
                &free,
                &PlanSettings {
                    seed: k as u64,
                    ..Default::default()
                },
            );
            times.push(t.elapsed().as_secs_f64());
        }
    }
    let rrt = BenchRow::new(
        "RRT-Connect + shortcuts past a 20 cm wall (1,681 obstacle points, capsule checks every 0.02 rad)",
        "CPU, 1 thread",
        1,
        "queries",
        if times.is_empty() {
            vec![f64::NAN]
        } else {
            times
        },
    );
    vec![ik, rrt]
}

/// Identification (CPU) on oracle points of `touching_blocks` with the left block moved 15 cm,
/// from V synthetic new views at 128 px (finetuning's freeze is part of the fit step's Adam).
pub fn update(repeats: usize) -> Result<Vec<BenchRow>, String> {
    use crate::cluster::{ClusterSettings, cluster_points};
    use crate::identify::chamfer::ObservedView;
    use crate::identify::{Executed, IdentifySettings, identify};
    use crate::tree::{TreeSettings, build::build_tree};
    use crate::world::oracle::oracle_points;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/touching_blocks.json");
    let scene = Scene::load(&path).map_err(|e| e.to_string())?;
    let (points, ids) = oracle_points(&scene, 0.005, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default()).map_err(|e| e.to_string())?;
    let tree = build_tree(&points, &levels, &TreeSettings::default());
    let d = Vec3::new(0.0, -0.15, 0.0);
    let after: Vec<Vec3> = points
        .positions
        .iter()
        .zip(&ids)
        .map(|(&p, &id)| if id == 1 { p + d } else { p })
        .collect();
    let (lo, hi) = scene.workspace();
    let rig = RigSettings {
        size: 128,
        ..RigSettings::around(lo, hi)
    };
    let cameras = rig.train_cameras();
    let mut rows = Vec::new();
    for v in [2usize, 16] {
        let views: Vec<ObservedView> = (0..v)
            .map(|k| ObservedView::of_points(k, cameras[k * cameras.len() / v], &after))
            .collect();
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..repeats.max(1) {
            let start = Instant::now();
            let id = identify(
                &points,
                &tree,
                &views,
                &[Executed::moved_by(d)],
                &IdentifySettings::default(),
            )
            .map_err(|e| e.to_string())?;
            times.push(start.elapsed().as_secs_f64());
            last = Some(id);
        }
        let id = last.expect("one repeat");
        rows.push(BenchRow::new(
            &format!(
                "identify touching_blocks: {v} views at 128 px, {} split(s), {} instances",
                id.history.len() - 1,
                id.instances.len()
            ),
            "CPU",
            1,
            "identifications",
            times,
        ));
    }
    Ok(rows)
}
