//! live_rays (the order of a batch for the geometry step) against its CPU twin on random
//! rays, some of which miss the grid: the same live rays, the same first occupied sample of
//! every ray, with every cell trainable and with a partial trainable mask.

mod common;

use common::train_rays::{random_rays, small_grid, two_thirds_occupied};
use ingrid::field::kernels::active_cells::{all_trainable, trainable_cells};
use ingrid::field::kernels::geometry_step::{GeometryParams, GeometryWeights};
use ingrid::field::kernels::live_rays::{LiveRays, live_rays_cpu};
use ingrid::field::kernels::raymarch::MarchSettings;
use ingrid::rng::Rng;

#[test]
fn kernel_matches_cpu_twin() {
    let ctx = common::gpu();
    let mut rng = Rng::new(21);
    let grid = small_grid();
    let mut rays = random_rays(&mut rng, grid, 1800);
    for k in 0..200 {
        let mut r = rays[k * 3];
        r.dir = r.dir.map(|d| -d); // pointing away: misses the grid, a dead ray
        rays.insert(k * 9, r);
    }
    let (occ, occupancy) = two_thirds_occupied(&mut rng, &grid);
    let settings = MarchSettings::for_voxel(grid.voxel_size);
    let p = GeometryParams::new(grid, occ, &settings, &GeometryWeights::default(), &rays);
    let v = grid.voxel_count();
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let block: Vec<u32> = (0..v)
        .map(|i| (i % nx < 4 && (i / nx) % ny < 4) as u32)
        .collect();
    let kernel = LiveRays::new(&ctx, rays.len()).unwrap();
    let mut lives = Vec::new();
    for (what, cells) in [
        ("every cell trainable", all_trainable(&occ)),
        (
            "a partial trainable mask",
            trainable_cells(&grid, &occ, &block),
        ),
    ] {
        let twin = live_rays_cpu(&p, &occupancy, &cells, &rays);
        let gpu = kernel.run(&ctx, &p, [&occupancy, &cells], &rays).unwrap();
        assert_eq!(gpu.live, twin.live, "{what}: live rays");
        assert_eq!(gpu.order, twin.order, "{what}: order");
        assert_eq!(gpu.first, twin.first, "{what}: first occupied samples");
        let dead = rays.len() - twin.live;
        assert!(
            twin.live > 100 && dead >= 200,
            "{what}: {} live, {dead} dead",
            twin.live
        );
        lives.push(twin.live);
    }
    assert!(lives[1] < lives[0], "the mask kills rays: {lives:?}");
    let too_many = vec![rays[0]; rays.len() + 1];
    assert!(
        kernel
            .run(&ctx, &p, [&occupancy, &all_trainable(&occ)], &too_many)
            .is_err()
    );
}
