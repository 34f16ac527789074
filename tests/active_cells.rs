//! `shaders/active_cells.wgsl` (the occupied and active cell lists, their dispatch sizes, the
//! trainable cells) against its CPU twin.

mod common;

use common::cells::*;
use glam::Vec3;
use ingrid::field::GridParams;
use ingrid::field::kernels::active_cells::{active_cells_cpu, all_trainable, trainable_cells};
use ingrid::field::kernels::occupancy::OccupancyParams;
use ingrid::rng::Rng;

#[test]
fn cell_lists_match_cpu_twin_and_size_their_dispatch() {
    let ctx = common::gpu();
    let mut rng = Rng::new(4);
    let (_, occ, occupancy) = case(&mut rng);
    let [occupied, active] = active_cells_cpu(&occ, &occupancy, &all_trainable(&occ));
    assert!(!occupied.is_empty() && active.len() > occupied.len());
    assert!(
        active.len() < occ.cell_count(),
        "{} of {}",
        active.len(),
        occ.cell_count()
    );
    // read_back also checks each list's indirect dispatch against its length
    let [mut gpu_occupied, mut gpu_active] = lists_on_device(&ctx, &occ, &occupancy)
        .read_back(&ctx)
        .unwrap();
    gpu_occupied.sort_unstable();
    gpu_active.sort_unstable();
    let sorted = |mut v: Vec<u32>| {
        v.sort_unstable();
        v
    };
    assert_eq!(gpu_occupied, sorted(occupied));
    assert_eq!(gpu_active, sorted(active));
    // no occupied cell: both lists empty, dispatches of zero workgroups
    let none = vec![0; occ.cell_count()];
    let [a, b] = lists_on_device(&ctx, &occ, &none).read_back(&ctx).unwrap();
    assert!(a.is_empty() && b.is_empty());
}

#[test]
fn trainable_cells_mark_the_cells_that_hold_a_trainable_voxel_and_their_neighbours() {
    use ingrid::gpu::constants::{CELL_HOLDS_TRAINABLE as HOLDS, CELL_NEAR_TRAINABLE as NEAR};
    // 20 x 12 x 8 voxels in cells of 4: 5 x 3 x 2 cells; one trainable voxel, (9, 0, 5), in
    // cell (2, 0, 1)
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.095, 0.055, 0.035), 0.005);
    let occ = OccupancyParams::for_grid(&grid, 4);
    assert_eq!((grid.dims, occ.dims), ([20, 12, 8], [5, 3, 2]));
    let mut trainable = vec![0; grid.voxel_count()];
    trainable[grid.index(9, 0, 5)] = 1;
    let cells = trainable_cells(&grid, &occ, &trainable);
    for z in 0..2u32 {
        for y in 0..3u32 {
            for x in 0..5u32 {
                let expect = match (x, y, z) {
                    (2, 0, 1) => HOLDS | NEAR,
                    (1..=3, 0..=1, _) => NEAR,
                    _ => 0,
                };
                let c = occ.cell_index(glam::UVec3::new(x, y, z));
                assert_eq!(cells[c], expect, "cell ({x}, {y}, {z})");
            }
        }
    }
    assert!(all_trainable(&occ).iter().all(|&c| c == HOLDS | NEAR));
}

#[test]
fn cell_lists_keep_to_the_cells_that_hold_a_trainable_voxel() {
    let ctx = common::gpu();
    let mut rng = Rng::new(6);
    let (grid, occ, occupancy) = case(&mut rng);
    let trainable: Vec<u32> = (0..grid.voxel_count())
        .map(|_| (rng.below(300) == 0) as u32)
        .collect();
    let cells = trainable_cells(&grid, &occ, &trainable);
    let [occupied, active] = active_cells_cpu(&occ, &occupancy, &cells);
    let [_, every] = active_cells_cpu(&occ, &occupancy, &all_trainable(&occ));
    assert!(
        !occupied.is_empty() && active.len() * 2 < every.len(),
        "{} of {} active cells",
        active.len(),
        every.len()
    );
    let [mut gpu_occupied, mut gpu_active] = masked_lists_on_device(&ctx, &occ, &occupancy, &cells)
        .read_back(&ctx)
        .unwrap();
    gpu_occupied.sort_unstable();
    gpu_active.sort_unstable();
    assert_eq!(gpu_occupied, occupied);
    assert_eq!(gpu_active, active);
}
