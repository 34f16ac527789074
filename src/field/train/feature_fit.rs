//! The feature half of a fit: the three feature grids, their gradient and Adam moments on the
//! GPU, and one contrastive step per training step (pairs from `TrainingRays::sample_pairs`).

use super::training_rays::TrainingRays;
use crate::field::grid::GridParams;
use crate::field::kernels::adam::{AdamBlocks, AdamBlocksParams, AdamSettings, TouchedList};
use crate::field::kernels::feature_step::{FeaturePair, FeatureParams, FeatureStep, touched_flags};
use crate::field::kernels::occupancy::OccupancyParams;
use crate::field::kernels::raymarch::MarchSettings;
use crate::field::{FeatureField, FieldError};
use crate::gpu::constants::LEVELS;
use crate::gpu::split::{SplitBuffer, SplitLayout};
use crate::gpu::timing::GpuTimer;
use crate::gpu::{GpuContext, GpuError, buffers};
use crate::rng::Rng;

/// Contrastive settings (GARField's margin; INGRID's 256 pairs per level per step).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FeatureSettings {
    /// Channels per level; 0 turns the feature fields off.
    pub dim: usize,
    pub pairs_per_level: usize,
    pub margin: f32,
    pub weight: f32,
    pub lr: f32,
    /// Features train from this fraction of the fit on, once the density has formed (their
    /// rendering weights come from it; before that the work is wasted).
    pub start_fraction: f32,
}

impl Default for FeatureSettings {
    fn default() -> Self {
        Self {
            dim: 8,
            pairs_per_level: 256,
            margin: 1.0,
            weight: 1.0,
            lr: 0.1,
            start_fraction: 0.75,
        }
    }
}

/// `init` when it has the fit's voxels and channels.
fn check_shape(
    init: &FeatureField,
    grid: GridParams,
    dim: usize,
) -> Result<&FeatureField, FieldError> {
    if init.grid != grid || init.dim != dim {
        return Err(FieldError::GridMismatch(
            "the initial features and the fit's feature grids (voxels or channels)",
        ));
    }
    Ok(init)
}

pub struct FeatureFitter {
    settings: FeatureSettings,
    grid: GridParams,
    occ: OccupancyParams,
    step_kernel: FeatureStep,
    adam: AdamBlocks,
    layout: SplitLayout,
    features: SplitBuffer,
    params: wgpu::Buffer,
    pairs: wgpu::Buffer,
    losses: wgpu::Buffer,
    /// One sparse Adam per binding of the split features.
    adam_params: Vec<wgpu::Buffer>,
    step_groups: [wgpu::BindGroup; 2],
    adam_groups: Vec<wgpu::BindGroup>,
    /// Per voxel: 0, 1 while listed this step, `TOUCHED_FROZEN` when finetuning keeps it.
    touched: wgpu::Buffer,
    touched_list: TouchedList,
    batch: Vec<FeaturePair>,
    dim: usize,
    steps: u32,
}

impl FeatureFitter {
    /// Feature buffers beside the geometry fit's `field` and `occupancy` buffers, split across
    /// bindings of at most `max_binding` bytes (default: the device's limit), starting from
    /// `init` when given (its grid and channels must match), else from random features of
    /// `seed`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        grid: GridParams,
        occ: OccupancyParams,
        settings: FeatureSettings,
        (seed, init): (u64, Option<&FeatureField>),
        field: &wgpu::Buffer,
        occupancy: &wgpu::Buffer,
        max_binding: Option<u64>,
    ) -> Result<Self, FieldError> {
        let random;
        let init = match init {
            Some(f) => check_shape(f, grid, settings.dim)?,
            None => {
                random = FeatureField::random(grid, settings.dim, seed ^ 0xFEA7);
                &random
            }
        };
        let layout = FeatureStep::layout(ctx, init, max_binding)?;
        let features = SplitBuffer::upload(ctx, "features", layout, &init.values)?;
        let grads = SplitBuffer::zeroed(ctx, "feature grads", layout)?;
        let m1 = SplitBuffer::zeroed(ctx, "feature m1", layout)?;
        let m2 = SplitBuffer::zeroed(ctx, "feature m2", layout)?;
        let touched = buffers::zeroed(ctx, "touched voxels", grid.voxel_count() as u64 * 4)?;
        let touched_list = TouchedList::new(ctx, grid.voxel_count())?;
        let max_pairs = settings.pairs_per_level * LEVELS as usize;
        let pairs = buffers::zeroed(ctx, "feature pairs", (max_pairs * 64) as u64)?;
        let losses = buffers::zeroed(ctx, "pair losses", (max_pairs * 4) as u64)?;
        let step_kernel = FeatureStep::new(ctx, ctx.float_atomics, settings.dim, layout)?;
        let params = buffers::uniform(
            ctx,
            "feature params",
            &FeatureParams::new(
                init,
                occ,
                &MarchSettings::for_voxel(grid.voxel_size),
                1.0,
                1.0,
                0,
            )
            .on_training_field(),
        );
        let step_groups = step_kernel.bind_step(
            ctx,
            [&params, field, &pairs, occupancy, &losses, &touched],
            &touched_list,
            &features,
            &grads,
        );
        let adam = AdamBlocks::new(ctx, LEVELS as usize * settings.dim)?;
        let adam_params: Vec<wgpu::Buffer> = (0..layout.used)
            .map(|_| {
                let p = AdamBlocksParams::new(&AdamSettings::default(), 1, 0, 0, 0);
                buffers::uniform(ctx, "feature adam", &p)
            })
            .collect();
        let adam_groups = (0..layout.used)
            .map(|c| {
                let chunk = [&features, &grads, &m1, &m2].map(|b| &b.chunks[c]);
                adam.bind(
                    ctx,
                    [
                        &adam_params[c],
                        chunk[0],
                        chunk[1],
                        chunk[2],
                        chunk[3],
                        &touched,
                    ],
                    &touched_list,
                )
            })
            .collect();
        Ok(Self {
            settings,
            grid,
            occ,
            step_kernel,
            adam,
            layout,
            features,
            params,
            pairs,
            losses,
            adam_params,
            step_groups,
            adam_groups,
            touched,
            touched_list,
            batch: Vec::with_capacity(max_pairs),
            dim: settings.dim,
            steps: 0,
        })
    }

    /// Starts from `init` (a finetuning run's pasted features) instead of random features.
    pub fn set_features(
        &mut self,
        ctx: &GpuContext,
        init: &FeatureField,
    ) -> Result<(), FieldError> {
        check_shape(init, self.grid, self.dim)?;
        self.features.write(ctx, &init.values);
        Ok(())
    }

    /// From now on only voxels whose `trainable` entry is non-zero change: the others are
    /// flagged frozen, so the step never lists them for Adam. Call before the first step.
    pub fn set_trainable(&mut self, ctx: &GpuContext, trainable: &[u32]) {
        let flags = touched_flags(trainable);
        ctx.queue
            .write_buffer(&self.touched, 0, bytemuck::cast_slice(&flags));
    }

    fn shape(&self) -> FeatureField {
        FeatureField {
            grid: self.grid,
            dim: self.dim,
            values: Vec::new(),
        }
    }

    /// Records one contrastive step (feature step, then Adam); Adam's step count is the
    /// number of feature steps taken.
    #[allow(clippy::too_many_arguments)]
    pub fn encode_step(
        &mut self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        rays: &TrainingRays,
        rng: &mut Rng,
        march: &MarchSettings,
        lr_scale: f32,
        timer: &mut Option<&mut GpuTimer>,
    ) {
        let s = self.settings;
        self.steps += 1;
        let t = self.steps;
        rays.sample_pairs(rng, s.pairs_per_level, &mut self.batch);
        let q = &ctx.queue;
        q.write_buffer(&self.pairs, 0, bytemuck::cast_slice(&self.batch));
        let params = FeatureParams::new(
            &self.shape(),
            self.occ,
            march,
            s.margin,
            s.weight,
            self.batch.len(),
        );
        let params = params.split(&self.layout).on_training_field();
        q.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let n = self.batch.len() as u32;
        self.touched_list.clear(encoder);
        self.step_kernel.encode(
            encoder,
            &self.step_groups,
            n,
            timer.as_mut().and_then(|t| t.next_pass()),
        );
        // Sparse Adam over the voxels the step listed, binding by binding; it also resets
        // their gradients and flags, so the gradient buffers need no clearing.
        let block = self.adam.block;
        let adam = AdamSettings {
            lr: s.lr * lr_scale,
            ..AdamSettings::default()
        };
        let slot = timer.as_mut().and_then(|t| t.next_pass());
        let passes = self.adam_groups.len();
        for (c, (buf, group)) in self.adam_params.iter().zip(&self.adam_groups).enumerate() {
            let range = self.layout.range(c);
            let (first, blocks) = (range.start / block, range.len() / block);
            let p = AdamBlocksParams::new(&adam, t, first, blocks, block);
            q.write_buffer(buf, 0, bytemuck::bytes_of(&p));
            let timestamps = GpuTimer::spread(slot.clone(), c, passes);
            self.adam
                .encode(encoder, group, &self.touched_list, timestamps);
        }
    }

    /// Mean contrastive loss of the last step (blocks); 0 before the first.
    pub fn last_loss(&self, ctx: &GpuContext) -> Result<f32, GpuError> {
        if self.steps == 0 {
            return Ok(0.0);
        }
        let losses: Vec<f32> = buffers::read_back(ctx, &self.losses, self.batch.len())?;
        Ok(losses.iter().sum())
    }

    pub fn features(&self, ctx: &GpuContext) -> Result<FeatureField, GpuError> {
        Ok(FeatureField {
            values: self.features.read_back(ctx)?,
            ..self.shape()
        })
    }

    /// How the feature grids are split across storage bindings.
    pub fn layout(&self) -> SplitLayout {
        self.layout
    }
}
