//! The ray marcher: owns shaders/raymarch.wgsl; `raymarch_cpu` is its CPU twin.
//!
//! Per ray, front to back at a fixed step inside the grid box: trilinear raw density, DVGO alpha
//! `1 - exp(-softplus(raw + shift) * step / voxel_size)`, weight `w = T * alpha`, then
//! opacity = sum w, depth = sum w t, values = sum w v, and `T *= 1 - alpha` until `T < t_stop`.
//! Samples on the ray's lattice (`field::lattice`) whose occupancy cell (`field::occupancy`,
//! built from the same density) has no voxel at or above `MarchSettings::skip_alpha` are
//! jumped over: each would add at most that alpha, so a low threshold changes the figures by
//! float noise while the march touches only the occupied cells.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

use super::lattice::Lattice;
use super::occupancy::{
    DEFAULT_CELL, OccupancyBuildParams, OccupancyBuilder, OccupancyParams, occupancy_cpu,
};
use crate::field::FieldError;
use crate::field::grid::{DenseGrid, GridParams};
use crate::field::ray::{GpuRay, softplus};
use crate::gpu::constants::MAX_RAY_CHANNELS;
use crate::gpu::kernel::Kernel;
use crate::gpu::{GpuContext, GpuError, buffers};

/// How rays are sampled and composited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarchSettings {
    /// Metres between samples (DVGO: 0.5 voxel).
    pub step: f32,
    /// Added to raw density before softplus: log(1 / (1 - alpha_init) - 1).
    pub shift: f32,
    /// Early termination once transmittance drops below this.
    pub t_stop: f32,
    pub max_samples: u32,
    /// Occupancy cells whose every voxel has an alpha (per step) below this are skipped by the
    /// marchers that take an occupancy grid (ray marcher, visibility); 0 skips nothing.
    pub skip_alpha: f32,
}

/// The default `skip_alpha`: a skipped sample adds under 1e-5 of opacity (a ray crosses about
/// 150 lattice positions). Carved space (raw density -8: alpha about 2e-6 per half-voxel step)
/// and the space a fit has emptied lie below it; the fog a fit leaves in the carved hull
/// (1e-4 and up) does not. On a 1,000-step fit of noisy stacked_cups 17% of the cells are
/// marched at 1e-5 (15% at the fit's own 1e-4, all of them at 1e-6).
pub const DEFAULT_SKIP_ALPHA: f32 = 1e-5;

impl MarchSettings {
    /// DVGO's defaults for a grid of `voxel_size`: half-voxel steps, alpha_init 1e-2.
    pub fn for_voxel(voxel_size: f32) -> Self {
        Self {
            step: 0.5 * voxel_size,
            shift: (1.0f32 / (1.0 - 1e-2) - 1.0).ln(),
            t_stop: 1e-4,
            max_samples: 4096,
            skip_alpha: DEFAULT_SKIP_ALPHA,
        }
    }

    /// How the occupancy grid that these settings skip by is built from a density grid.
    pub fn occupancy_build(&self, grid: GridParams) -> OccupancyBuildParams {
        OccupancyBuildParams {
            grid,
            occ: OccupancyParams::for_grid(&grid, DEFAULT_CELL),
            shift: self.shift,
            interval: self.step / grid.voxel_size,
            threshold: self.skip_alpha,
            density_stride: 1,
        }
    }
}

/// Keep in sync with `MarchParams` in shaders/raymarch.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct MarchParams {
    pub grid: GridParams,
    pub occ: OccupancyParams,
    pub n_rays: u32,
    pub channels: u32,
    pub step: f32,
    pub shift: f32,
    pub t_stop: f32,
    pub max_samples: u32,
    pub _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<MarchParams>() == 80);

/// Keep in sync with `RayResult` in shaders/raymarch.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RayResult {
    /// Sum of weights.
    pub opacity: f32,
    /// Sum of weight * t, metres (divide by opacity for the depth of the surface).
    pub depth: f32,
    /// Transmittance left after the last sample.
    pub transmittance: f32,
    /// Lattice positions up to termination, skipped ones included (what a dense march takes).
    pub samples: u32,
    /// Where the opacity reaches 0.5 (metres along the ray, linear within the sample), 0 if
    /// it never does: the surface depth that fog in front of or behind it does not shift.
    pub median_depth: f32,
}
const _: () = assert!(std::mem::size_of::<RayResult>() == 20);

/// Results per ray and `channels` composited values per ray.
#[derive(Debug, Clone, PartialEq)]
pub struct MarchOutput {
    pub results: Vec<RayResult>,
    pub values: Vec<f32>,
}

fn check_inputs(density: &DenseGrid, values: Option<&DenseGrid>) -> Result<usize, FieldError> {
    if density.channels != 1 {
        return Err(FieldError::Channels {
            what: "density grid",
            got: density.channels,
            max: 1,
        });
    }
    let Some(v) = values else { return Ok(0) };
    if v.params != density.params {
        return Err(FieldError::GridMismatch("value grid and density grid"));
    }
    if v.channels > MAX_RAY_CHANNELS as usize {
        let max = MAX_RAY_CHANNELS as usize;
        return Err(FieldError::Channels {
            what: "value grid",
            got: v.channels,
            max,
        });
    }
    Ok(v.channels)
}

/// CPU twin of the kernel: same operations in the same order, one ray at a time (rayon),
/// skipping by `occupancy_cpu` of the same density.
pub fn raymarch_cpu(
    density: &DenseGrid,
    values: Option<&DenseGrid>,
    rays: &[GpuRay],
    s: &MarchSettings,
) -> Result<MarchOutput, FieldError> {
    use rayon::prelude::*;
    let channels = check_inputs(density, values)?;
    let g = &density.params;
    let build = s.occupancy_build(*g);
    let occupancy = occupancy_cpu(&build, &density.data);
    let interval = s.step / g.voxel_size;
    let per_ray: Vec<(RayResult, Vec<f32>)> = rays
        .par_iter()
        .map(|ray| {
            let ray_span = (Vec3::from(ray.origin), Vec3::from(ray.dir));
            let walk = Lattice::for_ray(g, ray_span, (ray.t_min, ray.t_max), s.step, s.max_samples);
            let next = |k: u32| walk.next_occupied(&build.occ, g, &occupancy, k).0;
            let mut acc = vec![0.0f32; channels];
            let mut r = RayResult {
                opacity: 0.0,
                depth: 0.0,
                transmittance: 1.0,
                samples: walk.count,
                median_depth: 0.0,
            };
            let mut k = next(0);
            while k < walk.count {
                let t = walk.t(k);
                let (index, weight) = g.trilinear_corners(walk.point(k));
                let mut raw = 0.0;
                for j in 0..8 {
                    raw += weight[j] * density.data[index[j]];
                }
                let alpha = 1.0 - (-softplus(raw + s.shift) * interval).exp();
                let w = r.transmittance * alpha;
                if r.opacity < 0.5 && r.opacity + w >= 0.5 {
                    r.median_depth = t + s.step * ((0.5 - r.opacity) / w - 0.5);
                }
                r.opacity += w;
                r.depth += w * t;
                if let Some(v) = values {
                    for (c, a) in acc.iter_mut().enumerate() {
                        let mut x = 0.0;
                        for j in 0..8 {
                            x += weight[j] * v.data[index[j] * channels + c];
                        }
                        *a += w * x;
                    }
                }
                r.transmittance *= 1.0 - alpha;
                if r.transmittance < s.t_stop {
                    r.samples = k + 1;
                    break;
                }
                k = next(k + 1);
            }
            (r, acc)
        })
        .collect();
    let mut out = MarchOutput {
        results: Vec::with_capacity(rays.len()),
        values: Vec::new(),
    };
    for (r, acc) in per_ray {
        out.results.push(r);
        out.values.extend(acc);
    }
    Ok(out)
}

/// The GPU ray marcher.
pub struct RayMarcher {
    kernel: Kernel,
    occupancy: OccupancyBuilder,
}

/// Inputs uploaded once, outputs allocated: a job that can be dispatched repeatedly.
pub struct MarchJob {
    /// Builds the occupancy grid from the density (run before each march).
    occupancy_group: wgpu::BindGroup,
    cells: u32,
    bind_group: wgpu::BindGroup,
    results: wgpu::Buffer,
    ray_values: wgpu::Buffer,
    n_rays: u32,
    channels: u32,
}

impl MarchJob {
    pub fn n_rays(&self) -> u32 {
        self.n_rays
    }
}

impl RayMarcher {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "raymarch")?,
            occupancy: OccupancyBuilder::new(ctx)?,
        })
    }

    pub fn prepare(
        &self,
        ctx: &GpuContext,
        density: &DenseGrid,
        values: Option<&DenseGrid>,
        rays: &[GpuRay],
        s: &MarchSettings,
    ) -> Result<MarchJob, FieldError> {
        let channels = check_inputs(density, values)?;
        let n_rays = u32::try_from(rays.len()).map_err(|_| FieldError::TooMany("rays"))?;
        let build = s.occupancy_build(density.params);
        let params = MarchParams {
            grid: density.params,
            occ: build.occ,
            n_rays,
            channels: channels as u32,
            step: s.step,
            shift: s.shift,
            t_stop: s.t_stop,
            max_samples: s.max_samples,
            _pad: [0; 2],
        };
        let params = buffers::uniform(ctx, "march params", &params);
        let density_buf = buffers::upload(ctx, "density", &density.data)?;
        let values_buf = buffers::upload(ctx, "values", values.map_or(&[][..], |v| &v.data))?;
        let rays_buf = buffers::upload(ctx, "rays", rays)?;
        let build_params = buffers::uniform(ctx, "occupancy build params", &build);
        let cells = build.occ.cell_count();
        let occupancy = buffers::zeroed(ctx, "occupancy", cells as u64 * 4)?;
        let occupancy_group = self
            .occupancy
            .bind(ctx, &build_params, &density_buf, &occupancy);
        let results = buffers::output(
            ctx,
            "ray results",
            (rays.len() * size_of::<RayResult>()) as u64,
        )?;
        let ray_values = buffers::output(ctx, "ray values", (rays.len() * channels) as u64 * 4)?;
        let bind_group = self.kernel.bind(
            ctx,
            0,
            &[
                &params,
                &density_buf,
                &values_buf,
                &rays_buf,
                &results,
                &ray_values,
                &occupancy,
            ],
        );
        Ok(MarchJob {
            occupancy_group,
            cells: cells as u32,
            bind_group,
            results,
            ray_values,
            n_rays,
            channels: channels as u32,
        })
    }

    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        job: &MarchJob,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        self.occupancy
            .encode(encoder, &job.occupancy_group, job.cells);
        self.kernel
            .dispatch_1d(encoder, &[&job.bind_group], job.n_rays, timestamps);
    }

    pub fn read(&self, ctx: &GpuContext, job: &MarchJob) -> Result<MarchOutput, FieldError> {
        let n = job.n_rays as usize;
        Ok(MarchOutput {
            results: buffers::read_back(ctx, &job.results, n)?,
            values: buffers::read_back(ctx, &job.ray_values, n * job.channels as usize)?,
        })
    }

    /// Upload, dispatch and read back in one call.
    ///
    /// A value grid too large for one storage binding is marched in groups of channels that
    /// each fit one, and the groups' values are interleaved back per ray.
    pub fn march(
        &self,
        ctx: &GpuContext,
        density: &DenseGrid,
        values: Option<&DenseGrid>,
        rays: &[GpuRay],
        s: &MarchSettings,
    ) -> Result<MarchOutput, FieldError> {
        let limit = crate::gpu::split::SplitLayout::device_limit(ctx);
        self.march_within(ctx, density, values, rays, s, limit)
    }

    /// `march` with value bindings of at most `limit` bytes.
    pub fn march_within(
        &self,
        ctx: &GpuContext,
        density: &DenseGrid,
        values: Option<&DenseGrid>,
        rays: &[GpuRay],
        s: &MarchSettings,
        limit: u64,
    ) -> Result<MarchOutput, FieldError> {
        // no rays (a frame with no object pixel): nothing to march, and no zero-sized binding
        if rays.is_empty() {
            check_inputs(density, values)?;
            return Ok(MarchOutput {
                results: Vec::new(),
                values: Vec::new(),
            });
        }
        if let Some(v) = values.filter(|v| v.data.len() as u64 * 4 > limit) {
            let per_channel = v.params.voxel_count() as u64 * 4;
            let group = (limit / per_channel) as usize;
            if group == 0 {
                return Err(GpuError::BindingTooLarge {
                    what: "one channel of the value grid".into(),
                    needed: per_channel,
                    limit,
                }
                .into());
            }
            let mut out: Option<MarchOutput> = None;
            let mut per_ray = vec![0.0; rays.len() * v.channels];
            for first in (0..v.channels).step_by(group) {
                let channels: Vec<usize> = (first..(first + group).min(v.channels)).collect();
                let part = v.select_channels(&channels);
                let marched = self.march_within(ctx, density, Some(&part), rays, s, limit)?;
                for (r, values) in marched.values.chunks_exact(channels.len()).enumerate() {
                    per_ray[r * v.channels + first..][..channels.len()].copy_from_slice(values);
                }
                out.get_or_insert(marched);
            }
            let mut out = out.expect("at least one channel group");
            out.values = per_ray;
            return Ok(out);
        }
        let job = self.prepare(ctx, density, values, rays, s)?;
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        self.encode(&mut encoder, &job, None);
        ctx.queue.submit([encoder.finish()]);
        self.read(ctx, &job)
    }
}
