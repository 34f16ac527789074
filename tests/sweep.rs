//! `shaders/sweep.wgsl` against its CPU twin (`sweep_cpu`) on random scenes.

mod common;

use glam::Vec3;
use ingrid::field::GridParams;
use ingrid::gpu::harness::{Tolerance, compare};
use ingrid::rng::Rng;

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
