//! The order of a batch for the geometry step: owns shaders/live_rays.wgsl (each ray's first
//! occupied lattice index and its count of occupied positions, and the rays per bucket of that
//! count) and shaders/live_rays_order.wgsl (the order from them); `live_rays_cpu` is the twin of
//! both. Live rays (whose lattice meets an occupied cell) come first, those with the most
//! occupied positions first, so that the step's SIMD groups hold rays of like length; dead ones
//! come last. Nothing a ray computes changes, except under selective finetuning: a ray whose
//! occupied samples are all far from every trainable voxel (no `CELL_NEAR_TRAINABLE` cell) is
//! dead as well, its gradient changing nothing.

use glam::Vec3;

use super::geometry_step::{GeometryParams, TrainRay};
use super::lattice::Lattice;
use crate::field::FieldError;
use crate::gpu::constants::{CELL_NEAR_TRAINABLE, RAY_BUCKETS};
use crate::gpu::kernel::Kernel;
use crate::gpu::timing::GpuTimer;
use crate::gpu::{GpuContext, buffers};

/// What the first pass finds on one ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayWalk {
    /// The first occupied lattice index; the lattice's length for a ray with no occupied
    /// sample or none in a cell that the trainable-cell mask marks near a trainable voxel.
    pub first: u32,
    /// Occupied lattice positions from `first` on (0 for a dead ray), terminated or not: the
    /// sort key, known before the march.
    pub samples: u32,
}

/// The first pass on one ray.
pub fn ray_walk(
    p: &GeometryParams,
    occupancy: &[u32],
    trainable_cells: &[u32],
    ray: &TrainRay,
) -> RayWalk {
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
    if useful >= walk.count {
        return RayWalk {
            first: walk.count,
            samples: 0,
        };
    }
    // a cell at a time, as the kernel counts: the samples of [j, after) all lie in cell c
    let (mut samples, mut j) = (0, first);
    while j < walk.count {
        let c = p.occ.cell_coords(&p.grid, walk.point(j));
        let after = walk.after_cell(&p.occ, &p.grid, c, j);
        if occupancy[p.occ.cell_index(c)] != 0 {
            samples += after - j;
        }
        j = after;
    }
    RayWalk { first, samples }
}

/// The bucket of a ray with `samples` occupied positions: the most first, dead rays (0) last.
/// Twin of `ray_bucket` in shaders/shared/train_batch.wgsl.
pub fn ray_bucket(samples: u32) -> u32 {
    RAY_BUCKETS - 1 - samples.min(RAY_BUCKETS - 1)
}

/// What the passes compute for a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOrder {
    /// Ray indices by bucket (`ray_bucket`), ascending inside each bucket (the kernel places
    /// them in any order there): the live rays, most occupied positions first, then the dead.
    pub order: Vec<u32>,
    /// Per ray, its first occupied lattice index.
    pub first: Vec<u32>,
    /// Per ray, its occupied lattice positions (0 for a dead ray).
    pub samples: Vec<u32>,
    /// How many rays are live: `order[..live]`.
    pub live: usize,
}

impl LiveOrder {
    /// From each ray's walk: the order by bucket, ascending inside each bucket.
    fn from_walks(walks: &[RayWalk]) -> Self {
        let mut order: Vec<u32> = (0..walks.len() as u32).collect();
        order.sort_by_key(|&i| ray_bucket(walks[i as usize].samples));
        LiveOrder {
            order,
            first: walks.iter().map(|w| w.first).collect(),
            samples: walks.iter().map(|w| w.samples).collect(),
            live: walks.iter().filter(|w| w.samples > 0).count(),
        }
    }
}

/// CPU twin of both passes, in parallel over rays.
pub fn live_rays_cpu(
    p: &GeometryParams,
    occupancy: &[u32],
    trainable_cells: &[u32],
    rays: &[TrainRay],
) -> LiveOrder {
    use rayon::prelude::*;
    let walks: Vec<RayWalk> = rays
        .par_iter()
        .map(|r| ray_walk(p, occupancy, trainable_cells, r))
        .collect();
    LiveOrder::from_walks(&walks)
}

/// The two kernels with their per-batch outputs.
pub struct LiveRays {
    walk: Kernel,
    place: Kernel,
    /// Ray indices, live first.
    pub order: wgpu::Buffer,
    /// Per ray, its first occupied lattice index.
    pub first: wgpu::Buffer,
    samples: wgpu::Buffer,
    /// Rays per bucket, and rays placed per bucket so far.
    buckets: wgpu::Buffer,
    placed: wgpu::Buffer,
    max_rays: usize,
}

/// The bind groups of the two passes over one batch's buffers.
pub struct LiveGroups {
    walk: wgpu::BindGroup,
    place: wgpu::BindGroup,
}

impl LiveRays {
    /// For batches of up to `rays` rays.
    pub fn new(ctx: &GpuContext, rays: usize) -> Result<Self, FieldError> {
        let bytes = rays.max(1) as u64 * 4;
        let bucket_bytes = RAY_BUCKETS as u64 * 4;
        Ok(Self {
            walk: Kernel::new(ctx, "live_rays")?,
            place: Kernel::new(ctx, "live_rays_order")?,
            order: buffers::zeroed(ctx, "ray order", bytes)?,
            first: buffers::zeroed(ctx, "first occupied sample", bytes)?,
            samples: buffers::zeroed(ctx, "occupied samples per ray", bytes)?,
            buckets: buffers::zeroed(ctx, "rays per bucket", bucket_bytes)?,
            placed: buffers::zeroed(ctx, "rays placed per bucket", bucket_bytes)?,
            max_rays: rays,
        })
    }

    /// Bind groups over the geometry step's (params, rays, occupancy), these passes' outputs
    /// and the optimiser's trainable-cell mask.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        [params, rays, occupancy]: [&wgpu::Buffer; 3],
        trainable_cells: &wgpu::Buffer,
    ) -> LiveGroups {
        let walk = [
            params,
            rays,
            occupancy,
            &self.first,
            &self.samples,
            &self.buckets,
            trainable_cells,
        ];
        let place = [
            params,
            &self.samples,
            &self.buckets,
            &self.placed,
            &self.order,
        ];
        LiveGroups {
            walk: self.walk.bind(ctx, 0, &walk),
            place: self.place.bind(ctx, 0, &place),
        }
    }

    /// Records both passes over `rays` rays, timed as one.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        groups: &LiveGroups,
        rays: u32,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        encoder.clear_buffer(&self.buckets, 0, None);
        encoder.clear_buffer(&self.placed, 0, None);
        let walk = GpuTimer::spread(timestamps.clone(), 0, 2);
        self.walk.dispatch_1d(encoder, &[&groups.walk], rays, walk);
        let place = GpuTimer::spread(timestamps, 1, 2);
        self.place
            .dispatch_1d(encoder, &[&groups.place], rays, place);
    }

    /// The number of live rays of the last batch (all but the last bucket's), for tests and
    /// tools.
    pub fn live_count(&self, ctx: &GpuContext) -> Result<u32, FieldError> {
        let buckets = buffers::read_back::<u32>(ctx, &self.buckets, RAY_BUCKETS as usize)?;
        Ok(buckets[..buckets.len() - 1].iter().sum())
    }

    /// Upload, run once, read back (for tests and tools): the order with each run of one bucket
    /// sorted ascending, as the twin gives it (a ray out of its bucket's place stays out).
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
        let samples: Vec<u32> = buffers::read_back(ctx, &self.samples, rays.len())?;
        let bucket = |i: &u32| samples.get(*i as usize).map(|&n| ray_bucket(n));
        for run in order.chunk_by_mut(|a, b| bucket(a) == bucket(b)) {
            run.sort_unstable();
        }
        Ok(LiveOrder {
            order,
            first: buffers::read_back(ctx, &self.first, rays.len())?,
            samples,
            live,
        })
    }
}
