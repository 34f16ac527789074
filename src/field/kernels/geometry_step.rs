//! One geometry training step: owns shaders/geometry_step.wgsl; `geometry_step_cpu` is its twin.
//! `GeometryParams` and `TrainRay` are the twins of shaders/shared/train_batch.wgsl.
//! Forward march, per-ray losses (mask, normal, background, consistency, distortion) and the backward replay, fused per
//! ray; see the shader's header for the exact losses.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

use super::active_cells::all_trainable;
use super::lattice::Lattice;
use super::live_rays::{LiveGroups, LiveRays, ray_bucket, ray_walk};
use super::occupancy::OccupancyParams;
use super::raymarch::MarchSettings;
use crate::field::grid::GridParams;
use crate::field::ray::softplus;
use crate::field::{FieldError, GeometryField};
use crate::gpu::kernel::GradKernel;
use crate::gpu::timing::GpuTimer;
use crate::gpu::{FloatAtomics, GpuContext, buffers};

/// Loss weights before normalisation by ray counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryWeights {
    pub mask: f32,
    pub normal: f32,
    pub background: f32,
    /// Density-normal consistency (the paper's Eq. 2).
    pub consistency: f32,
    /// Distortion (mip-NeRF 360's), in voxel units along the ray.
    pub distortion: f32,
    /// Scale of the normal loss's gradient into the density (1 = its true gradient).
    pub normal_to_density: f32,
}

impl Default for GeometryWeights {
    fn default() -> Self {
        Self {
            mask: 1.0,
            normal: 0.1,
            background: 0.01,
            consistency: 0.0,
            distortion: 0.0,
            normal_to_density: 1.0,
        }
    }
}

/// Keep in sync with `TrainRay` in shaders/shared/train_batch.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct TrainRay {
    pub origin: [f32; 3],
    pub t_min: f32,
    pub dir: [f32; 3],
    pub t_max: f32,
    /// Observed normal in the world frame, unit; zero where unknown.
    pub normal: [f32; 3],
    /// 1 where some mask level labels the pixel, 0 for background.
    pub labelled: f32,
}
const _: () = assert!(std::mem::size_of::<TrainRay>() == 48);

impl TrainRay {
    /// Labelled, with an observed normal: the rays of the normal and consistency losses.
    pub fn has_normal(&self) -> bool {
        self.labelled > 0.5 && Vec3::from(self.normal).length_squared() > 0.5
    }
}

/// Keep in sync with `RayLoss` in shaders/geometry_step.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct RayLoss {
    pub mask: f32,
    pub normal: f32,
    pub background: f32,
    pub consistency: f32,
    pub distortion: f32,
    pub opacity: f32,
}
const _: () = assert!(std::mem::size_of::<RayLoss>() == 24);

/// Keep in sync with `GeometryParams` in shaders/shared/train_batch.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GeometryParams {
    pub grid: GridParams,
    pub occ: OccupancyParams,
    pub n_rays: u32,
    pub step: f32,
    pub shift: f32,
    pub t_stop: f32,
    pub max_samples: u32,
    pub w_mask: f32,
    pub w_normal: f32,
    pub w_background: f32,
    pub w_consistency: f32,
    pub w_distortion: f32,
    /// 1: the normal loss's gradient reaches the density; 0: it trains the normal grid only.
    pub normal_to_density: f32,
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<GeometryParams>() == 96);

impl GeometryParams {
    /// Weights become means: mask and distortion over all rays, normal and consistency over
    /// labelled rays with a normal, background over unlabelled rays.
    pub fn new(
        grid: GridParams,
        occ: OccupancyParams,
        s: &MarchSettings,
        w: &GeometryWeights,
        rays: &[TrainRay],
    ) -> Self {
        let labelled = |r: &&TrainRay| r.labelled > 0.5;
        let with_normal = rays.iter().filter(|r| r.has_normal()).count();
        let background = rays.len() - rays.iter().filter(labelled).count();
        let per = |weight: f32, n: usize| if n == 0 { 0.0 } else { weight / n as f32 };
        Self {
            grid,
            occ,
            n_rays: rays.len() as u32,
            step: s.step,
            shift: s.shift,
            t_stop: s.t_stop,
            max_samples: s.max_samples,
            w_mask: per(w.mask, rays.len()),
            w_normal: per(w.normal, with_normal),
            w_background: per(w.background, background),
            w_consistency: per(w.consistency, with_normal),
            w_distortion: per(w.distortion, rays.len()),
            normal_to_density: w.normal_to_density,
            _pad: 0,
        }
    }
}

/// Gradient of the raw density (1/m) from the sample's corners and their weight gradients `d`.
fn raw_gradient(field: &GeometryField, s: &Sample, d: &[Vec3; 8]) -> Vec3 {
    (0..8).map(|c| d[c] * field.values[s.index[c]]).sum()
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

struct Sample {
    raw: f32,
    k: Vec3,
    index: [usize; 8],
    weight: [f32; 8],
}

/// The sample at `p`; the normal channels only `with_normal` (a ray without an observed normal
/// has no normal loss, so its normal composite never matters and reads nothing).
fn sample_at(field: &GeometryField, p: Vec3, with_normal: bool) -> Sample {
    let nv = field.grid.voxel_count();
    let (index, weight) = field.grid.trilinear_corners(p);
    let f = &field.values;
    let mut s = Sample {
        raw: 0.0,
        k: Vec3::ZERO,
        index,
        weight,
    };
    for c in 0..8 {
        let v = index[c];
        s.raw += weight[c] * f[v];
        if with_normal {
            s.k += weight[c] * Vec3::new(f[nv + 3 * v], f[nv + 3 * v + 1], f[nv + 3 * v + 2]);
        }
    }
    s
}

/// CPU twin of one ray of the kernel: returns its losses and adds its gradient into `grads`.
pub fn geometry_ray_cpu(
    field: &GeometryField,
    p: &GeometryParams,
    occupancy: &[u32],
    ray: &TrainRay,
    grads: &mut [f32],
) -> RayLoss {
    let g = &p.grid;
    let (origin, dir, observed) = (
        Vec3::from(ray.origin),
        Vec3::from(ray.dir),
        Vec3::from(ray.normal),
    );
    let mut walk = Lattice::for_ray(
        g,
        (origin, dir),
        (ray.t_min, ray.t_max),
        p.step,
        p.max_samples,
    );
    let t0 = walk.t0;
    let interval = p.step / g.voxel_size;
    let sigmoid3 = |k: Vec3| Vec3::new(sigmoid(k.x), sigmoid(k.y), sigmoid(k.z));
    let labelled = ray.labelled > 0.5;
    let has_normal = labelled && observed.dot(observed) > 0.5;
    let consistent = has_normal && p.w_consistency > 0.0;

    let (mut transmittance, mut opacity, mut normal, mut sigma_sum) =
        (1.0f32, 0.0f32, Vec3::ZERO, 0.0f32);
    let mut density_grad = Vec3::ZERO;
    let (mut dist_w, mut dist_ws, mut dist_pairs, mut dist_sq) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    let next = |walk: &Lattice, k: u32| walk.next_occupied(&p.occ, g, occupancy, k).0;
    let mut k = next(&walk, 0);
    while k < walk.count {
        let x = walk.point(k);
        let s = sample_at(field, x, has_normal);
        let sigma = softplus(s.raw + p.shift);
        let alpha = 1.0 - (-sigma * interval).exp();
        let w = transmittance * alpha;
        opacity += w;
        normal += w * (2.0 * sigmoid3(s.k) - 1.0);
        sigma_sum += sigma;
        let s_i = (walk.t(k) - t0) / g.voxel_size;
        dist_pairs += w * (s_i * dist_w - dist_ws);
        dist_w += w;
        dist_ws += w * s_i;
        dist_sq += w * w;
        if consistent {
            density_grad += w
                * sigmoid(s.raw + p.shift)
                * raw_gradient(field, &s, &g.trilinear_weight_gradients(x));
        }
        transmittance *= 1.0 - alpha;
        if transmittance < p.t_stop {
            walk.count = k + 1; // early termination: the replay ends here too
            break;
        }
        k = next(&walk, k + 1);
    }

    let err = opacity - ray.labelled;
    let v_opacity = 2.0 * p.w_mask * err;
    let (mut v_normal, mut normal_loss) = (Vec3::ZERO, 0.0);
    if has_normal {
        let len = normal.length().max(1e-8);
        let cos_n = normal.dot(observed) / len;
        normal_loss = p.w_normal * (1.0 - cos_n);
        v_normal = -p.w_normal * (observed / len - cos_n * normal / (len * len));
    }
    let (mut v_grad, mut consistency) = (Vec3::ZERO, 0.0);
    if consistent {
        let len = density_grad.length().max(1e-8);
        let cos_g = density_grad.dot(observed) / len;
        consistency = p.w_consistency * (1.0 + cos_g);
        v_grad = p.w_consistency * (observed - cos_g * density_grad / len) / len;
    }
    let w_d = p.w_distortion;
    let distortion = w_d * (2.0 * dist_pairs + dist_sq * interval / 3.0);
    let dist_g_total = w_d * (4.0 * dist_pairs + 2.0 * dist_sq * interval / 3.0);
    let v_sigma_background = if labelled { 0.0 } else { p.w_background };
    let loss = RayLoss {
        mask: p.w_mask * err * err,
        normal: normal_loss,
        background: v_sigma_background * sigma_sum,
        consistency,
        distortion,
        opacity,
    };

    let nv = g.voxel_count();
    let (mut transmittance, mut opacity_before, mut normal_before) = (1.0f32, 0.0f32, Vec3::ZERO);
    let mut grad_before = Vec3::ZERO;
    let (mut w_before, mut ws_before, mut g_before) = (0.0f32, 0.0f32, 0.0f32);
    let mut k = next(&walk, 0);
    while k < walk.count {
        let x = walk.point(k);
        let s = sample_at(field, x, has_normal);
        let sigma = softplus(s.raw + p.shift);
        let alpha = 1.0 - (-sigma * interval).exp();
        let w = transmittance * alpha;
        let sg = sigmoid3(s.k);
        let nrm = 2.0 * sg - 1.0;
        opacity_before += w;
        normal_before += w * nrm;
        let t_next = transmittance * (1.0 - alpha);
        let mut v_sigma = interval
            * (v_opacity * (t_next - (opacity - opacity_before))
                + p.normal_to_density * v_normal.dot(t_next * nrm - (normal - normal_before)))
            + v_sigma_background;
        if w_d > 0.0 {
            let s_k = (walk.t(k) - t0) / g.voxel_size;
            let abs_sum = s_k * (2.0 * w_before - opacity) + dist_ws - 2.0 * ws_before;
            let g_k = w_d * (2.0 * abs_sum + 2.0 * w * interval / 3.0);
            g_before += w * g_k;
            v_sigma += interval * (t_next * g_k - (dist_g_total - g_before));
            w_before += w;
            ws_before += w * s_k;
        }
        let d_sigma = sigmoid(s.raw + p.shift);
        let (mut v_raw_direct, mut d_weights) = (0.0, [Vec3::ZERO; 8]);
        if consistent {
            d_weights = g.trilinear_weight_gradients(x);
            let grad_raw = raw_gradient(field, &s, &d_weights);
            let c_i = d_sigma * grad_raw;
            grad_before += w * c_i;
            v_sigma += interval * v_grad.dot(t_next * c_i - (density_grad - grad_before));
            v_raw_direct = w * d_sigma * (1.0 - d_sigma) * v_grad.dot(grad_raw);
        }
        let v_raw = v_sigma * d_sigma + v_raw_direct;
        let v_k = w * v_normal * 2.0 * sg * (Vec3::ONE - sg);
        for (c, d_weight) in d_weights.iter().enumerate() {
            let (v, cw) = (s.index[c], s.weight[c]);
            grads[v] += cw * v_raw + w * d_sigma * v_grad.dot(*d_weight);
            for j in 0..3 {
                grads[nv + 3 * v + j] += cw * v_k[j];
            }
        }
        transmittance = t_next;
        k = next(&walk, k + 1);
    }
    loss
}

/// CPU twin of the kernel over a batch: per-ray losses and the summed gradient.
pub fn geometry_step_cpu(
    field: &GeometryField,
    p: &GeometryParams,
    occupancy: &[u32],
    rays: &[TrainRay],
) -> (Vec<RayLoss>, Vec<f32>) {
    use rayon::prelude::*;
    let len = field.values.len();
    let chunk = rays
        .len()
        .div_ceil(rayon::current_num_threads().max(1))
        .max(1);
    let parts: Vec<(Vec<RayLoss>, Vec<f32>)> = rays
        .par_chunks(chunk)
        .map(|rays| {
            let mut grads = vec![0.0; len];
            let losses = rays
                .iter()
                .map(|r| geometry_ray_cpu(field, p, occupancy, r, &mut grads))
                .collect();
            (losses, grads)
        })
        .collect();
    let mut losses = Vec::with_capacity(rays.len());
    let mut grads = vec![0.0; len];
    for (l, g) in parts {
        losses.extend(l);
        grads.iter_mut().zip(g).for_each(|(a, b)| *a += b);
    }
    (losses, grads)
}

/// What a batch's lattice walk does, from the twin's replay of the forward march (for the
/// bench: where a step's work goes).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct MarchCounters {
    pub rays: u64,
    /// Rays with at least one sample in an occupied cell (the others carry no gradient).
    pub live_rays: u64,
    /// Lattice positions from entry to termination, whether walked or jumped over.
    pub lattice_positions: u64,
    /// Loop trips of the walk: one per occupied sample and one per jump over an empty cell.
    pub iterations: u64,
    /// Samples in occupied cells (trilinear reads and, in the backward, atomics).
    pub occupied_samples: u64,
    /// Occupied samples whose weight reaches 1e-4 (the feature step's band).
    pub weighted_samples: u64,
    /// Occupied samples as groups of `SIMD_LANES` live rays walk them in the order of
    /// `live_rays`: a group runs as long as its longest ray (lavapipe's masked lanes cost as
    /// much as active ones), so this is `SIMD_LANES` x the sum of each group's most samples.
    pub simd_samples: u64,
    /// The same with the live rays in batch order (the order before the sort by length).
    pub simd_samples_batch_order: u64,
    /// The same with the live rays sorted by their samples, most first: the least an order
    /// can cost.
    pub simd_samples_sorted: u64,
    /// Of `simd_samples`, those of groups that hold a ray with an observed normal: the ones
    /// that read and write the normal channels.
    pub simd_normal_samples: u64,
}

/// Lanes of one SIMD group on this machine's lavapipe (256-bit vectors of f32).
pub const SIMD_LANES: usize = 8;

/// One live ray's walk, for the SIMD counters.
struct LiveWalk {
    samples: u64,
    order_key: u32,
    has_normal: bool,
}

/// `SIMD_LANES` x the sum over consecutive groups of `SIMD_LANES` of their most samples, of
/// every group or only of those that hold a ray with a normal.
fn simd_cost(walks: &[LiveWalk], normal_groups_only: bool) -> u64 {
    let groups = walks.chunks(SIMD_LANES);
    let counted = groups.filter(|g| !normal_groups_only || g.iter().any(|w| w.has_normal));
    let longest = counted.map(|g| g.iter().map(|w| w.samples).max().unwrap_or(0));
    SIMD_LANES as u64 * longest.sum::<u64>()
}

impl MarchCounters {
    /// One paragraph: per-ray means and the fractions that matter.
    pub fn summary(&self) -> String {
        let per_ray = |x: u64| x as f64 / self.rays.max(1) as f64;
        let share = |x: u64, of: u64| 100.0 * x as f64 / of.max(1) as f64;
        format!(
            "lattice walk of {} rays: {:.1}% live (cross an occupied cell); per ray {:.1} lattice \
             positions, {:.1} loop trips, {:.2} occupied samples ({:.2}% of positions), {:.2} \
             with weight >= 1e-4; walked in SIMD groups of {}, {:.1} samples per ray in the \
             step's order ({:.2}x the samples; {:.1} in batch order, {:.1} sorted by the samples \
             themselves), {:.1} of them in groups that read normals",
            self.rays,
            share(self.live_rays, self.rays),
            per_ray(self.lattice_positions),
            per_ray(self.iterations),
            per_ray(self.occupied_samples),
            share(self.occupied_samples, self.lattice_positions),
            per_ray(self.weighted_samples),
            SIMD_LANES,
            per_ray(self.simd_samples),
            self.simd_samples as f64 / self.occupied_samples.max(1) as f64,
            per_ray(self.simd_samples_batch_order),
            per_ray(self.simd_samples_sorted),
            per_ray(self.simd_normal_samples),
        )
    }
}

/// The forward walk of every ray of `rays`, counted (same lattice and skipping as the kernel).
pub fn march_counters(
    field: &GeometryField,
    p: &GeometryParams,
    occupancy: &[u32],
    rays: &[TrainRay],
) -> MarchCounters {
    let g = &p.grid;
    let interval = p.step / g.voxel_size;
    let mut c = MarchCounters {
        rays: rays.len() as u64,
        ..Default::default()
    };
    let every_cell = all_trainable(&p.occ);
    let mut live_walks = Vec::with_capacity(rays.len());
    for ray in rays {
        let (origin, dir) = (Vec3::from(ray.origin), Vec3::from(ray.dir));
        let span = (ray.t_min, ray.t_max);
        let mut walk = Lattice::for_ray(g, (origin, dir), span, p.step, p.max_samples);
        let mut transmittance = 1.0f32;
        let (mut k, trips) = walk.next_occupied(&p.occ, g, occupancy, 0);
        c.iterations += trips as u64;
        let mut samples = 0u64;
        while k < walk.count {
            samples += 1;
            let x = walk.point(k);
            let alpha =
                1.0 - (-softplus(sample_at(field, x, false).raw + p.shift) * interval).exp();
            c.weighted_samples += (transmittance * alpha >= 1e-4) as u64;
            transmittance *= 1.0 - alpha;
            if transmittance < p.t_stop {
                walk.count = k + 1;
                break;
            }
            let (next, trips) = walk.next_occupied(&p.occ, g, occupancy, k + 1);
            c.iterations += trips as u64;
            k = next;
        }
        c.lattice_positions += walk.count as u64;
        c.occupied_samples += samples;
        if samples > 0 {
            c.live_rays += 1;
            live_walks.push(LiveWalk {
                samples,
                order_key: ray_bucket(ray_walk(p, occupancy, &every_cell, ray).samples),
                has_normal: ray.has_normal(),
            });
        }
    }
    c.simd_samples_batch_order = simd_cost(&live_walks, false);
    live_walks.sort_by_key(|w| w.order_key);
    c.simd_samples = simd_cost(&live_walks, false);
    c.simd_normal_samples = simd_cost(&live_walks, true);
    live_walks.sort_by_key(|w| std::cmp::Reverse(w.samples));
    c.simd_samples_sorted = simd_cost(&live_walks, false);
    c
}

/// Sum of all per-ray losses.
pub fn total_loss(losses: &[RayLoss]) -> f64 {
    losses
        .iter()
        .map(|l| (l.mask + l.normal + l.background + l.consistency + l.distortion) as f64)
        .sum()
}

/// The GPU kernel, with the passes that order its batch (`live_rays`).
pub struct GeometryStep {
    kernel: GradKernel,
    live: LiveRays,
    max_rays: usize,
}

/// The bind groups of one batch's buffers: the ordering passes' and the step's.
pub struct StepGroups {
    live: LiveGroups,
    step: [wgpu::BindGroup; 2],
}

impl GeometryStep {
    /// For batches of up to `max_rays` rays.
    pub fn new(
        ctx: &GpuContext,
        float_atomics: FloatAtomics,
        max_rays: usize,
    ) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: GradKernel::new(ctx, "geometry_step", float_atomics)?,
            live: LiveRays::new(ctx, max_rays)?,
            max_rays,
        })
    }

    /// Bind groups over (params, field, rays, losses, occupancy), the optimiser's trainable
    /// cells (`active_cells::trainable_cells`) and the gradient.
    pub fn bind(
        &self,
        ctx: &GpuContext,
        inputs: [&wgpu::Buffer; 5],
        trainable_cells: &wgpu::Buffer,
        grads: &wgpu::Buffer,
    ) -> StepGroups {
        let [params, field, rays, losses, occupancy] = inputs;
        let (order, first) = (&self.live.order, &self.live.first);
        StepGroups {
            live: self
                .live
                .bind(ctx, [params, rays, occupancy], trainable_cells),
            step: self.kernel.bind(
                ctx,
                &[params, field, rays, losses, occupancy, order, first],
                grads,
            ),
        }
    }

    /// Records the ordering passes and the step over `n` rays (at most `max_rays`), timed as one.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        groups: &StepGroups,
        n: u32,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let n = n.min(self.max_rays as u32);
        let live = GpuTimer::spread(timestamps.clone(), 0, 2);
        self.live.encode(encoder, &groups.live, n, live);
        let step = GpuTimer::spread(timestamps, 1, 2);
        self.kernel.encode(encoder, &groups.step, n, step);
    }

    /// Upload, run once, read back: per-ray losses, the gradient (in `field.values`' layout,
    /// as the twin's) and the number of live rays (for tests and tools).
    pub fn run(
        &self,
        ctx: &GpuContext,
        field: &GeometryField,
        p: &GeometryParams,
        [occupancy, trainable_cells]: [&[u32]; 2],
        rays: &[TrainRay],
    ) -> Result<(Vec<RayLoss>, Vec<f32>, u32), FieldError> {
        if rays.len() > self.max_rays {
            return Err(FieldError::BatchTooLarge {
                rays: rays.len(),
                max: self.max_rays,
            });
        }
        let params = buffers::uniform(ctx, "geometry params", p);
        let occupancy = buffers::upload(ctx, "occupancy", occupancy)?;
        let trainable_cells = buffers::upload(ctx, "trainable cells", trainable_cells)?;
        let field_buf = buffers::upload(ctx, "geometry field", &field.device_values())?;
        let rays_buf = buffers::upload(ctx, "train rays", rays)?;
        let losses = buffers::output(
            ctx,
            "ray losses",
            (rays.len() * size_of::<RayLoss>()) as u64,
        )?;
        let grads = buffers::zeroed(ctx, "geometry grads", field.values.len() as u64 * 4)?;
        let inputs = [&params, &field_buf, &rays_buf, &losses, &occupancy];
        let groups = self.bind(ctx, inputs, &trainable_cells, &grads);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        self.encode(&mut encoder, &groups, rays.len() as u32, None);
        ctx.queue.submit([encoder.finish()]);
        Ok((
            buffers::read_back(ctx, &losses, rays.len())?,
            GeometryField::from_device(
                field.grid,
                &buffers::read_back(ctx, &grads, field.values.len())?,
            )
            .values,
            self.live.live_count(ctx)?,
        ))
    }
}
