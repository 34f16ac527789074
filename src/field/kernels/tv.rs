//! Total variation of the geometry field: owns shaders/tv.wgsl; `tv_grad_cpu` is its twin and
//! `tv_loss_cpu` the loss it differentiates.

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use super::active_cells::CellLists;
use super::occupancy::OccupancyParams;
use crate::field::FieldError;
use crate::field::GeometryField;
use crate::field::grid::GridParams;
use crate::gpu::GpuContext;
use crate::gpu::kernel::Kernel;

/// Keep in sync with `TvParams` in shaders/tv.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct TvParams {
    pub grid: GridParams,
    pub occ: OccupancyParams,
    /// Already divided by the voxel count.
    pub weight: f32,
    pub _pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<TvParams>() == 64);

impl TvParams {
    /// TV of the geometry field's four channels, mean over voxels, applied to the voxels of
    /// `occ`'s occupied cells.
    pub fn new(grid: &GridParams, occ: OccupancyParams, weight: f32) -> Self {
        Self {
            grid: *grid,
            occ,
            weight: weight / grid.voxel_count() as f32,
            _pad: [0; 3],
        }
    }

    fn voxels(&self) -> usize {
        self.grid.voxel_count()
    }

    /// Element of channel `ch` (0 density, 1..3 the normal) of voxel `v`, in the training
    /// kernels' layout.
    fn element(&self, v: usize, ch: usize) -> usize {
        GeometryField::device_element(v, ch)
    }
}

fn neighbours(dims: [u32; 3], v: usize) -> impl Iterator<Item = (usize, bool)> {
    let [nx, ny, nz] = dims.map(|d| d as usize);
    let pos = [v % nx, (v / nx) % ny, v / (nx * ny)];
    let stride = [1, nx, nx * ny];
    let dims = [nx, ny, nz];
    (0..3).flat_map(move |a| {
        let below = (pos[a] > 0).then(|| (v - stride[a], true));
        let above = (pos[a] + 1 < dims[a]).then(|| (v + stride[a], false));
        below.into_iter().chain(above)
    })
}

/// The TV loss itself (each neighbouring pair counted once).
pub fn tv_loss_cpu(p: &TvParams, values: &[f32]) -> f64 {
    let at = |v: usize, c: usize| values[p.element(v, c)] as f64;
    let mut sum = 0.0;
    for v in 0..p.voxels() {
        for (u, below) in neighbours(p.grid.dims, v) {
            if !below {
                sum += (0..4).map(|c| (at(u, c) - at(v, c)).powi(2)).sum::<f64>();
            }
        }
    }
    p.weight as f64 * sum
}

/// CPU twin of the kernel: adds the TV gradient of the voxels in occupied cells into `grads`
/// (the training kernels' layout, `GeometryField::device_values`), in parallel over z slices.
pub fn tv_grad_cpu(p: &TvParams, values: &[f32], occupancy: &[u32], grads: &mut [f32]) {
    let [nx, ny, _] = p.grid.dims.map(|d| d as usize);
    let slice = nx * ny;
    let at = |v: usize, c: usize| values[p.element(v, c)];
    let slices = grads
        .par_chunks_mut(GeometryField::CHANNELS * slice)
        .enumerate();
    slices.for_each(|(z, grads)| {
        for (i, voxel_grads) in grads.chunks_exact_mut(GeometryField::CHANNELS).enumerate() {
            let voxel = glam::UVec3::new((i % nx) as u32, (i / nx) as u32, z as u32);
            if occupancy[p.occ.cell_of_voxel(voxel)] == 0 {
                continue;
            }
            let v = z * slice + i;
            for (c, g) in voxel_grads.iter_mut().enumerate() {
                let x = at(v, c);
                let mut t = 0.0;
                for (u, below) in neighbours(p.grid.dims, v) {
                    t += if below { x - at(u, c) } else { -(at(u, c) - x) };
                }
                if t != 0.0 {
                    *g += 2.0 * p.weight * t;
                }
            }
        }
    });
}

/// The GPU kernel.
pub struct TotalVariation {
    kernel: Kernel,
}

impl TotalVariation {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "tv")?,
        })
    }

    /// Bind group over (params, field values, gradient) and the cell lists.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        params: &wgpu::Buffer,
        values: &wgpu::Buffer,
        cells: &CellLists,
        grads: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.kernel
            .bind(ctx, 0, &[params, values, &cells.lists, &cells.args, grads])
    }

    /// One workgroup per occupied cell, sized by the device.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        group: &wgpu::BindGroup,
        cells: &CellLists,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let offset = CellLists::dispatch_offset(super::active_cells::CellList::Occupied);
        self.kernel
            .dispatch_indirect(encoder, &[group], &cells.args, offset, timestamps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use glam::Vec3;

    #[test]
    fn gradient_matches_finite_differences() {
        let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.03, 0.02, 0.04), 0.01);
        let mut rng = Rng::new(2);
        let mut values: Vec<f32> = (0..grid.voxel_count() * 4)
            .map(|_| rng.range(-1.0, 1.0))
            .collect();
        // the corner voxel's density equal to its neighbours': a zero gradient, checked too
        let [nx, ny, _] = grid.dims.map(|d| d as usize);
        for v in [0, 1, nx, nx * ny] {
            values[GeometryField::device_element(v, 0)] = 0.3;
        }
        let occ = OccupancyParams::for_grid(&grid, 2);
        let p = TvParams::new(&grid, occ, 2.0);
        let mut grads = vec![0.0; values.len()];
        tv_grad_cpu(&p, &values, &occ.all_occupied(), &mut grads);
        assert_eq!(grads[GeometryField::device_element(0, 0)], 0.0);
        let eps = 1e-2;
        for i in 0..values.len() {
            let keep = values[i];
            values[i] = keep + eps;
            let up = tv_loss_cpu(&p, &values);
            values[i] = keep - eps;
            let down = tv_loss_cpu(&p, &values);
            values[i] = keep;
            let fd = ((up - down) / (2.0 * eps as f64)) as f32;
            assert!(
                (fd - grads[i]).abs() < 1e-4 + 1e-3 * grads[i].abs(),
                "[{i}] {} vs {fd}",
                grads[i]
            );
        }
    }

    #[test]
    fn flat_field_has_zero_gradient_everywhere() {
        let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.03, 0.02, 0.04), 0.01);
        let occ = OccupancyParams::for_grid(&grid, 2);
        let p = TvParams::new(&grid, occ, 2.0);
        let values = vec![0.7; grid.voxel_count() * 4];
        let mut grads = vec![0.0; values.len()];
        tv_grad_cpu(&p, &values, &occ.all_occupied(), &mut grads);
        assert!(grads.iter().all(|g| *g == 0.0));
        assert_eq!(tv_loss_cpu(&p, &values), 0.0);
    }

    #[test]
    fn empty_cells_receive_no_gradient() {
        let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.05, 0.04, 0.03), 0.01);
        let mut rng = Rng::new(3);
        let values: Vec<f32> = (0..4 * grid.voxel_count())
            .map(|_| rng.range(-1.0, 1.0))
            .collect();
        let occ = OccupancyParams::for_grid(&grid, 2);
        let occupancy: Vec<u32> = (0..occ.cell_count()).map(|c| (c % 2) as u32).collect();
        let p = TvParams::new(&grid, occ, 1.0);
        let (mut dense, mut sparse) = (vec![0.0; values.len()], vec![0.0; values.len()]);
        tv_grad_cpu(&p, &values, &occ.all_occupied(), &mut dense);
        tv_grad_cpu(&p, &values, &occupancy, &mut sparse);
        let [nx, ny, _] = grid.dims;
        for v in 0..grid.voxel_count() {
            let voxel = glam::UVec3::new(v as u32 % nx, (v as u32 / nx) % ny, v as u32 / (nx * ny));
            let occupied = occupancy[occ.cell_of_voxel(voxel)] == 1;
            for c in 0..4 {
                let i = p.element(v, c);
                assert_eq!(
                    sparse[i],
                    if occupied { dense[i] } else { 0.0 },
                    "voxel {voxel}"
                );
            }
        }
        assert!(sparse.iter().any(|g| *g != 0.0) && sparse.contains(&0.0));
    }
}
