//! Random grids with occupied cells, and their cell lists on the device, for the optimiser
//! kernels' tests (cell lists, TV, Adam).

use glam::Vec3;
use ingrid::field::GridParams;
use ingrid::field::kernels::active_cells::{CellLists, all_trainable};
use ingrid::field::kernels::occupancy::{OccupancyParams, unpack_cell};
use ingrid::gpu::GpuContext;
use ingrid::gpu::buffers;
use ingrid::rng::Rng;

/// A grid whose last cells along each axis are partial (its voxel counts are not multiples of
/// the 4-voxel cell), with a random occupancy (one cell in 25 occupied, so that about half the
/// cells are active, as in a carved tabletop).
pub fn case(rng: &mut Rng) -> (GridParams, OccupancyParams, Vec<u32>) {
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.2, 0.15, 0.1), 0.005);
    let occ = OccupancyParams::for_grid(&grid, 4);
    let occupancy = (0..occ.cell_count())
        .map(|_| (rng.below(25) == 0) as u32)
        .collect();
    (grid, occ, occupancy)
}

pub fn lists_on_device(ctx: &GpuContext, occ: &OccupancyParams, occupancy: &[u32]) -> CellLists {
    masked_lists_on_device(ctx, occ, occupancy, &all_trainable(occ))
}

pub fn masked_lists_on_device(
    ctx: &GpuContext,
    occ: &OccupancyParams,
    occupancy: &[u32],
    trainable_cells: &[u32],
) -> CellLists {
    let buf = buffers::upload(ctx, "occupancy", occupancy).unwrap();
    let mask = buffers::upload(ctx, "trainable cells", trainable_cells).unwrap();
    let lists = CellLists::new(ctx, occ, &buf, &mask).unwrap();
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    lists.encode(&mut encoder);
    ctx.queue.submit([encoder.finish()]);
    lists
}

/// Whether voxel `v` lies in a cell of `list`.
pub fn in_cells(grid: &GridParams, occ: &OccupancyParams, list: &[u32], v: usize) -> bool {
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let voxel = glam::UVec3::new(
        (v % nx) as u32,
        ((v / nx) % ny) as u32,
        (v / (nx * ny)) as u32,
    );
    let cell = occ.cell_index(voxel >> occ.cell_shift);
    list.iter().any(|&c| occ.cell_index(unpack_cell(c)) == cell)
}
