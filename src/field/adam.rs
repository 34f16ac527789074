//! Adam as a kernel: owns shaders/adam.wgsl; `adam_cpu` is its CPU twin.

use bytemuck::{Pod, Zeroable};

use super::FieldError;
use crate::gpu::GpuContext;
use crate::gpu::kernel::Kernel;

/// Optimiser hyperparameters for one parameter range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamSettings {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    /// DVGO's masked Adam: parameters with a zero gradient are left alone.
    pub masked: bool,
}

impl Default for AdamSettings {
    /// DVGO / NFL: lr 0.1 on dense grids, betas (0.9, 0.99).
    fn default() -> Self {
        Self {
            lr: 0.1,
            beta1: 0.9,
            beta2: 0.99,
            eps: 1e-15,
            masked: true,
        }
    }
}

/// The hyperparameters of one Adam step, shared by both kernels' parameters. Keep in sync with
/// `AdamStep` in shaders/shared/adam.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct AdamStep {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    /// 1 - beta1^t
    pub bias1: f32,
    /// 1 - beta2^t
    pub bias2: f32,
    pub _pad: [f32; 2],
}
const _: () = assert!(std::mem::size_of::<AdamStep>() == 32);

impl AdamStep {
    /// Step `t` (1-based).
    pub fn new(s: &AdamSettings, t: u32) -> Self {
        Self {
            lr: s.lr,
            beta1: s.beta1,
            beta2: s.beta2,
            eps: s.eps,
            bias1: 1.0 - s.beta1.powi(t as i32),
            bias2: 1.0 - s.beta2.powi(t as i32),
            _pad: [0.0; 2],
        }
    }
}

/// Keep in sync with `AdamParams` in shaders/adam.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct AdamParams {
    pub offset: u32,
    pub count: u32,
    pub masked: u32,
    pub _pad0: u32,
    pub step: AdamStep,
}
const _: () = assert!(std::mem::size_of::<AdamParams>() == 48);

impl AdamParams {
    /// Step `t` (1-based) over parameters `offset..offset + count`.
    pub fn new(s: &AdamSettings, t: u32, offset: usize, count: usize) -> Self {
        Self {
            offset: offset as u32,
            count: count as u32,
            masked: s.masked as u32,
            _pad0: 0,
            step: AdamStep::new(s, t),
        }
    }
}

/// CPU twin of one Adam step.
pub fn adam_cpu(p: &AdamParams, values: &mut [f32], grads: &[f32], m1: &mut [f32], m2: &mut [f32]) {
    let range = p.offset as usize..(p.offset + p.count) as usize;
    for i in range {
        let g = grads[i];
        if p.masked == 1 && g == 0.0 {
            continue;
        }
        values[i] -= adam_update(g, &mut m1[i], &mut m2[i], &p.step);
    }
}

/// The Adam update of one parameter, twin of shaders/shared/adam.wgsl: updates the moments and
/// returns the amount to subtract from the parameter.
pub fn adam_update(g: f32, m1: &mut f32, m2: &mut f32, s: &AdamStep) -> f32 {
    *m1 = s.beta1 * *m1 + (1.0 - s.beta1) * g;
    *m2 = s.beta2 * *m2 + (1.0 - s.beta2) * g * g;
    s.lr * (*m1 / s.bias1) / ((*m2 / s.bias2).sqrt() + s.eps)
}

/// The GPU optimiser step over persistent buffers.
pub struct Adam {
    kernel: Kernel,
}

impl Adam {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "adam")?,
        })
    }

    /// Bind group over (params, values, grads, first moments, second moments).
    pub fn bind(&self, ctx: &GpuContext, buffers: [&wgpu::Buffer; 5]) -> wgpu::BindGroup {
        self.kernel.bind(ctx, 0, &buffers)
    }

    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        group: &wgpu::BindGroup,
        count: u32,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        self.kernel
            .dispatch_1d(encoder, &[group], count, timestamps);
    }
}

/// Keep in sync with `AdamBlocksParams` in shaders/adam_blocks.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct AdamBlocksParams {
    pub blocks: u32,
    pub block: u32,
    /// Index in `touched` of this range's first block.
    pub first_block: u32,
    pub _pad0: u32,
    pub step: AdamStep,
}
const _: () = assert!(std::mem::size_of::<AdamBlocksParams>() == 48);

impl AdamBlocksParams {
    /// Step `t` (1-based) over `blocks` blocks of `block` parameters, whose flags start at
    /// `first_block` in the touched array.
    pub fn new(s: &AdamSettings, t: u32, first_block: usize, blocks: usize, block: usize) -> Self {
        Self {
            blocks: blocks as u32,
            block: block as u32,
            first_block: first_block as u32,
            _pad0: 0,
            step: AdamStep::new(s, t),
        }
    }
}

/// CPU twin of the sparse step: visits flagged blocks only and resets their flags and gradients.
/// `values`, `grads` and the moments hold this range's blocks; `touched` is the whole array.
pub fn adam_blocks_cpu(
    p: &AdamBlocksParams,
    values: &mut [f32],
    grads: &mut [f32],
    m1: &mut [f32],
    m2: &mut [f32],
    touched: &mut [u32],
) {
    let block = p.block as usize;
    let flags = &mut touched[p.first_block as usize..][..p.blocks as usize];
    for (b, flag) in flags.iter_mut().enumerate() {
        if *flag == 0 {
            continue;
        }
        *flag = 0;
        for i in b * block..(b + 1) * block {
            let g = grads[i];
            if g == 0.0 {
                continue;
            }
            grads[i] = 0.0;
            values[i] -= adam_update(g, &mut m1[i], &mut m2[i], &p.step);
        }
    }
}

/// The sparse GPU optimiser step.
pub struct AdamBlocks {
    kernel: Kernel,
}

impl AdamBlocks {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "adam_blocks")?,
        })
    }

    /// Bind group over (params, values, grads, first moments, second moments, touched flags).
    pub fn bind(&self, ctx: &GpuContext, buffers: [&wgpu::Buffer; 6]) -> wgpu::BindGroup {
        self.kernel.bind(ctx, 0, &buffers)
    }

    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        group: &wgpu::BindGroup,
        blocks: u32,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        self.kernel
            .dispatch_1d(encoder, &[group], blocks, timestamps);
    }
}
