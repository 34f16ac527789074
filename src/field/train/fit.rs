//! Fitting the geometry (density + normal grids) to a dataset's training frames on the GPU:
//! rays sampled uniformly from all training pixels, one fused geometry step, total variation,
//! masked Adam, per step. Its settings are `fit_settings`; its figures on the eval frames are
//! `eval::fit_figures` and `eval::evaluate_features`.

use std::time::Instant;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::feature_fit::FeatureFitter;
pub use super::fit_settings::FitSettings;
use super::training_rays::TrainingRays;
use crate::data::{DataError, Dataset};
use crate::field::FeatureField;
use crate::field::FieldError;
use crate::field::GeometryField;
use crate::field::grid::GridParams;
use crate::field::kernels::active_cells::{CellLists, all_trainable, trainable_cells};
use crate::field::kernels::adam::{Adam, AdamParams, AdamSettings};
use crate::field::kernels::geometry_step::{
    GeometryParams, GeometryStep, RayLoss, StepGroups, TrainRay,
};
use crate::field::kernels::occupancy::{
    self, OccupancyBuildParams, OccupancyBuilder, OccupancyParams,
};
use crate::field::kernels::tv::{TotalVariation, TvParams};
use crate::gpu::constants::{LEVELS, MAX_SPLIT_BINDINGS};
use crate::gpu::split::SplitLayout;
use crate::gpu::{GpuContext, buffers};
use crate::rng::Rng;

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error(transparent)]
    Field(#[from] FieldError),
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    #[error("training diverged at step {step}: {loss} loss is {value}")]
    Diverged {
        step: u32,
        loss: &'static str,
        value: f32,
    },
    #[error(
        "--voxel {voxel} m gives a {dims:?} grid whose {channels} channels need {needed_mib} MiB in \
         {bindings} storage binding(s); this device allows {limit_mib} MiB there: use --voxel {suggest:.4} or larger"
    )]
    TooLarge {
        voxel: f32,
        dims: [u32; 3],
        channels: usize,
        bindings: u64,
        needed_mib: u128,
        limit_mib: u64,
        suggest: f32,
    },
    #[error("{0}")]
    Settings(String),
    #[error(transparent)]
    Overrides(#[from] crate::settings::OverrideError),
    #[error(
        "training diverged: {count} values of the {what} grid are not finite after {step} \
         steps; nothing was saved (lower lr_density / lr_normal or the loss weights with --set)"
    )]
    NonFiniteField {
        step: u32,
        what: &'static str,
        count: usize,
    },
}

/// Steps between rebuilds of the occupancy grid (instant-ngp: 16).
const OCCUPANCY_EVERY: u32 = 16;

/// Refuses a grid whose fields would not fit the device's storage bindings, before anything is
/// allocated (in u128: a voxel of 1e-9 m must not overflow the count), naming a voxel size that fits.
fn check_size(
    ctx: &GpuContext,
    workspace: (Vec3, Vec3),
    settings: &FitSettings,
) -> Result<(), FitError> {
    let grid = GridParams::covering(workspace.0, workspace.1, settings.voxel);
    let extent = workspace.1 - workspace.0;
    let limit = settings
        .max_binding_bytes
        .unwrap_or_else(|| SplitLayout::device_limit(ctx));
    let voxels: u128 = grid.dims.iter().map(|&d| d as u128).product();
    // Density and normals share one binding; the feature grids split across up to
    // MAX_SPLIT_BINDINGS of them.
    let feature_channels = LEVELS as usize * settings.features.dim;
    for (channels, bindings) in [
        (GeometryField::CHANNELS, 1),
        (feature_channels, MAX_SPLIT_BINDINGS as u64),
    ] {
        let needed = voxels * channels as u128 * 4;
        let limit = limit * bindings;
        if needed > limit as u128 {
            // from the workspace, not the grid: an absurd voxel size saturates the grid's dims
            let volume = extent.x as f64 * extent.y as f64 * extent.z as f64;
            let fits = (volume * channels as f64 * 4.0 / limit as f64).cbrt() as f32;
            return Err(FitError::TooLarge {
                voxel: settings.voxel,
                dims: grid.dims,
                channels,
                bindings,
                needed_mib: needed >> 20,
                limit_mib: limit >> 20,
                suggest: fits * 1.05,
            });
        }
    }
    Ok(())
}
/// Raw density given to carved voxels: alpha ~1e-6 per half-voxel step, below the occupancy
/// threshold, so their cells are skipped from the first step.
const CARVED_DENSITY: f32 = -8.0;
/// Raw density every voxel that carving keeps starts from: alpha `FitSettings::alpha_init`
/// over one voxel (the settings' `shift`).
pub const INITIAL_DENSITY: f32 = 0.0;

/// Per-step loss means, as logged.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct StepLosses {
    pub step: u32,
    pub mask: f32,
    pub normal: f32,
    pub background: f32,
    pub consistency: f32,
    pub distortion: f32,
    /// Contrastive loss of the feature fields (0 when they are off).
    pub contrastive: f32,
    pub mean_opacity: f32,
}

impl StepLosses {
    fn of(step: u32, losses: &[RayLoss], contrastive: f32) -> Result<Self, FitError> {
        let sum = |f: fn(&RayLoss) -> f32| losses.iter().map(f).sum::<f32>();
        let out = Self {
            step,
            mask: sum(|l| l.mask),
            normal: sum(|l| l.normal),
            background: sum(|l| l.background),
            consistency: sum(|l| l.consistency),
            distortion: sum(|l| l.distortion),
            contrastive,
            mean_opacity: sum(|l| l.opacity) / losses.len().max(1) as f32,
        };
        for (loss, value) in [
            ("mask", out.mask),
            ("normal", out.normal),
            ("background", out.background),
            ("consistency", out.consistency),
            ("distortion", out.distortion),
            ("contrastive", out.contrastive),
        ] {
            if !value.is_finite() {
                return Err(FitError::Diverged { step, loss, value });
            }
        }
        Ok(out)
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FitReport {
    pub iters: u32,
    pub seconds: f64,
    pub rays_per_second: f64,
    pub device: String,
    pub settings: FitSettings,
    pub grid_dims: [u32; 3],
    pub losses: StepLosses,
    pub history: Vec<StepLosses>,
}

/// The GPU state of a fit: parameters, gradients, Adam moments and the step's inputs.
pub struct Fitter<'a> {
    ctx: &'a GpuContext,
    settings: FitSettings,
    grid: GridParams,
    step_kernel: GeometryStep,
    tv: TotalVariation,
    adam: Adam,
    field: wgpu::Buffer,
    params: wgpu::Buffer,
    rays: wgpu::Buffer,
    losses: wgpu::Buffer,
    adam_params: wgpu::Buffer,
    step_groups: StepGroups,
    tv_group: wgpu::BindGroup,
    adam_group: wgpu::BindGroup,
    occ: OccupancyParams,
    occupancy: wgpu::Buffer,
    /// The occupied and active cells of the current occupancy (the optimiser's domain).
    cells: CellLists,
    /// One u32 per voxel, 0 where selective finetuning keeps the voxel fixed.
    trainable: wgpu::Buffer,
    /// Per occupancy cell, whether it holds or is near a trainable voxel: the optimiser's cell
    /// lists and the live rays keep to those.
    trainable_cells: wgpu::Buffer,
    grads: wgpu::Buffer,
    features: Option<FeatureFitter>,
    occupancy_builder: OccupancyBuilder,
    occupancy_group: wgpu::BindGroup,
    batch: Vec<TrainRay>,
    rng: Rng,
    step: u32,
    /// The step this fitter's own state (Adam's moments, occupancy) started from: 0, or the
    /// coarse stage's length when it continues a coarse to fine fit.
    stage_start: u32,
}

impl<'a> Fitter<'a> {
    /// A fitter over `workspace`, starting from `init` when given (its grid must match) and
    /// from random features.
    pub fn new(
        ctx: &'a GpuContext,
        workspace: (Vec3, Vec3),
        settings: FitSettings,
        init: Option<&GeometryField>,
    ) -> Result<Self, FitError> {
        Self::with_features(ctx, workspace, settings, init, None)
    }

    /// As `new`, with the feature fields starting from `features` when given (a finetuning
    /// run's pasted features; drawing random ones first took 0.4 s of each update).
    pub fn with_features(
        ctx: &'a GpuContext,
        workspace: (Vec3, Vec3),
        settings: FitSettings,
        init: Option<&GeometryField>,
        features: Option<&FeatureField>,
    ) -> Result<Self, FitError> {
        settings.check()?;
        let grid = GridParams::covering(workspace.0, workspace.1, settings.voxel);
        check_size(ctx, workspace, &settings)?;
        let needed = grid.voxel_count() as u64 * GeometryField::CHANNELS as u64 * 4;
        let field = match init {
            Some(f) if f.grid == grid => f.clone(),
            Some(_) => {
                return Err(FitError::Settings(
                    "the initial field's grid does not match the workspace".into(),
                ));
            }
            None => GeometryField::new(grid, INITIAL_DENSITY),
        };
        let v = grid.voxel_count();
        let occ = OccupancyParams::for_grid(&grid, occupancy::DEFAULT_CELL);
        let n = settings.rays_per_step as usize;
        let field_buf = buffers::upload(ctx, "field", &field.device_values())?;
        let grads = buffers::zeroed(ctx, "grads", needed)?;
        let m1 = buffers::zeroed(ctx, "adam m1", needed)?;
        let m2 = buffers::zeroed(ctx, "adam m2", needed)?;
        let params = buffers::uniform(
            ctx,
            "geometry params",
            &GeometryParams::new(grid, occ, &settings.march(), &settings.weights(0), &[]),
        );
        let rays = buffers::zeroed(ctx, "train rays", (n * size_of::<TrainRay>()) as u64)?;
        let losses = buffers::zeroed(ctx, "ray losses", (n * size_of::<RayLoss>()) as u64)?;
        let step_kernel = GeometryStep::new(ctx, ctx.float_atomics, n)?;
        let tv = TotalVariation::new(ctx)?;
        let adam = Adam::new(ctx)?;
        let occupancy = buffers::upload(ctx, "occupancy", &occ.all_occupied())?;
        let trainable_cells = buffers::upload(ctx, "trainable cells", &all_trainable(&occ))?;
        let step_groups = step_kernel.bind(
            ctx,
            [&params, &field_buf, &rays, &losses, &occupancy],
            &trainable_cells,
            &grads,
        );
        let build = OccupancyBuildParams::training(grid, occ, &settings.march());
        let occupancy_builder = OccupancyBuilder::new(ctx)?;
        let build = buffers::uniform(ctx, "occupancy params", &build);
        let occupancy_group = occupancy_builder.bind(ctx, &build, &field_buf, &occupancy);
        let cells = CellLists::new(ctx, &occ, &occupancy, &trainable_cells)?;
        let trainable = buffers::upload(ctx, "trainable voxels", &vec![1u32; v])?;
        let tv_params = TvParams::new(&grid, occ, settings.w_tv);
        let tv_params = buffers::uniform(ctx, "tv params", &tv_params);
        let tv_group = tv.bind(ctx, &tv_params, &field_buf, &cells, &grads);
        let adam_params = AdamSettings::default();
        let adam_params = AdamParams::new(grid, occ, &adam_params, &adam_params, 1);
        let adam_params = buffers::uniform(ctx, "adam params", &adam_params);
        let adam_buffers = [&adam_params, &field_buf, &grads, &m1, &m2];
        let adam_group = adam.bind(ctx, adam_buffers, &trainable, &cells);
        let features = match settings.features.dim {
            0 => None,
            _ => Some(FeatureFitter::new(
                ctx,
                grid,
                occ,
                settings.features,
                (settings.seed, features),
                &field_buf,
                &occupancy,
                settings.max_binding_bytes,
            )?),
        };
        Ok(Self {
            ctx,
            settings,
            grid,
            step_kernel,
            tv,
            adam,
            field: field_buf,
            params,
            rays,
            losses,
            adam_params,
            step_groups,
            tv_group,
            adam_group,
            occ,
            occupancy,
            cells,
            trainable,
            trainable_cells,
            grads,
            features,
            occupancy_builder,
            occupancy_group,
            batch: Vec::with_capacity(n),
            rng: Rng::new(settings.seed),
            step: 0,
            stage_start: 0,
        })
    }

    /// A fitter over the dataset's workspace, started from the carved field (see
    /// `TrainingRays::carve`) unless `settings.carve_fraction` is 0.
    pub fn for_dataset(
        ctx: &'a GpuContext,
        data: &Dataset,
        rays: &TrainingRays,
        settings: FitSettings,
    ) -> Result<Self, FitError> {
        let workspace = (data.workspace_min, data.workspace_max);
        let grid = GridParams::covering(workspace.0, workspace.1, settings.voxel);
        settings.check()?;
        check_size(ctx, workspace, &settings)?;
        let init = GeometryField::new(grid, INITIAL_DENSITY);
        Self::carved_from(ctx, data, rays, settings, init)
    }

    /// The fine stage of a coarse to fine fit: starts from the coarse stage's field,
    /// resampled onto this fit's grid and carved at its resolution, at step `coarse.step`.
    fn after_coarse(
        ctx: &'a GpuContext,
        data: &Dataset,
        rays: &TrainingRays,
        settings: FitSettings,
        coarse: &Fitter,
    ) -> Result<Self, FitError> {
        let grid = GridParams::covering(data.workspace_min, data.workspace_max, settings.voxel);
        let init = coarse.field()?.resampled(grid, settings.march().shift);
        let mut fine = Self::carved_from(ctx, data, rays, settings, init)?;
        fine.continue_from(coarse.step);
        Ok(fine)
    }

    /// A fitter over the dataset's workspace starting from `init` (on its grid), with the
    /// voxels that carving empties (`settings.carve_fraction`, none at 0) set to
    /// `CARVED_DENSITY`, or lower where they are already.
    fn carved_from(
        ctx: &'a GpuContext,
        data: &Dataset,
        rays: &TrainingRays,
        settings: FitSettings,
        mut init: GeometryField,
    ) -> Result<Self, FitError> {
        if settings.carve_fraction > 0.0 {
            let carved = rays.carve(&init.grid, settings.carve_fraction);
            for (v, _) in carved.iter().enumerate().filter(|(_, empty)| **empty) {
                init.values[v] = init.values[v].min(CARVED_DENSITY);
            }
        }
        let workspace = (data.workspace_min, data.workspace_max);
        Self::new(ctx, workspace, settings, Some(&init))
    }

    /// Goes on from step `step` of a fit whose first `step` steps ran elsewhere (a coarse
    /// stage): the schedules (lr decay, consistency, features) continue from there, while
    /// Adam's bias correction and the occupancy rebuilds restart with this fitter's state, and
    /// its batches are drawn from a stream of their own.
    pub fn continue_from(&mut self, step: u32) {
        self.step = step;
        self.stage_start = step;
        self.rng = Rng::new(self.settings.seed ^ 0x5eed_f1e1d);
    }

    pub fn grid(&self) -> GridParams {
        self.grid
    }

    /// From now on only voxels whose `trainable` entry is non-zero change (one per voxel), in
    /// every field; Adam must be masked (the default) for the rest to stay exactly as they are.
    /// Total variation and Adam then visit only the cells that hold a trainable voxel, and the
    /// geometry step marches only the rays that can reach one: the same updates, a fraction of
    /// the work. The gradient of the cells left out is never read, so it is no longer cleared;
    /// it is cleared here, so that a later mask starts from zeros.
    pub fn set_trainable(&mut self, trainable: &[u32]) -> Result<(), FitError> {
        if trainable.len() != self.grid.voxel_count() {
            return Err(FitError::Settings(format!(
                "the trainable mask has {} voxels, the grid {}",
                trainable.len(),
                self.grid.voxel_count()
            )));
        }
        let q = &self.ctx.queue;
        q.write_buffer(&self.trainable, 0, bytemuck::cast_slice(trainable));
        let cells = trainable_cells(&self.grid, &self.occ, trainable);
        q.write_buffer(&self.trainable_cells, 0, bytemuck::cast_slice(&cells));
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&self.grads, 0, None);
        // the lists follow the mask at once, not at the next occupancy rebuild
        self.cells.encode(&mut encoder);
        q.submit([encoder.finish()]);
        if let Some(f) = self.features.as_mut() {
            f.set_trainable(self.ctx, trainable);
        }
        Ok(())
    }

    /// Starts the feature fields from `init` instead of random features (finetuning).
    pub fn set_features(&mut self, init: &FeatureField) -> Result<(), FitError> {
        match self.features.as_mut() {
            Some(f) => Ok(f.set_features(self.ctx, init)?),
            None => Err(FitError::Settings(
                "initial features given to a fit without feature fields (features.dim = 0)".into(),
            )),
        }
    }

    /// One optimisation step on a fresh random batch; `timer` gets the three passes.
    pub fn step(&mut self, all: &TrainingRays, timer: Option<&mut crate::gpu::timing::GpuTimer>) {
        let s = &self.settings;
        let n = s.rays_per_step as usize;
        all.sample_batch(&mut self.rng, n, s.labelled_fraction, &mut self.batch);
        self.step += 1;
        let q = &self.ctx.queue;
        q.write_buffer(&self.rays, 0, bytemuck::cast_slice(&self.batch));
        let params = GeometryParams::new(
            self.grid,
            self.occ,
            &s.march(),
            &s.weights(self.step),
            &self.batch,
        );
        q.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let decay = 0.1f32.powf(self.step as f32 / s.lr_decay_steps as f32);
        let lr = |lr: f32| AdamSettings {
            lr: lr * decay,
            ..AdamSettings::default()
        };
        let adam = AdamParams::new(
            self.grid,
            self.occ,
            &lr(s.lr_density),
            &lr(s.lr_normal),
            self.step - self.stage_start,
        );
        q.write_buffer(&self.adam_params, 0, bytemuck::bytes_of(&adam));
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        if (self.step - 1 - self.stage_start).is_multiple_of(OCCUPANCY_EVERY) {
            let cells = self.occ.cell_count() as u32;
            self.occupancy_builder
                .encode(&mut encoder, &self.occupancy_group, cells);
            self.cells.encode(&mut encoder);
        }
        // The gradient is all zeros here: Adam clears what the last step accumulated.
        let mut timer = timer;
        let t = timer.as_mut().and_then(|t| t.next_pass());
        self.step_kernel
            .encode(&mut encoder, &self.step_groups, s.rays_per_step, t);
        let t = timer.as_mut().and_then(|t| t.next_pass());
        self.tv.encode(&mut encoder, &self.tv_group, &self.cells, t);
        let t = timer.as_mut().and_then(|t| t.next_pass());
        self.adam
            .encode(&mut encoder, &self.adam_group, &self.cells, t);
        let feature_start = (s.features.start_fraction * s.iters as f32) as u32;
        if let Some(features) = self.features.as_mut().filter(|_| self.step > feature_start) {
            let march = s.march();
            features.encode_step(
                self.ctx,
                &mut encoder,
                all,
                &mut self.rng,
                &march,
                decay,
                &mut timer,
            );
        }
        if let Some(t) = timer.as_ref() {
            t.resolve(&mut encoder);
        }
        q.submit([encoder.finish()]);
    }

    /// The losses of the last step (blocks until it is done).
    pub fn last_losses(&self) -> Result<StepLosses, FitError> {
        let losses: Vec<RayLoss> =
            buffers::read_back(self.ctx, &self.losses, self.settings.rays_per_step as usize)?;
        let contrastive = match &self.features {
            Some(f) => f.last_loss(self.ctx)?,
            None => 0.0,
        };
        StepLosses::of(self.step, &losses, contrastive)
    }

    /// The occupancy grid as it stands (1 = occupied), and its geometry.
    pub fn occupancy(&self) -> Result<(OccupancyParams, Vec<u32>), FitError> {
        Ok((
            self.occ,
            buffers::read_back(self.ctx, &self.occupancy, self.occ.cell_count())?,
        ))
    }

    /// How the feature grids are split across storage bindings, when trained.
    pub fn feature_layout(&self) -> Option<crate::gpu::split::SplitLayout> {
        self.features.as_ref().map(|f| f.layout())
    }

    /// The feature fields, when trained.
    pub fn features(&self) -> Result<Option<FeatureField>, FitError> {
        Ok(self
            .features
            .as_ref()
            .map(|f| f.features(self.ctx))
            .transpose()?)
    }

    pub fn field(&self) -> Result<GeometryField, FitError> {
        let values = buffers::read_back(
            self.ctx,
            &self.field,
            self.grid.voxel_count() * GeometryField::CHANNELS,
        )?;
        Ok(GeometryField::from_device(self.grid, &values))
    }
}

/// Trains for `settings.iters` steps; `progress(step, losses, steps_per_second)` every `log_every`.
pub fn fit(
    ctx: &GpuContext,
    data: &Dataset,
    rays: &TrainingRays,
    settings: FitSettings,
    log_every: u32,
    progress: &mut dyn FnMut(u32, &StepLosses, f64),
) -> Result<(GeometryField, Option<FeatureField>, FitReport), FitError> {
    let start = Instant::now();
    let mut history = Vec::new();
    let mut last = StepLosses::default();
    let mut train = |fitter: &mut Fitter, steps: std::ops::RangeInclusive<u32>| {
        for i in steps {
            fitter.step(rays, None);
            if i % log_every.max(1) == 0 || i == settings.iters {
                last = fitter.last_losses()?;
                history.push(last);
                progress(i, &last, i as f64 / start.elapsed().as_secs_f64());
            }
        }
        Ok::<_, FitError>(())
    };
    let coarse_steps = settings.coarse_steps();
    let mut fitter = match coarse_steps {
        0 => Fitter::for_dataset(ctx, data, rays, settings)?,
        n => {
            // the fine grid is checked before the coarse stage spends its steps
            settings.check()?;
            check_size(ctx, (data.workspace_min, data.workspace_max), &settings)?;
            let mut coarse = Fitter::for_dataset(ctx, data, rays, settings.coarse_stage())?;
            train(&mut coarse, 1..=n)?;
            Fitter::after_coarse(ctx, data, rays, settings, &coarse)?
        }
    };
    train(&mut fitter, coarse_steps + 1..=settings.iters)?;
    let field = fitter.field()?; // waits for the last step
    let seconds = start.elapsed().as_secs_f64();
    let features = fitter.features()?;
    let fields = [("density and normal", &field.values)]
        .into_iter()
        .chain(features.as_ref().map(|f| ("feature", &f.values)));
    for (what, values) in fields {
        let count = values.iter().filter(|x| !x.is_finite()).count();
        if count > 0 {
            let step = settings.iters;
            return Err(FitError::NonFiniteField { step, what, count });
        }
    }
    let report = FitReport {
        iters: settings.iters,
        seconds,
        rays_per_second: settings.iters as f64 * settings.rays_per_step as f64 / seconds,
        device: ctx.summary.name.clone(),
        settings,
        grid_dims: fitter.grid().dims,
        losses: last,
        history,
    };
    Ok((field, features, report))
}
