//! One contrastive step of the coarse, mid and fine feature fields: owns
//! shaders/feature_step.wgsl; `feature_step_cpu` is its twin. See the shader for the loss.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

use super::adam::TouchedList;
use super::corner_runs::CornerRuns;
use super::geometry_step::SIMD_LANES;
use super::lattice::Lattice;
use super::occupancy::OccupancyParams;
use super::raymarch::MarchSettings;
use crate::field::grid::GridParams;
use crate::field::ray::softplus;
use crate::field::{FeatureField, FieldError, GeometryField};
use crate::gpu::constants::{LEVELS, MAX_FEATURE_DIM, MIN_FEATURE_WEIGHT, TOUCHED_FROZEN};
use crate::gpu::kernel::{GradKernel, Variant};
use crate::gpu::shaders::{SINGLE_BINDING, VEC4_CHANNELS};
use crate::gpu::split::{SplitBuffer, SplitLayout};
use crate::gpu::{FloatAtomics, GpuContext, buffers};

/// Keep in sync with `FeatureParams` in shaders/feature_step.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FeatureParams {
    pub grid: GridParams,
    pub occ: OccupancyParams,
    pub n_pairs: u32,
    pub dim: u32,
    pub step: f32,
    pub shift: f32,
    pub t_stop: f32,
    pub max_samples: u32,
    pub margin: f32,
    pub weight: f32,
    /// Feature elements per storage binding (gpu::split); the CPU twin ignores it.
    pub chunk_len: u32,
    /// Floats from one voxel's density to the next in the density binding: 1 for a density
    /// grid, 4 for the training kernels' geometry field (`on_training_field`).
    pub density_stride: u32,
    pub _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<FeatureParams>() == 96);

impl FeatureParams {
    /// `weight` is divided by the number of pairs (the loss is a mean). The features sit in
    /// one binding; `split` sets the layout of a split grid.
    pub fn new(
        field: &FeatureField,
        occ: OccupancyParams,
        s: &MarchSettings,
        margin: f32,
        weight: f32,
        n_pairs: usize,
    ) -> Self {
        Self {
            grid: field.grid,
            occ,
            n_pairs: n_pairs as u32,
            dim: field.dim as u32,
            step: s.step,
            shift: s.shift,
            t_stop: s.t_stop,
            max_samples: s.max_samples,
            margin,
            weight: if n_pairs == 0 {
                0.0
            } else {
                weight / n_pairs as f32
            },
            chunk_len: field.values.len().max(1) as u32,
            density_stride: 1,
            _pad: [0; 2],
        }
    }

    /// These parameters reading the density from the training kernels' geometry field
    /// (`GeometryField::device_values`), as the fit binds it.
    pub fn on_training_field(self) -> Self {
        Self {
            density_stride: GeometryField::DEVICE_STRIDE as u32,
            ..self
        }
    }

    /// These parameters for features split as `layout`.
    pub fn split(self, layout: &SplitLayout) -> Self {
        Self {
            chunk_len: layout.chunk_len as u32,
            ..self
        }
    }
}

/// Keep in sync with `FeaturePair` in shaders/feature_step.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FeaturePair {
    pub origin_a: [f32; 3],
    pub level: u32,
    pub dir_a: [f32; 3],
    /// 1 when both pixels carry the same mask label in their view.
    pub positive: u32,
    pub origin_b: [f32; 3],
    pub _pad0: u32,
    pub dir_b: [f32; 3],
    pub _pad1: u32,
}
const _: () = assert!(std::mem::size_of::<FeaturePair>() == 64);

/// The samples of one ray that carry feature weight: lattice indices `[first, walk.count)` and
/// the transmittance in front of `first` (twin of `Band` in the shader).
struct Band {
    walk: Lattice,
    first: u32,
    transmittance: f32,
}

fn density_alpha(
    density: &[f32],
    (index, weight): ([usize; 8], [f32; 8]),
    p: &FeatureParams,
) -> f32 {
    let mut raw = 0.0;
    for k in 0..8 {
        raw += weight[k] * density[index[k] * p.density_stride as usize];
    }
    1.0 - (-softplus(raw + p.shift) * (p.step / p.grid.voxel_size)).exp()
}

/// The density march alone: the ray's band (empty: `first == walk.count`) and the loop trips
/// it took.
fn band_of(
    density: &[f32],
    p: &FeatureParams,
    occupancy: &[u32],
    (origin, dir): (Vec3, Vec3),
) -> (Band, u64) {
    let g = &p.grid;
    let walk = Lattice::for_ray(g, (origin, dir), (0.0, f32::MAX), p.step, p.max_samples);
    let mut band = Band {
        walk,
        first: walk.count,
        transmittance: 1.0,
    };
    let (mut end, mut transmittance, mut trips) = (0, 1.0f32, 0);
    let mut k = walk.next_occupied(&p.occ, g, occupancy, 0).0;
    while k < walk.count {
        trips += 1;
        let alpha = density_alpha(density, g.trilinear_corners(walk.point(k)), p);
        if transmittance * alpha >= MIN_FEATURE_WEIGHT {
            if band.first == walk.count {
                band.first = k;
                band.transmittance = transmittance;
            }
            end = k + 1;
        }
        transmittance *= 1.0 - alpha;
        if transmittance < p.t_stop {
            break;
        }
        k = walk.next_occupied(&p.occ, g, occupancy, k + 1).0;
    }
    if band.first < walk.count {
        band.walk.count = end;
    }
    (band, trips)
}

/// A ray's feature gradient as (feature element, value) in walk order.
type Splat = Vec<(usize, f32)>;

/// What one walk of a band does, counted for the bench (`FeatureCounters`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct WalkWork {
    /// Loop trips: one per occupied sample in the band.
    trips: u64,
    /// Samples of weight >= `MIN_FEATURE_WEIGHT`.
    weighted: u64,
    /// Corner runs applied: each loads a voxel's features once, or adds its gradient.
    applied: u64,
}

/// The CPU twin's walk of a band: composites features, or appends `grad`'s splat to `splat`.
fn march(
    density: &[f32],
    f: &FeatureField,
    p: &FeatureParams,
    occupancy: &[u32],
    b: &Band,
    level: usize,
    grad: Option<(&[f32], &mut Splat)>,
) -> (Vec<f32>, WalkWork) {
    let g = &p.grid;
    let mut out = vec![0.0; f.dim];
    let mut grad = grad;
    let mut work = WalkWork::default();
    let mut applied = 0;
    let mut apply = |v: usize, weight: f32| {
        applied += 1;
        for c in 0..f.dim {
            let at = f.index(v, level, c);
            match grad.as_mut() {
                Some((g, splat)) => splat.push((at, weight * g[c])),
                None => out[c] += weight * f.values[at],
            }
        }
    };
    let mut runs = CornerRuns::new();
    let mut transmittance = b.transmittance;
    let mut k = b.first;
    while k < b.walk.count {
        work.trips += 1;
        let corners = g.trilinear_corners(b.walk.point(k));
        let alpha = density_alpha(density, corners, p);
        let w = transmittance * alpha;
        transmittance *= 1.0 - alpha;
        if w >= MIN_FEATURE_WEIGHT {
            work.weighted += 1;
            let (index, weight) = corners;
            runs.push(index, weight.map(|cw| cw * w), &mut apply);
        }
        k = b.walk.next_occupied(&p.occ, g, occupancy, k + 1).0;
    }
    runs.finish(&mut apply);
    work.applied = applied;
    (out, work)
}

/// What the kernel's walks of one pair do (for `FeatureCounters`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PairWork {
    /// Loop trips of the density marches that find the bands of rays a and b.
    band_walk: [u64; 2],
    composite: [WalkWork; 2],
    /// Whether the pair has a gradient, so that both rays are splatted.
    splatted: bool,
    /// The splats' walks: zero for a pair without gradient.
    splat: [WalkWork; 2],
}

/// One pair of the twin: its loss, the splat of both rays' gradients in walk order, and what
/// its walks did.
fn pair_cpu(
    density: &[f32],
    f: &FeatureField,
    p: &FeatureParams,
    occupancy: &[u32],
    pair: &FeaturePair,
) -> (f32, Splat, PairWork) {
    let level = pair.level as usize;
    let ray_a = (pair.origin_a.into(), pair.dir_a.into());
    let ray_b = (pair.origin_b.into(), pair.dir_b.into());
    let (band_a, trips_a) = band_of(density, p, occupancy, ray_a);
    let (band_b, trips_b) = band_of(density, p, occupancy, ray_b);
    let (fa, work_a) = march(density, f, p, occupancy, &band_a, level, None);
    let (fb, work_b) = march(density, f, p, occupancy, &band_b, level, None);
    let mut work = PairWork {
        band_walk: [trips_a, trips_b],
        composite: [work_a, work_b],
        splatted: false,
        splat: Default::default(),
    };
    let dist = fa
        .iter()
        .zip(&fb)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f32>()
        .sqrt();
    let (loss, scale) = if pair.positive == 1 {
        (p.weight * dist, p.weight / dist.max(1e-12))
    } else if dist < p.margin {
        (p.weight * (p.margin - dist), -p.weight / dist.max(1e-12))
    } else {
        (0.0, 0.0)
    };
    let mut splat = Vec::new();
    if scale != 0.0 && dist != 0.0 {
        work.splatted = true;
        let ga: Vec<f32> = fa.iter().zip(&fb).map(|(a, b)| scale * (a - b)).collect();
        let gb: Vec<f32> = ga.iter().map(|g| -g).collect();
        for (ray, (band, grad)) in [(&band_a, &ga), (&band_b, &gb)].into_iter().enumerate() {
            let to = Some((&grad[..], &mut splat));
            work.splat[ray] = march(density, f, p, occupancy, band, level, to).1;
        }
    }
    (loss, splat, work)
}

/// What one feature step produces.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStepOutput {
    pub losses: Vec<f32>,
    /// Gradient with respect to the features.
    pub grads: Vec<f32>,
    /// 1 for every voxel that received a gradient contribution, `TOUCHED_FROZEN` for a frozen
    /// one.
    pub touched: Vec<u32>,
    /// The voxels flagged 1 as a list, ascending (the kernel lists them in any order).
    pub touched_list: Vec<u32>,
}

/// CPU twin of the kernel, in parallel over pairs.
pub fn feature_step_cpu(
    density: &[f32],
    f: &FeatureField,
    p: &FeatureParams,
    occupancy: &[u32],
    pairs: &[FeaturePair],
) -> FeatureStepOutput {
    let trainable = vec![1; f.grid.voxel_count()];
    feature_step_cpu_masked(density, f, p, occupancy, pairs, &trainable)
}

/// The twin under finetuning's mask (`trainable`, one entry per voxel, 0 where finetuning
/// keeps the voxel): kept voxels are never listed, and nothing is summed into their gradient.
pub fn feature_step_cpu_masked(
    density: &[f32],
    f: &FeatureField,
    p: &FeatureParams,
    occupancy: &[u32],
    pairs: &[FeaturePair],
    trainable: &[u32],
) -> FeatureStepOutput {
    let mut grads = vec![0.0; f.values.len()];
    let mut touched = touched_flags(trainable);
    let losses = feature_step_cpu_into(density, f, p, occupancy, pairs, &mut grads, &mut touched);
    let touched_list = (0..touched.len() as u32)
        .filter(|&v| touched[v as usize] == 1)
        .collect();
    FeatureStepOutput {
        losses,
        grads,
        touched,
        touched_list,
    }
}

/// The touched flags a step starts from under the mask `trainable` (one entry per voxel):
/// `TOUCHED_FROZEN` where it is 0, the voxels finetuning keeps.
pub fn touched_flags(trainable: &[u32]) -> Vec<u32> {
    trainable
        .iter()
        .map(|&t| if t == 0 { TOUCHED_FROZEN } else { 0 })
        .collect()
}

/// The twin into persistent buffers: adds the gradient into `grads` and flags `touched`, and
/// returns the pair losses. `adam_blocks_cpu` resets what it visits, so the buffers are all
/// zeros again after each step, as on the device.
pub fn feature_step_cpu_into(
    density: &[f32],
    f: &FeatureField,
    p: &FeatureParams,
    occupancy: &[u32],
    pairs: &[FeaturePair],
    grads: &mut [f32],
    touched: &mut [u32],
) -> Vec<f32> {
    use rayon::prelude::*;
    // Pairs in parallel, their splats summed in pair order: the sums of a serial twin.
    let per_pair: Vec<(f32, Splat)> = pairs
        .par_iter()
        .map(|pair| {
            let (loss, splat, _) = pair_cpu(density, f, p, occupancy, pair);
            (loss, splat)
        })
        .collect();
    let block = LEVELS as usize * f.dim;
    let mut losses = Vec::with_capacity(pairs.len());
    for (loss, splat) in per_pair {
        losses.push(loss);
        for (at, value) in splat {
            // as the kernel's atomicMax: a frozen voxel keeps its flag, and its gradient,
            // which nothing reads, is not summed
            let flag = &mut touched[at / block];
            *flag = (*flag).max(1);
            if *flag != TOUCHED_FROZEN {
                grads[at] += value;
            }
        }
    }
    losses
}

/// The GPU kernel, built for one channel count and one split of the features: the common
/// case of one binding runs without the switch over bindings.
pub struct FeatureStep {
    kernel: GradKernel,
    layout: SplitLayout,
}

impl std::ops::Deref for FeatureStep {
    type Target = GradKernel;
    fn deref(&self) -> &GradKernel {
        &self.kernel
    }
}

impl FeatureStep {
    pub fn new(
        ctx: &GpuContext,
        float_atomics: FloatAtomics,
        dim: usize,
        layout: SplitLayout,
    ) -> Result<Self, FieldError> {
        if dim == 0 || dim > MAX_FEATURE_DIM as usize {
            return Err(FieldError::Channels {
                what: "feature field",
                got: dim,
                max: MAX_FEATURE_DIM as usize,
            });
        }
        let variant = Variant {
            defines: match (layout.used, dim % 4) {
                (1, 0) => vec![SINGLE_BINDING, VEC4_CHANNELS],
                (1, _) => vec![SINGLE_BINDING],
                _ => Vec::new(),
            },
            constants: vec![("FEATURE_DIM", dim as f64)],
        };
        Ok(Self {
            kernel: GradKernel::variant(ctx, "feature_step", float_atomics, &variant)?,
            layout,
        })
    }

    /// The kernel's bind groups. `inputs` = (params, density, pairs, occupancy, losses,
    /// touched); features and their gradient are split alike, as this kernel was built for.
    pub fn bind_step(
        &self,
        ctx: &GpuContext,
        inputs: [&wgpu::Buffer; 6],
        touched_list: &TouchedList,
        features: &SplitBuffer,
        grads: &SplitBuffer,
    ) -> [wgpu::BindGroup; 2] {
        let [params, density, pairs, occupancy, losses, touched] = inputs;
        let f = &features.chunks;
        let (list, args) = (&touched_list.list, &touched_list.args);
        let mut group0 = vec![
            params, density, &f[0], pairs, occupancy, losses, touched, list, args,
        ];
        let mut group1 = grads.bindings();
        if self.layout.used > 1 {
            group0.extend([&f[1], &f[2], &f[3]]);
        } else {
            group1.truncate(1);
        }
        self.bind_split(ctx, &group0, &group1)
    }

    /// The features' split for this device, or for bindings of `max_binding` bytes.
    pub fn layout(
        ctx: &GpuContext,
        f: &FeatureField,
        max_binding: Option<u64>,
    ) -> Result<SplitLayout, FieldError> {
        let limit = max_binding.unwrap_or_else(|| SplitLayout::device_limit(ctx));
        Ok(SplitLayout::new(
            "feature grids",
            f.values.len(),
            LEVELS as usize * f.dim,
            limit,
        )?)
    }

    /// Upload, run once, read back, split as this kernel was built for.
    pub fn run(
        &self,
        ctx: &GpuContext,
        density: &[f32],
        f: &FeatureField,
        p: &FeatureParams,
        occupancy: &[u32],
        pairs: &[FeaturePair],
    ) -> Result<FeatureStepOutput, FieldError> {
        let trainable = vec![1; f.grid.voxel_count()];
        self.run_masked(ctx, density, f, p, occupancy, pairs, &trainable)
    }

    /// `run` under finetuning's mask (`trainable`, 0 where a voxel is kept).
    #[allow(clippy::too_many_arguments)]
    pub fn run_masked(
        &self,
        ctx: &GpuContext,
        density: &[f32],
        f: &FeatureField,
        p: &FeatureParams,
        occupancy: &[u32],
        pairs: &[FeaturePair],
        trainable: &[u32],
    ) -> Result<FeatureStepOutput, FieldError> {
        let layout = self.layout;
        let params = buffers::uniform(ctx, "feature params", &p.split(&layout));
        let density = buffers::upload(ctx, "density", density)?;
        let features = SplitBuffer::upload(ctx, "features", layout, &f.values)?;
        let pairs_buf = buffers::upload(ctx, "pairs", pairs)?;
        let occupancy = buffers::upload(ctx, "occupancy", occupancy)?;
        let losses = buffers::output(ctx, "pair losses", pairs.len() as u64 * 4)?;
        let v = f.grid.voxel_count();
        let touched = buffers::upload(ctx, "touched", &touched_flags(trainable))?;
        let list = TouchedList::new(ctx, v)?;
        let grads = SplitBuffer::zeroed(ctx, "feature grads", layout)?;
        let inputs = [&params, &density, &pairs_buf, &occupancy, &losses, &touched];
        let groups = self.bind_step(ctx, inputs, &list, &features, &grads);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        list.clear(&mut encoder);
        self.encode(&mut encoder, &groups, pairs.len() as u32, None);
        ctx.queue.submit([encoder.finish()]);
        Ok(FeatureStepOutput {
            losses: buffers::read_back(ctx, &losses, pairs.len())?,
            grads: grads.read_back(ctx)?,
            touched: buffers::read_back(ctx, &touched, v)?,
            touched_list: list.read_back(ctx)?,
        })
    }
}

/// What a batch of pairs' walks do, from the twin's replay (for the bench: where the
/// contrastive step's work goes). Sums over both rays of every pair.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct FeatureCounters {
    pub pairs: u64,
    /// Pairs with a gradient (the others are not splatted).
    pub splat_pairs: u64,
    /// Loop trips of the density marches that find each ray's band.
    pub band_walk: u64,
    /// Loop trips of the composites (one per occupied sample of the bands).
    pub composite: u64,
    /// Loop trips of the splats.
    pub splat: u64,
    /// Samples of weight >= `MIN_FEATURE_WEIGHT` in the composites.
    pub weighted: u64,
    /// Corner runs the composites apply (one feature load per run, not per sample).
    pub composite_applied: u64,
    /// Corner runs the splats apply (one touch and `dim` gradient atomics each).
    pub splat_applied: u64,
    /// Loop trips of all three walks as groups of `SIMD_LANES` pairs run them in batch order:
    /// `SIMD_LANES` x the sum of each group's longest walks (as `MarchCounters::simd_samples`).
    pub simd_trips: u64,
    /// The same for the corner runs the composites and the splats apply.
    pub simd_applied: u64,
}

impl FeatureCounters {
    /// One paragraph: per-ray means and the SIMD groups' overhead.
    pub fn summary(&self) -> String {
        let rays = 2 * self.pairs.max(1);
        let per_ray = |x: u64| x as f64 / rays as f64;
        let trips = self.band_walk + self.composite + self.splat;
        let applied = self.composite_applied + self.splat_applied;
        format!(
            "contrastive step of {} pairs ({} with a gradient): per ray {:.1} trips of the band \
             march, {:.1} of the composite ({:.1} weighted samples, {:.1} corner runs applied, \
             {:.2} per weighted sample of 8 corners), {:.1} of the splat ({:.1} corner runs); \
             in SIMD groups of {} pairs the walks take {:.2}x their trips and {:.2}x their \
             corner runs",
            self.pairs,
            self.splat_pairs,
            per_ray(self.band_walk),
            per_ray(self.composite),
            per_ray(self.weighted),
            per_ray(self.composite_applied),
            self.composite_applied as f64 / self.weighted.max(1) as f64,
            per_ray(self.splat),
            per_ray(self.splat_applied),
            SIMD_LANES,
            self.simd_trips as f64 / trips.max(1) as f64,
            self.simd_applied as f64 / applied.max(1) as f64,
        )
    }
}

/// The twin's walks of `pairs`, counted (the same bands, runs and order as the kernel).
pub fn feature_counters(
    density: &[f32],
    f: &FeatureField,
    p: &FeatureParams,
    occupancy: &[u32],
    pairs: &[FeaturePair],
) -> FeatureCounters {
    use rayon::prelude::*;
    let work: Vec<PairWork> = pairs
        .par_iter()
        .map(|pair| pair_cpu(density, f, p, occupancy, pair).2)
        .collect();
    let mut c = FeatureCounters {
        pairs: pairs.len() as u64,
        ..Default::default()
    };
    for w in &work {
        c.splat_pairs += w.splatted as u64;
        for ray in 0..2 {
            c.band_walk += w.band_walk[ray];
            c.composite += w.composite[ray].trips;
            c.splat += w.splat[ray].trips;
            c.weighted += w.composite[ray].weighted;
            c.composite_applied += w.composite[ray].applied;
            c.splat_applied += w.splat[ray].applied;
        }
    }
    // each of the six walks runs as long as its group's longest
    let lanes = SIMD_LANES as u64;
    for g in work.chunks(SIMD_LANES) {
        let longest = |of: &dyn Fn(&PairWork) -> u64| g.iter().map(of).max().unwrap_or(0);
        for ray in 0..2 {
            let trips = longest(&|w| w.band_walk[ray])
                + longest(&|w| w.composite[ray].trips)
                + longest(&|w| w.splat[ray].trips);
            c.simd_trips += lanes * trips;
            let applied =
                longest(&|w| w.composite[ray].applied) + longest(&|w| w.splat[ray].applied);
            c.simd_applied += lanes * applied;
        }
    }
    c
}
