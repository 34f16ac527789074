//! Adam as kernels: owns shaders/adam.wgsl (the geometry field, sparse over the active cells;
//! twin `adam_cpu`) and shaders/adam_blocks.wgsl (the feature fields, sparse over touched
//! voxels; twin `adam_blocks_cpu`).

use bytemuck::{Pod, Zeroable};

use super::active_cells::{CellList, CellLists};
use super::occupancy::OccupancyParams;
use crate::field::grid::GridParams;
use crate::field::{FieldError, GeometryField};
use crate::gpu::GpuContext;
use crate::gpu::kernel::{Kernel, Variant};
use crate::gpu::shaders::VEC4_CHANNELS;

/// Optimiser hyperparameters for one parameter range. Both kernels are DVGO's masked Adam: a
/// parameter whose gradient is exactly zero this step keeps its value and its moments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamSettings {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
}

impl Default for AdamSettings {
    /// DVGO / NFL: lr 0.1 on dense grids, betas (0.9, 0.99).
    fn default() -> Self {
        Self {
            lr: 0.1,
            beta1: 0.9,
            beta2: 0.99,
            eps: 1e-15,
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
    pub grid: GridParams,
    pub occ: OccupancyParams,
    pub density: AdamStep,
    pub normal: AdamStep,
}
const _: () = assert!(std::mem::size_of::<AdamParams>() == 112);

impl AdamParams {
    /// Step `t` (1-based) of the geometry field: density and normals with their own settings.
    pub fn new(
        grid: GridParams,
        occ: OccupancyParams,
        density: &AdamSettings,
        normal: &AdamSettings,
        t: u32,
    ) -> Self {
        Self {
            grid,
            occ,
            density: AdamStep::new(density, t),
            normal: AdamStep::new(normal, t),
        }
    }
}

/// CPU twin of the geometry step, over the whole grid (the kernel visits the active cells,
/// which hold every non-zero gradient): each parameter's gradient is reset to zero; a voxel
/// that is not `trainable`, or a parameter whose gradient is zero, keeps value and moments.
/// The arrays are in the training kernels' layout (`GeometryField::device_values`); in
/// parallel over voxels.
pub fn adam_cpu(
    p: &AdamParams,
    values: &mut [f32],
    grads: &mut [f32],
    m1: &mut [f32],
    m2: &mut [f32],
    trainable: &[u32],
) {
    use rayon::prelude::*;
    let n = GeometryField::CHANNELS;
    let voxels = values
        .par_chunks_mut(n)
        .zip(grads.par_chunks_mut(n))
        .zip(m1.par_chunks_mut(n).zip(m2.par_chunks_mut(n)))
        .zip(trainable.par_iter());
    voxels.for_each(|(((values, grads), (m1, m2)), &trainable)| {
        for ch in 0..n {
            let g = std::mem::take(&mut grads[ch]);
            if g == 0.0 || trainable == 0 {
                continue;
            }
            let step = if ch == 0 { &p.density } else { &p.normal };
            values[ch] -= adam_update(g, &mut m1[ch], &mut m2[ch], step);
        }
    });
}

/// The Adam update of one parameter, twin of shaders/shared/adam.wgsl: updates the moments and
/// returns the amount to subtract from the parameter.
pub fn adam_update(g: f32, m1: &mut f32, m2: &mut f32, s: &AdamStep) -> f32 {
    *m1 = s.beta1 * *m1 + (1.0 - s.beta1) * g;
    *m2 = s.beta2 * *m2 + (1.0 - s.beta2) * g * g;
    s.lr * (*m1 / s.bias1) / ((*m2 / s.bias2).sqrt() + s.eps)
}

/// The GPU optimiser step of the geometry field over persistent buffers.
pub struct Adam {
    kernel: Kernel,
}

impl Adam {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "adam")?,
        })
    }

    /// Bind group over (params, values, grads, first moments, second moments, trainable
    /// voxels) and the cell lists.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        buffers: [&wgpu::Buffer; 5],
        trainable: &wgpu::Buffer,
        cells: &CellLists,
    ) -> wgpu::BindGroup {
        let [params, values, grads, m1, m2] = buffers;
        let all = [
            params,
            values,
            grads,
            m1,
            m2,
            &cells.lists,
            &cells.args,
            trainable,
        ];
        self.kernel.bind(ctx, 0, &all)
    }

    /// One workgroup per active cell, sized by the device.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        group: &wgpu::BindGroup,
        cells: &CellLists,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let offset = CellLists::dispatch_offset(CellList::Active);
        self.kernel
            .dispatch_indirect(encoder, &[group], &cells.args, offset, timestamps);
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

/// CPU twin of the sparse step: visits flagged blocks only (flag 1, not `TOUCHED_FROZEN`) and
/// resets their flags and gradients.
/// `values`, `grads` and the moments hold this range's blocks; `touched` is the whole array.
/// In parallel over blocks.
pub fn adam_blocks_cpu(
    p: &AdamBlocksParams,
    values: &mut [f32],
    grads: &mut [f32],
    m1: &mut [f32],
    m2: &mut [f32],
    touched: &mut [u32],
) {
    use rayon::prelude::*;
    let block = p.block as usize;
    let flags = &mut touched[p.first_block as usize..][..p.blocks as usize];
    let blocks = values
        .par_chunks_mut(block)
        .zip(grads.par_chunks_mut(block))
        .zip(m1.par_chunks_mut(block).zip(m2.par_chunks_mut(block)))
        .zip(flags.par_iter_mut());
    blocks.for_each(|(((values, grads), (m1, m2)), flag)| {
        // the kernel visits the listed blocks: those flagged 1, not the frozen ones
        if *flag != 1 {
            return;
        }
        *flag = 0;
        for i in 0..block {
            let g = std::mem::take(&mut grads[i]);
            if g != 0.0 {
                values[i] -= adam_update(g, &mut m1[i], &mut m2[i], &p.step);
            }
        }
    });
}

/// The blocks (voxels) a backward kernel touched this step, listed on the device in the order
/// they were first touched, with the indirect dispatch size of the sparse Adam over them:
/// `args` holds (length, workgroups x, y, z) and is cleared before each step.
pub struct TouchedList {
    pub list: wgpu::Buffer,
    pub args: wgpu::Buffer,
}

impl TouchedList {
    pub fn new(ctx: &GpuContext, blocks: usize) -> Result<Self, FieldError> {
        Ok(Self {
            list: crate::gpu::buffers::zeroed(ctx, "touched list", blocks as u64 * 4)?,
            args: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("touched list args"),
                size: 16,
                usage: crate::gpu::buffers::storage_usage() | wgpu::BufferUsages::INDIRECT,
                mapped_at_creation: false,
            }),
        })
    }

    /// Empties the list (its entries are overwritten as blocks are touched).
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(&self.args, 0, None);
    }

    /// The listed blocks in ascending order, for tests and tools.
    pub fn read_back(&self, ctx: &GpuContext) -> Result<Vec<u32>, FieldError> {
        let args: Vec<u32> = crate::gpu::buffers::read_back(ctx, &self.args, 4)?;
        let mut list: Vec<u32> = crate::gpu::buffers::read_back(ctx, &self.list, args[0] as usize)?;
        list.sort_unstable();
        Ok(list)
    }
}

/// The sparse GPU optimiser step.
pub struct AdamBlocks {
    kernel: Kernel,
    /// Parameters per block, as the kernel was built for.
    pub block: usize,
}

impl AdamBlocks {
    /// The kernel for blocks of `block` parameters: four at a time when `block` is a multiple
    /// of 4 (each split binding then holds whole `vec4`s, since it holds whole blocks).
    pub fn new(ctx: &GpuContext, block: usize) -> Result<Self, FieldError> {
        let variant = Variant {
            defines: match block % 4 {
                0 => vec![VEC4_CHANNELS],
                _ => Vec::new(),
            },
            constants: Vec::new(),
        };
        Ok(Self {
            kernel: Kernel::variant(ctx, "adam_blocks", ctx.float_atomics, &variant)?,
            block,
        })
    }

    /// Bind group over (params, values, grads, first moments, second moments, touched flags)
    /// and the list of touched blocks.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        buffers: [&wgpu::Buffer; 6],
        touched: &TouchedList,
    ) -> wgpu::BindGroup {
        let [params, values, grads, m1, m2, flags] = buffers;
        let all = [
            params,
            values,
            grads,
            m1,
            m2,
            flags,
            &touched.list,
            &touched.args,
        ];
        self.kernel.bind(ctx, 0, &all)
    }

    /// One invocation per listed block, sized by the device.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        group: &wgpu::BindGroup,
        touched: &TouchedList,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        self.kernel
            .dispatch_indirect(encoder, &[group], &touched.args, 4, timestamps);
    }
}
