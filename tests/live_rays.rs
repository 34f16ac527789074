//! live_rays (the order of a batch for the geometry step, both passes) against its CPU twin on
//! random rays, some of which miss the grid: the same live rays, the same first occupied sample
//! and count of occupied positions of every ray, the same buckets in the same order, with every
//! cell trainable and with a partial trainable mask.

mod common;

use common::train_rays::{random_rays, small_grid, two_thirds_occupied};
use glam::Vec3;
use ingrid::field::kernels::active_cells::{all_trainable, trainable_cells};
use ingrid::field::kernels::geometry_step::{GeometryParams, GeometryWeights};
use ingrid::field::kernels::lattice::Lattice;
use ingrid::field::kernels::live_rays::{LiveRays, live_rays_cpu, ray_bucket};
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
        assert_eq!(gpu.samples, twin.samples, "{what}: occupied positions");
        // the order sorts something: live rays of many lengths, the longest first
        let buckets: Vec<u32> = twin
            .order
            .iter()
            .map(|&i| ray_bucket(twin.samples[i as usize]))
            .collect();
        let mut lengths = buckets[..twin.live].to_vec();
        lengths.dedup();
        assert!(
            lengths.len() >= 5,
            "{what}: {} lengths of live rays",
            lengths.len()
        );
        assert!(buckets.is_sorted(), "{what}: the twin's order is by bucket");
        let longest = twin.samples[twin.order[0] as usize];
        assert_eq!(
            longest,
            *twin.samples.iter().max().unwrap(),
            "{what}: longest first"
        );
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

/// The twin's count of occupied positions, a cell at a time, equals testing every lattice index
/// from the ray's first occupied one, on random rays over a random occupancy.
#[test]
fn samples_count_every_occupied_position() {
    let mut rng = Rng::new(5);
    let grid = small_grid();
    let rays = random_rays(&mut rng, grid, 600);
    let (occ, occupancy) = two_thirds_occupied(&mut rng, &grid);
    let settings = MarchSettings::for_voxel(grid.voxel_size);
    let p = GeometryParams::new(grid, occ, &settings, &GeometryWeights::default(), &rays);
    let twin = live_rays_cpu(&p, &occupancy, &all_trainable(&occ), &rays);
    for (i, ray) in rays.iter().enumerate() {
        let walk = Lattice::for_ray(
            &grid,
            (Vec3::from(ray.origin), Vec3::from(ray.dir)),
            (ray.t_min, ray.t_max),
            p.step,
            p.max_samples,
        );
        let every = (twin.first[i]..walk.count)
            .filter(|&k| occupancy[occ.cell_of(&grid, walk.point(k))] != 0)
            .count() as u32;
        assert_eq!(twin.samples[i], every, "ray {i}");
    }
    assert!(twin.samples.iter().filter(|&&n| n > 10).count() > 100);
}
