//! The CPU stages' and the sweep's benchmarks: clustering and the tree, the action sweep (GPU
//! and oracle), the robot's planning and the update.

use std::path::Path;
use std::time::Instant;

use glam::Vec3;

use super::{BenchError, BenchRow};
use crate::base::camera::RigSettings;
use crate::gpu::GpuContext;
use crate::rng::Rng;
use crate::world::Scene;

/// Clustering (all three levels) and tree building on oracle points of `scene`, at voxel sizes
/// that give about `target` points each: one row for clustering, one for the tree, per size.
pub fn tree(scene: &Path, targets: &[usize]) -> Result<Vec<BenchRow>, BenchError> {
    use crate::cluster::{ClusterSettings, cluster_points};
    use crate::tree::{TreeSettings, build_tree};
    use crate::world::oracle::oracle_points;
    let scene = Scene::load(scene)?;
    let base = oracle_points(&scene, 0.005, 8, 0.05, 0).0.positions.len() as f32;
    let mut rows = Vec::new();
    for &target in targets {
        // surface points scale with 1 / voxel^2
        let voxel = 0.005 * (base / target as f32).sqrt();
        let (points, _) = oracle_points(&scene, voxel, 8, 0.05, 0);
        let n = points.positions.len() as u64;
        let start = Instant::now();
        let levels = cluster_points(&points, &ClusterSettings::default())?;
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

/// The action sweep over every target of a scene's oracle tree, on the GPU and on the CPU
/// twin: actions/s (feasible actions scored per second of rendering) and the wall time.
pub fn sweep(ctx: &GpuContext, scene: &Path, repeats: usize) -> Result<Vec<BenchRow>, BenchError> {
    use crate::action::{ActionSettings, plan_actions};
    let o = crate::world::oracle::oracle_sweep(scene, 2)?;
    let s = ActionSettings::default();
    let ws = o.scene.workspace();
    let name = o.scene.file.name.clone();
    let mut rows = Vec::new();
    for gpu in [true, false] {
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..repeats.max(1) {
            let plan = plan_actions(gpu.then_some(ctx), &o.sweep, &o.tree, ws, &s)?;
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
pub fn update(repeats: usize) -> Result<Vec<BenchRow>, BenchError> {
    use crate::cluster::{ClusterSettings, cluster_points};
    use crate::identify::chamfer::ObservedView;
    use crate::identify::{Executed, IdentifySettings, identify};
    use crate::tree::{TreeSettings, build::build_tree};
    use crate::world::oracle::oracle_points;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/touching_blocks.json");
    let scene = Scene::load(&path)?;
    let (points, ids) = oracle_points(&scene, 0.005, 8, 0.05, 1);
    let levels = cluster_points(&points, &ClusterSettings::default())?;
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
            )?;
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
