//! The cell lists of the sparse optimiser passes: owns shaders/active_cells.wgsl;
//! `active_cells_cpu` is its twin. After each occupancy rebuild the device lists the occupied
//! cells (the domain of total variation) and the active cells (occupied or next to one: every
//! voxel a gradient can reach), with the indirect dispatch size of each list, so that the
//! optimiser passes run one workgroup per listed cell and never sweep the empty grid. Under
//! selective finetuning (`trainable_cells`) only cells that hold a trainable voxel are listed
//! (total variation and Adam 3.1-3.4x faster on stacked_cups after its interaction;
//! BENCHMARKS.md, 2026-12-20).

use glam::{IVec3, UVec3};

use super::occupancy::{OccupancyParams, pack_cell};
use crate::field::FieldError;
use crate::field::grid::GridParams;
use crate::gpu::constants::{CELL_HOLDS_TRAINABLE, CELL_NEAR_TRAINABLE, MAX_WORKGROUPS_PER_DIM};
use crate::gpu::kernel::Kernel;
use crate::gpu::{GpuContext, buffers};

/// Which list: the occupied cells, or the active ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellList {
    Occupied = 0,
    Active = 1,
}

/// Cells per axis a packed cell can hold (10 bits).
pub const MAX_CELLS_PER_AXIS: u32 = 1024;

/// The trainable-cell mask of a fit that trains every voxel.
pub fn all_trainable(o: &OccupancyParams) -> Vec<u32> {
    vec![CELL_HOLDS_TRAINABLE | CELL_NEAR_TRAINABLE; o.cell_count()]
}

/// Per occupancy cell, `CELL_HOLDS_TRAINABLE` where one of its voxels is trainable (non-zero in
/// `trainable`, one entry per voxel of `grid`) and `CELL_NEAR_TRAINABLE` where one of its own
/// or its 26 neighbours' voxels is.
pub fn trainable_cells(grid: &GridParams, o: &OccupancyParams, trainable: &[u32]) -> Vec<u32> {
    let [nx, ny, _] = grid.dims.map(|d| d as usize);
    let mut cells = vec![0u32; o.cell_count()];
    for (v, _) in trainable.iter().enumerate().filter(|(_, t)| **t != 0) {
        let voxel = UVec3::new(
            (v % nx) as u32,
            ((v / nx) % ny) as u32,
            (v / (nx * ny)) as u32,
        );
        cells[o.cell_of_voxel(voxel)] = CELL_HOLDS_TRAINABLE;
    }
    let d = UVec3::from(o.dims);
    let holds = cells.clone();
    for z in 0..d.z {
        for y in 0..d.y {
            for x in 0..d.x {
                let c = UVec3::new(x, y, z);
                if any_neighbour(o, c, |n| holds[n] != 0) {
                    cells[o.cell_index(c)] |= CELL_NEAR_TRAINABLE;
                }
            }
        }
    }
    cells
}

/// Whether `test` holds for the index of cell `c` or of one of its 26 neighbours in the grid.
fn any_neighbour(o: &OccupancyParams, c: UVec3, test: impl Fn(usize) -> bool) -> bool {
    let d = UVec3::from(o.dims).as_ivec3();
    (0..27).any(|k| {
        let n = c.as_ivec3() + IVec3::new(k % 3, (k / 3) % 3, k / 9) - IVec3::ONE;
        n.cmpge(IVec3::ZERO).all() && n.cmplt(d).all() && test(o.cell_index(n.as_uvec3()))
    })
}

/// CPU twin: the two lists in ascending cell order (the device appends in any order), of the
/// cells that `trainable_cells` says hold a trainable voxel; in parallel over z slices.
pub fn active_cells_cpu(
    o: &OccupancyParams,
    occupancy: &[u32],
    trainable_cells: &[u32],
) -> [Vec<u32>; 2] {
    use rayon::prelude::*;
    let d = UVec3::from(o.dims);
    let slice = |z: u32| {
        let (mut occupied, mut active) = (Vec::new(), Vec::new());
        for y in 0..d.y {
            for x in 0..d.x {
                let c = UVec3::new(x, y, z);
                if trainable_cells[o.cell_index(c)] & CELL_HOLDS_TRAINABLE == 0 {
                    continue;
                }
                if occupancy[o.cell_index(c)] != 0 {
                    occupied.push(pack_cell(c));
                }
                if any_neighbour(o, c, |n| occupancy[n] != 0) {
                    active.push(pack_cell(c));
                }
            }
        }
        (occupied, active)
    };
    let slices: Vec<(Vec<u32>, Vec<u32>)> = (0..d.z).into_par_iter().map(slice).collect();
    let (occupied, active): (Vec<_>, Vec<_>) = slices.into_iter().unzip();
    [occupied.concat(), active.concat()]
}

/// The lists on the device, rebuilt from one occupancy buffer and one trainable-cell mask.
pub struct CellLists {
    kernel: Kernel,
    group: wgpu::BindGroup,
    cells: u32,
    /// [occupied cells; cells] then [active cells; cells], packed.
    pub lists: wgpu::Buffer,
    /// Per list: (length, workgroups x, y, z), the last three an indirect dispatch.
    pub args: wgpu::Buffer,
    _params: wgpu::Buffer,
}

impl CellLists {
    pub fn new(
        ctx: &GpuContext,
        occ: &OccupancyParams,
        occupancy: &wgpu::Buffer,
        trainable_cells: &wgpu::Buffer,
    ) -> Result<Self, FieldError> {
        if occ.dims.iter().any(|&d| d >= MAX_CELLS_PER_AXIS) {
            return Err(FieldError::TooManyCells {
                cells: occ.dims,
                max: MAX_CELLS_PER_AXIS - 1,
                voxels: (MAX_CELLS_PER_AXIS - 1) * occ.cell(),
            });
        }
        let kernel = Kernel::new(ctx, "active_cells")?;
        let cells = occ.cell_count() as u32;
        let params = buffers::uniform(ctx, "cell list params", occ);
        let lists = buffers::zeroed(ctx, "cell lists", 2 * cells as u64 * 4)?;
        let args = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cell list args"),
            size: 32,
            usage: buffers::storage_usage() | wgpu::BufferUsages::INDIRECT,
            mapped_at_creation: false,
        });
        let group = kernel.bind(
            ctx,
            0,
            &[&params, occupancy, &lists, &args, trainable_cells],
        );
        Ok(Self {
            kernel,
            group,
            cells,
            lists,
            args,
            _params: params,
        })
    }

    /// Records the rebuild of both lists from the occupancy and the mask as they are when this
    /// runs.
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(&self.args, 0, None);
        self.kernel
            .dispatch_1d(encoder, &[&self.group], self.cells, None);
    }

    /// Byte offset in `args` of `list`'s indirect dispatch.
    pub fn dispatch_offset(list: CellList) -> u64 {
        16 * list as u64 + 4
    }

    /// Both lists as the device wrote them (any order), for tests and tools.
    pub fn read_back(&self, ctx: &GpuContext) -> Result<[Vec<u32>; 2], FieldError> {
        let args: Vec<u32> = buffers::read_back(ctx, &self.args, 8)?;
        let lists: Vec<u32> = buffers::read_back(ctx, &self.lists, 2 * self.cells as usize)?;
        let n = self.cells as usize;
        let grid = |len: u32| {
            let x = len.min(MAX_WORKGROUPS_PER_DIM);
            (x, len.div_ceil(MAX_WORKGROUPS_PER_DIM), (len > 0) as u32)
        };
        for list in 0..2 {
            let (len, x, y, z) = (
                args[4 * list],
                args[4 * list + 1],
                args[4 * list + 2],
                args[4 * list + 3],
            );
            if (x, y, z) != grid(len) {
                return Err(FieldError::Inconsistent(format!(
                    "cell list {list}: {len} cells but a dispatch of {x} x {y} x {z}"
                )));
            }
        }
        Ok([
            lists[..args[0] as usize].to_vec(),
            lists[n..n + args[4] as usize].to_vec(),
        ])
    }
}
