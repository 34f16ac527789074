//! Empty-space skipping: a coarse occupancy grid over the density grid. Owns
//! shaders/occupancy.wgsl (the rebuild) and is the twin of shaders/shared/occupancy.wgsl (the
//! lookup). A sample whose cell is empty is skipped by forward and backward passes alike: no
//! trilinear reads, no gradient. Cells are rebuilt from the density every few training steps;
//! the threshold is low (alpha 1e-4, DVGO's) and cells have a one-voxel margin, so only
//! voxels that are already negligible stop receiving gradient.

use bytemuck::{Pod, Zeroable};
use glam::{UVec3, Vec3};

use crate::field::grid::GridParams;
use crate::field::kernels::raymarch::MarchSettings;
use crate::field::ray::softplus;
use crate::field::{FieldError, GeometryField};
use crate::gpu::GpuContext;
use crate::gpu::kernel::Kernel;

/// Keep in sync with `OccupancyParams` in shaders/shared/occupancy.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct OccupancyParams {
    pub dims: [u32; 3],
    /// log2 of the voxels per cell edge: cells are powers of two, so that the lookups in every
    /// lattice step shift instead of dividing (a runtime division is 8 scalar `div`s per SIMD
    /// group on lavapipe).
    pub cell_shift: u32,
}
const _: () = assert!(std::mem::size_of::<OccupancyParams>() == 16);

/// Keep in sync with `OccupancyBuildParams` in shaders/occupancy.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct OccupancyBuildParams {
    pub grid: GridParams,
    pub occ: OccupancyParams,
    pub shift: f32,
    pub interval: f32,
    pub threshold: f32,
    /// Floats from one voxel's density to the next: 1 for a density grid, 4 for the training
    /// kernels' geometry field (`GeometryField::device_values`).
    pub density_stride: u32,
}
const _: () = assert!(std::mem::size_of::<OccupancyBuildParams>() == 64);

impl OccupancyBuildParams {
    /// The training's rebuild of `occ` over `grid`, from the training kernels' geometry field:
    /// alpha over one step of `march`, empty below `DEFAULT_THRESHOLD`.
    pub fn training(grid: GridParams, occ: OccupancyParams, march: &MarchSettings) -> Self {
        Self {
            grid,
            occ,
            shift: march.shift,
            interval: march.step / grid.voxel_size,
            threshold: DEFAULT_THRESHOLD,
            density_stride: GeometryField::DEVICE_STRIDE as u32,
        }
    }
}

/// Alpha below which a voxel counts as empty (DVGO's `fast_color_thres`).
pub const DEFAULT_THRESHOLD: f32 = 1e-4;
/// Voxels per occupancy cell edge.
pub const DEFAULT_CELL: u32 = 4;

impl OccupancyParams {
    /// Cells of `cell` voxels per edge, rounded down to a power of two (at least 1), covering
    /// every voxel: voxel x lies in cell x >> cell_shift.
    pub fn for_grid(grid: &GridParams, cell: u32) -> Self {
        let cell_shift = cell.max(1).ilog2();
        let cells = UVec3::from(grid.dims).map(|d| d.div_ceil(1 << cell_shift));
        Self {
            dims: cells.to_array(),
            cell_shift,
        }
    }

    /// Voxels per cell edge.
    pub fn cell(&self) -> u32 {
        1 << self.cell_shift
    }

    pub fn cell_count(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// An occupancy grid with every cell occupied (no skipping).
    pub fn all_occupied(&self) -> Vec<u32> {
        vec![1; self.cell_count()]
    }

    /// The cell holding voxel `voxel`; same operations as `occupancy_cell_of_voxel` in WGSL.
    pub fn cell_of_voxel(&self, voxel: UVec3) -> usize {
        let d = UVec3::from(self.dims);
        let c = (voxel >> self.cell_shift).min(d - UVec3::ONE);
        (c.x + d.x * (c.y + d.y * c.z)) as usize
    }

    /// The cell coordinates holding `p`; same operations as `occupancy_cell_coords` in WGSL.
    pub fn cell_coords(&self, g: &GridParams, p: Vec3) -> UVec3 {
        let top = (UVec3::from(g.dims) - UVec3::ONE).as_vec3();
        let q = ((p - g.min()) / g.voxel_size).clamp(Vec3::ZERO, top);
        (q.floor().as_uvec3() >> self.cell_shift).min(UVec3::from(self.dims) - UVec3::ONE)
    }

    pub fn cell_index(&self, c: UVec3) -> usize {
        let d = UVec3::from(self.dims);
        (c.x + d.x * (c.y + d.y * c.z)) as usize
    }

    /// The cell holding `p`; same operations as `occupancy_cell` in WGSL.
    pub fn cell_of(&self, g: &GridParams, p: Vec3) -> usize {
        self.cell_index(self.cell_coords(g, p))
    }

    /// Voxel `l` (x fastest) of cell `c`; twin of `cell_voxel` in WGSL.
    pub fn cell_voxel(&self, c: UVec3, l: u32) -> UVec3 {
        let (s, m) = (self.cell_shift, self.cell() - 1);
        (c << s) + UVec3::new(l & m, (l >> s) & m, l >> (2 * s))
    }
}

/// A cell of a cell list: x | y << 10 | z << 20; twin of `pack_cell` in WGSL.
pub fn pack_cell(c: UVec3) -> u32 {
    c.x | (c.y << 10) | (c.z << 20)
}

pub fn unpack_cell(packed: u32) -> UVec3 {
    UVec3::new(packed & 1023, (packed >> 10) & 1023, packed >> 20)
}

/// CPU twin of the rebuild kernel, in parallel over cells.
pub fn occupancy_cpu(p: &OccupancyBuildParams, density: &[f32]) -> Vec<u32> {
    use rayon::prelude::*;
    let o = p.occ;
    let cell = o.cell();
    let g = &p.grid;
    let stride = p.density_stride as usize;
    let [nx, ny, nz] = o.dims;
    let slice = |cz: u32| {
        let mut out = Vec::with_capacity((nx * ny) as usize);
        for cy in 0..ny {
            for cx in 0..nx {
                let c = [cx, cy, cz];
                let lo: [u32; 3] = std::array::from_fn(|a| (c[a] * cell).saturating_sub(1));
                let hi: [u32; 3] =
                    std::array::from_fn(|a| ((c[a] + 1) * cell + 1).min(g.dims[a] - 1));
                let mut raw = -3.0e38f32;
                for z in lo[2]..=hi[2] {
                    for y in lo[1]..=hi[1] {
                        for x in lo[0]..=hi[0] {
                            raw = raw.max(density[g.index(x, y, z) * stride]);
                        }
                    }
                }
                let alpha = 1.0 - (-softplus(raw + p.shift) * p.interval).exp();
                out.push((alpha >= p.threshold) as u32);
            }
        }
        out
    };
    let slices: Vec<Vec<u32>> = (0..nz).into_par_iter().map(slice).collect();
    slices.concat()
}

/// The GPU rebuild.
pub struct OccupancyBuilder {
    kernel: Kernel,
}

impl OccupancyBuilder {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "occupancy")?,
        })
    }

    /// Bind group over (params, field, occupancy).
    pub fn bind(
        &self,
        ctx: &GpuContext,
        params: &wgpu::Buffer,
        field: &wgpu::Buffer,
        occupancy: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.kernel.bind(ctx, 0, &[params, field, occupancy])
    }

    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder, group: &wgpu::BindGroup, cells: u32) {
        self.kernel.dispatch_1d(encoder, &[group], cells, None);
    }
}
