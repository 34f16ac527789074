//! Total variation on a grid: owns shaders/tv.wgsl; `tv_grad_cpu` is its twin and `tv_loss_cpu`
//! the loss it differentiates.

use bytemuck::{Pod, Zeroable};

use super::FieldError;
use super::grid::GridParams;
use super::occupancy::OccupancyParams;
use crate::gpu::kernel::GradKernel;
use crate::gpu::{FloatAtomics, GpuContext};

/// Keep in sync with `TvParams` in shaders/tv.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct TvParams {
    pub dims: [u32; 3],
    pub offset: u32,
    pub occ: OccupancyParams,
    pub channels: u32,
    /// Already divided by the voxel count.
    pub weight: f32,
    pub _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<TvParams>() == 48);

impl TvParams {
    /// TV of the grid of `channels` interleaved channels stored from `offset`, mean over voxels,
    /// applied to the voxels of `occ`'s occupied cells.
    pub fn new(
        grid: &GridParams,
        occ: OccupancyParams,
        offset: usize,
        channels: usize,
        weight: f32,
    ) -> Self {
        let weight = weight / grid.voxel_count() as f32;
        Self {
            dims: grid.dims,
            offset: offset as u32,
            occ,
            channels: channels as u32,
            weight,
            _pad: [0; 2],
        }
    }
}

fn neighbours(p: &TvParams, v: usize) -> impl Iterator<Item = (usize, bool)> + '_ {
    let [nx, ny, nz] = p.dims.map(|d| d as usize);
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
    let n: usize = p.dims.iter().map(|&d| d as usize).product();
    let ch = p.channels as usize;
    let at = |v: usize, c: usize| values[p.offset as usize + v * ch + c] as f64;
    let mut sum = 0.0;
    for v in 0..n {
        for (u, below) in neighbours(p, v) {
            if !below {
                sum += (0..ch).map(|c| (at(u, c) - at(v, c)).powi(2)).sum::<f64>();
            }
        }
    }
    p.weight as f64 * sum
}

/// CPU twin of the kernel: adds the TV gradient of the voxels in occupied cells into `grads`.
pub fn tv_grad_cpu(p: &TvParams, values: &[f32], occupancy: &[u32], grads: &mut [f32]) {
    let [nx, ny, nz] = p.dims.map(|d| d as usize);
    let ch = p.channels as usize;
    let at = |v: usize, c: usize| values[p.offset as usize + v * ch + c];
    for v in 0..nx * ny * nz {
        let voxel = glam::UVec3::new(
            (v % nx) as u32,
            ((v / nx) % ny) as u32,
            (v / (nx * ny)) as u32,
        );
        if occupancy[p.occ.cell_of_voxel(voxel)] == 0 {
            continue;
        }
        for c in 0..ch {
            let x = at(v, c);
            let mut g = 0.0;
            for (u, below) in neighbours(p, v) {
                g += if below { x - at(u, c) } else { -(at(u, c) - x) };
            }
            grads[p.offset as usize + v * ch + c] += 2.0 * p.weight * g;
        }
    }
}

/// The GPU kernel.
pub struct TotalVariation {
    kernel: GradKernel,
}

impl std::ops::Deref for TotalVariation {
    type Target = GradKernel;
    fn deref(&self) -> &GradKernel {
        &self.kernel
    }
}

impl TotalVariation {
    pub fn new(ctx: &GpuContext, float_atomics: FloatAtomics) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: GradKernel::new(ctx, "tv", float_atomics)?,
        })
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
        let offset = 5;
        let mut values: Vec<f32> = (0..offset + grid.voxel_count() * 3)
            .map(|_| rng.range(-1.0, 1.0))
            .collect();
        let occ = OccupancyParams::for_grid(&grid, 2);
        let p = TvParams::new(&grid, occ, offset, 3, 2.0);
        let mut grads = vec![0.0; values.len()];
        tv_grad_cpu(&p, &values, &occ.all_occupied(), &mut grads);
        assert!(
            grads[..offset].iter().all(|g| *g == 0.0),
            "outside the range stays untouched"
        );
        let eps = 1e-2;
        for i in offset..values.len() {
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
    fn empty_cells_receive_no_gradient() {
        let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.05, 0.04, 0.03), 0.01);
        let mut rng = Rng::new(3);
        let values: Vec<f32> = (0..grid.voxel_count())
            .map(|_| rng.range(-1.0, 1.0))
            .collect();
        let occ = OccupancyParams::for_grid(&grid, 2);
        let occupancy: Vec<u32> = (0..occ.cell_count()).map(|c| (c % 2) as u32).collect();
        let p = TvParams::new(&grid, occ, 0, 1, 1.0);
        let (mut dense, mut sparse) = (vec![0.0; values.len()], vec![0.0; values.len()]);
        tv_grad_cpu(&p, &values, &occ.all_occupied(), &mut dense);
        tv_grad_cpu(&p, &values, &occupancy, &mut sparse);
        let [nx, ny, _] = grid.dims;
        for v in 0..values.len() {
            let voxel = glam::UVec3::new(v as u32 % nx, (v as u32 / nx) % ny, v as u32 / (nx * ny));
            let expect = if occupancy[occ.cell_of_voxel(voxel)] == 1 {
                dense[v]
            } else {
                0.0
            };
            assert_eq!(sparse[v], expect, "voxel {voxel}");
        }
        assert!(sparse.iter().any(|g| *g != 0.0) && sparse.contains(&0.0));
    }
}
