//! Keeps chosen voxels fixed during a fit (selective finetuning, paper IV-D): owns
//! shaders/freeze.wgsl, which zeroes their geometry gradients before masked Adam (which then
//! skips them); `freeze_cpu` is its twin.

use bytemuck::{Pod, Zeroable};

use super::FieldError;
use crate::gpu::kernel::Kernel;
use crate::gpu::{GpuContext, buffers};

/// Keep in sync with `FreezeParams` in shaders/freeze.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FreezeParams {
    pub voxels: u32,
    pub _pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<FreezeParams>() == 16);

/// CPU twin: zeroes the density and normal gradients of the voxels not `trainable`.
pub fn freeze_cpu(trainable: &[u32], grads: &mut [f32]) {
    let v = trainable.len();
    for (i, _) in trainable.iter().enumerate().filter(|(_, t)| **t == 0) {
        grads[i] = 0.0;
        grads[v + 3 * i..v + 3 * i + 3].fill(0.0);
    }
}

/// The kernel bound to one fit's gradient buffer.
pub struct Freeze {
    kernel: Kernel,
    group: wgpu::BindGroup,
    voxels: u32,
    _buffers: [wgpu::Buffer; 2],
}

impl Freeze {
    /// Freezes every voxel whose `trainable` entry is 0, in `grads` (a geometry gradient).
    pub fn new(
        ctx: &GpuContext,
        trainable: &[u32],
        grads: &wgpu::Buffer,
    ) -> Result<Self, FieldError> {
        let kernel = Kernel::new(ctx, "freeze")?;
        let params = buffers::uniform(
            ctx,
            "freeze params",
            &FreezeParams {
                voxels: trainable.len() as u32,
                _pad: [0; 3],
            },
        );
        let mask = buffers::upload(ctx, "trainable voxels", trainable)?;
        let group = kernel.bind(ctx, 0, &[&params, &mask, grads]);
        Ok(Self {
            kernel,
            group,
            voxels: trainable.len() as u32,
            _buffers: [params, mask],
        })
    }

    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        self.kernel
            .dispatch_1d(encoder, &[&self.group], self.voxels, None);
    }
}
