//! The order of a batch for the geometry step: owns shaders/live_rays.wgsl; `live_rays_cpu` is
//! its twin. Live rays (whose lattice meets an occupied cell) come first and dead ones after,
//! so that the step's SIMD groups hold one kind only; each ray's first occupied lattice index
//! comes with it, so the step starts its walk there. Nothing a ray computes changes.

use glam::Vec3;

use super::FieldError;
use super::geometry_step::{GeometryParams, TrainRay};
use super::lattice::Lattice;
use crate::gpu::kernel::Kernel;
use crate::gpu::{GpuContext, buffers};

/// Each ray's first occupied lattice index (its lattice's length when there is none).
pub fn first_occupied(p: &GeometryParams, occupancy: &[u32], ray: &TrainRay) -> (u32, u32) {
    let walk = Lattice::for_ray(
        &p.grid,
        (Vec3::from(ray.origin), Vec3::from(ray.dir)),
        (ray.t_min, ray.t_max),
        p.step,
        p.max_samples,
    );
    (
        walk.next_occupied(&p.occ, &p.grid, occupancy, 0).0,
        walk.count,
    )
}

/// What the pass computes for a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOrder {
    /// Ray indices, the live rays ascending then the dead ones ascending (the kernel appends
    /// each kind in any order).
    pub order: Vec<u32>,
    /// Per ray, its first occupied lattice index.
    pub first: Vec<u32>,
    /// How many rays are live: `order[..live]`.
    pub live: usize,
}

/// CPU twin.
pub fn live_rays_cpu(p: &GeometryParams, occupancy: &[u32], rays: &[TrainRay]) -> LiveOrder {
    let walks: Vec<(u32, u32)> = rays
        .iter()
        .map(|r| first_occupied(p, occupancy, r))
        .collect();
    let is_live = |i: &u32| walks[*i as usize].0 < walks[*i as usize].1;
    let all = 0..rays.len() as u32;
    let mut order: Vec<u32> = all.clone().filter(is_live).collect();
    let live = order.len();
    order.extend(all.filter(|i| !is_live(i)));
    LiveOrder {
        order,
        first: walks.iter().map(|w| w.0).collect(),
        live,
    }
}

/// The kernel with its per-batch outputs.
pub struct LiveRays {
    kernel: Kernel,
    /// Ray indices, live first.
    pub order: wgpu::Buffer,
    /// Per ray, its first occupied lattice index.
    pub first: wgpu::Buffer,
    counts: wgpu::Buffer,
}

impl LiveRays {
    /// For batches of up to `rays` rays.
    pub fn new(ctx: &GpuContext, rays: usize) -> Result<Self, FieldError> {
        let bytes = rays.max(1) as u64 * 4;
        Ok(Self {
            kernel: Kernel::new(ctx, "live_rays")?,
            order: buffers::zeroed(ctx, "ray order", bytes)?,
            first: buffers::zeroed(ctx, "first occupied sample", bytes)?,
            counts: buffers::zeroed(ctx, "live and dead rays", 8)?,
        })
    }

    /// Bind group over the geometry step's (params, rays, occupancy) and this pass's outputs.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        params: &wgpu::Buffer,
        rays: &wgpu::Buffer,
        occupancy: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        let all = [
            params,
            rays,
            occupancy,
            &self.order,
            &self.first,
            &self.counts,
        ];
        self.kernel.bind(ctx, 0, &all)
    }

    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        group: &wgpu::BindGroup,
        rays: u32,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        encoder.clear_buffer(&self.counts, 0, None);
        self.kernel.dispatch_1d(encoder, &[group], rays, timestamps);
    }

    /// The number of live rays of the last batch, for tests and tools.
    pub fn live_count(&self, ctx: &GpuContext) -> Result<u32, FieldError> {
        Ok(buffers::read_back::<u32>(ctx, &self.counts, 2)?[0])
    }
}
