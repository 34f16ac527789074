//! One compute pipeline per kernel, built from its WGSL file, and 1D dispatch folding.

use super::constants::{MAX_WORKGROUPS_PER_DIM, WORKGROUP_SIZE};
use super::shaders::{self, NATIVE_F32_ATOMIC};
use super::{FloatAtomics, GpuContext, GpuError};

/// A compiled kernel (entry point `main`, bind group 0 laid out from the shader).
pub struct Kernel {
    pub name: &'static str,
    pub pipeline: wgpu::ComputePipeline,
    pub float_atomics: FloatAtomics,
}

impl Kernel {
    /// Builds `name` with the context's float-atomic mode.
    pub fn new(ctx: &GpuContext, name: &'static str) -> Result<Self, GpuError> {
        Self::with_atomics(ctx, name, ctx.float_atomics)
    }

    /// Builds `name` with a chosen float-atomic mode (tests exercise both).
    pub fn with_atomics(
        ctx: &GpuContext,
        name: &'static str,
        float_atomics: FloatAtomics,
    ) -> Result<Self, GpuError> {
        Self::variant(ctx, name, float_atomics, &Variant::default())
    }

    /// Builds a variant of `name`: extra defines (each in build.rs `DEFINE_SETS`) and values of
    /// its `override` constants, so that a uniform choice costs nothing inside the kernel.
    pub fn variant(
        ctx: &GpuContext,
        name: &'static str,
        float_atomics: FloatAtomics,
        variant: &Variant,
    ) -> Result<Self, GpuError> {
        if float_atomics == FloatAtomics::Native
            && !ctx.has_feature(wgpu::Features::SHADER_FLOAT32_ATOMIC)
        {
            return Err(GpuError::MissingFeature {
                what: format!("kernel `{name}` with native float atomics"),
                feature: "SHADER_FLOAT32_ATOMIC",
                adapter: ctx.summary.name.clone(),
            });
        }
        let mut defines = variant.defines.clone();
        if float_atomics == FloatAtomics::Native {
            defines.push(NATIVE_F32_ATOMIC);
        }
        let source = shaders::expand(name, &defines)?;
        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = ctx
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(name),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        let pipeline = ctx
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(name),
                layout: None,
                module: &module,
                entry_point: Some("main"),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &variant.constants,
                    ..Default::default()
                },
                cache: None,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation {
                what: format!("kernel `{name}`"),
                message: e.to_string(),
            });
        }
        Ok(Self {
            name,
            pipeline,
            float_atomics,
        })
    }

    /// A bind group for `group` from buffers in binding order (group 1 is the gradient buffer
    /// of kernels that import shared/grad_atomics.wgsl).
    pub fn bind(&self, ctx: &GpuContext, group: u32, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let entries: Vec<_> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.name),
            layout: &self.pipeline.get_bind_group_layout(group),
            entries: &entries,
        })
    }

    /// Records one dispatch over `n` invocations with bind groups 0, 1, ... , optionally timed.
    pub fn dispatch_1d(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bind_groups: &[&wgpu::BindGroup],
        n: u32,
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let mut pass = self.pass(encoder, bind_groups, timestamp_writes);
        let (x, y) = workgroups_1d(n);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records one dispatch whose workgroup counts the device wrote into `args` at `offset`
    /// (three u32: x, y, z), optionally timed.
    pub fn dispatch_indirect(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bind_groups: &[&wgpu::BindGroup],
        args: &wgpu::Buffer,
        offset: u64,
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let mut pass = self.pass(encoder, bind_groups, timestamp_writes);
        pass.dispatch_workgroups_indirect(args, offset);
    }

    /// A compute pass with this kernel's pipeline and bind groups 0, 1, ... set.
    fn pass<'e>(
        &self,
        encoder: &'e mut wgpu::CommandEncoder,
        bind_groups: &[&wgpu::BindGroup],
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) -> wgpu::ComputePass<'e> {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(self.name),
            timestamp_writes,
        });
        pass.set_pipeline(&self.pipeline);
        for (i, group) in bind_groups.iter().enumerate() {
            pass.set_bind_group(i as u32, *group, &[]);
        }
        pass
    }
}

/// Compile-time choices of a kernel build: defines and `override` constant values.
#[derive(Debug, Clone, Default)]
pub struct Variant {
    pub defines: Vec<&'static str>,
    pub constants: Vec<(&'static str, f64)>,
}

/// A kernel that accumulates into a gradient buffer: its inputs in bind group 0, the gradient
/// buffer alone in bind group 1 (`shaders/shared/grad_atomics.wgsl`).
pub struct GradKernel {
    pub kernel: Kernel,
}

impl GradKernel {
    pub fn new(
        ctx: &GpuContext,
        name: &'static str,
        float_atomics: FloatAtomics,
    ) -> Result<Self, GpuError> {
        Self::variant(ctx, name, float_atomics, &Variant::default())
    }

    pub fn variant(
        ctx: &GpuContext,
        name: &'static str,
        float_atomics: FloatAtomics,
        variant: &Variant,
    ) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::variant(ctx, name, float_atomics, variant)?,
        })
    }

    /// Bind groups over `inputs` (in binding order) and `grads`.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        inputs: &[&wgpu::Buffer],
        grads: &wgpu::Buffer,
    ) -> [wgpu::BindGroup; 2] {
        self.bind_split(ctx, inputs, &[grads])
    }

    /// Bind groups over `inputs` and a gradient split across several bindings (gpu::split).
    pub fn bind_split(
        &self,
        ctx: &GpuContext,
        inputs: &[&wgpu::Buffer],
        grads: &[&wgpu::Buffer],
    ) -> [wgpu::BindGroup; 2] {
        [
            self.kernel.bind(ctx, 0, inputs),
            self.kernel.bind(ctx, 1, grads),
        ]
    }

    /// Records one dispatch over `n` invocations.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        groups: &[wgpu::BindGroup; 2],
        n: u32,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        self.kernel
            .dispatch_1d(encoder, &[&groups[0], &groups[1]], n, timestamps);
    }
}

/// Workgroup counts (x, y) covering `n` invocations; shaders recover the flat index with
/// `flat_index` (shaders/shared/ray.wgsl). Folds into 2D past 65,535 workgroups.
pub fn workgroups_1d(n: u32) -> (u32, u32) {
    let groups = n.div_ceil(WORKGROUP_SIZE).max(1);
    if groups <= MAX_WORKGROUPS_PER_DIM {
        (groups, 1)
    } else {
        let y = groups.div_ceil(MAX_WORKGROUPS_PER_DIM);
        (groups.div_ceil(y), y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folded_dispatch_covers_every_invocation() {
        for n in [1, 63, 64, 65, 4_194_240, 4_194_241, 100_000_000] {
            let (x, y) = workgroups_1d(n);
            assert!(x <= MAX_WORKGROUPS_PER_DIM && y <= MAX_WORKGROUPS_PER_DIM);
            assert!(
                x as u64 * y as u64 * WORKGROUP_SIZE as u64 >= n as u64,
                "n = {n}"
            );
        }
    }
}
