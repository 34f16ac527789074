//! The order of a batch for the geometry step: owns shaders/live_rays.wgsl; `live_rays_cpu` is
//! its twin. Live rays (whose lattice meets an occupied cell) come first and dead ones after,
//! so that the step's SIMD groups hold one kind only; each ray's first occupied lattice index
//! comes with it, so the step starts its walk there. Nothing a ray computes changes, except
//! under selective finetuning: a ray whose occupied samples are all far from every trainable
//! voxel (no `CELL_NEAR_TRAINABLE` cell) is dead as well, its gradient changing nothing.

use glam::Vec3;

use super::geometry_step::{GeometryParams, TrainRay};
use super::lattice::Lattice;
use crate::field::FieldError;
use crate::gpu::constants::CELL_NEAR_TRAINABLE;
use crate::gpu::kernel::Kernel;
use crate::gpu::{GpuContext, buffers};

/// Each ray's first occupied lattice index, and its lattice's length: the length for a ray
/// with no occupied sample or none in a cell that `trainable_cells` marks near a trainable
/// voxel.
pub fn first_occupied(
    p: &GeometryParams,
    occupancy: &[u32],
    trainable_cells: &[u32],
    ray: &TrainRay,
) -> (u32, u32) {
    let walk = Lattice::for_ray(
        &p.grid,
        (Vec3::from(ray.origin), Vec3::from(ray.dir)),
        (ray.t_min, ray.t_max),
        p.step,
        p.max_samples,
    );
    let first = walk.next_occupied(&p.occ, &p.grid, occupancy, 0).0;
    let mut useful = first;
    while useful < walk.count {
        let c = p.occ.cell_coords(&p.grid, walk.point(useful));
        if trainable_cells[p.occ.cell_index(c)] & CELL_NEAR_TRAINABLE != 0 {
            break;
        }
        let next = walk.after_cell(&p.occ, &p.grid, c, useful);
        useful = walk.next_occupied(&p.occ, &p.grid, occupancy, next).0;
    }
    let first = if useful < walk.count {
        first
    } else {
        walk.count
    };
    (first, walk.count)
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

/// CPU twin, in parallel over rays.
pub fn live_rays_cpu(
    p: &GeometryParams,
    occupancy: &[u32],
    trainable_cells: &[u32],
    rays: &[TrainRay],
) -> LiveOrder {
    use rayon::prelude::*;
    let walks: Vec<(u32, u32)> = rays
        .par_iter()
        .map(|r| first_occupied(p, occupancy, trainable_cells, r))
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
    max_rays: usize,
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
            max_rays: rays,
        })
    }

    /// Bind group over the geometry step's (params, rays, occupancy), this pass's outputs and
    /// the optimiser's trainable-cell mask.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        [params, rays, occupancy]: [&wgpu::Buffer; 3],
        trainable_cells: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        let all = [
            params,
            rays,
            occupancy,
            &self.order,
            &self.first,
            &self.counts,
            trainable_cells,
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

    /// Upload, run once, read back (for tests and tools): the order with each kind sorted
    /// ascending, as the twin gives it.
    pub fn run(
        &self,
        ctx: &GpuContext,
        p: &GeometryParams,
        [occupancy, trainable_cells]: [&[u32]; 2],
        rays: &[TrainRay],
    ) -> Result<LiveOrder, FieldError> {
        if rays.len() > self.max_rays {
            return Err(FieldError::BatchTooLarge {
                rays: rays.len(),
                max: self.max_rays,
            });
        }
        let params = buffers::uniform(ctx, "geometry params", p);
        let rays_buf = buffers::upload(ctx, "train rays", rays)?;
        let occupancy = buffers::upload(ctx, "occupancy", occupancy)?;
        let trainable_cells = buffers::upload(ctx, "trainable cells", trainable_cells)?;
        let group = self.bind(ctx, [&params, &rays_buf, &occupancy], &trainable_cells);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        self.encode(&mut encoder, &group, rays.len() as u32, None);
        ctx.queue.submit([encoder.finish()]);
        let live = self.live_count(ctx)? as usize;
        let mut order: Vec<u32> = buffers::read_back(ctx, &self.order, rays.len())?;
        let (live_part, dead_part) = order.split_at_mut(live.min(rays.len()));
        live_part.sort_unstable();
        dead_part.sort_unstable();
        Ok(LiveOrder {
            order,
            first: buffers::read_back(ctx, &self.first, rays.len())?,
            live,
        })
    }
}
