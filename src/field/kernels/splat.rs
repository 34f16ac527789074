//! Trilinear splatting of point values into a grid with float atomics: owns shaders/splat.wgsl,
//! `splat_cpu` is its CPU twin. Backward kernels accumulate gradients this way.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

use crate::field::FieldError;
use crate::field::grid::GridParams;
use crate::gpu::kernel::GradKernel;
use crate::gpu::{FloatAtomics, GpuContext, buffers};

/// Keep in sync with `SplatParams` in shaders/splat.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct SplatParams {
    pub grid: GridParams,
    pub n_points: u32,
    pub _pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<SplatParams>() == 48);

/// Keep in sync with `SplatPoint` in shaders/splat.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SplatPoint {
    pub position: [f32; 3],
    pub value: f32,
}
const _: () = assert!(std::mem::size_of::<SplatPoint>() == 16);

/// CPU twin: the same weights, summed sequentially.
pub fn splat_cpu(grid: &GridParams, points: &[SplatPoint]) -> Vec<f32> {
    let mut out = vec![0.0; grid.voxel_count()];
    for p in points {
        let (index, weight) = grid.trilinear_corners(Vec3::from(p.position));
        for k in 0..8 {
            out[index[k]] += weight[k] * p.value;
        }
    }
    out
}

/// The GPU splatter, in one float-atomic mode.
pub struct Splatter {
    kernel: GradKernel,
}

impl Splatter {
    pub fn new(ctx: &GpuContext, float_atomics: FloatAtomics) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: GradKernel::new(ctx, "splat", float_atomics)?,
        })
    }

    pub fn float_atomics(&self) -> FloatAtomics {
        self.kernel.kernel.float_atomics
    }

    pub fn splat(
        &self,
        ctx: &GpuContext,
        grid: &GridParams,
        points: &[SplatPoint],
    ) -> Result<Vec<f32>, FieldError> {
        let n_points = u32::try_from(points.len()).map_err(|_| FieldError::TooMany("points"))?;
        let params = SplatParams {
            grid: *grid,
            n_points,
            _pad: [0; 3],
        };
        let params = buffers::uniform(ctx, "splat params", &params);
        let points_buf = buffers::upload(ctx, "splat points", points)?;
        let out = buffers::zeroed(ctx, "splat grid", grid.voxel_count() as u64 * 4)?;
        let groups = self.kernel.bind(ctx, &[&params, &points_buf], &out);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        self.kernel.encode(&mut encoder, &groups, n_points, None);
        ctx.queue.submit([encoder.finish()]);
        Ok(buffers::read_back(ctx, &out, grid.voxel_count())?)
    }
}
