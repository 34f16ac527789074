//! The training step's benchmark: a geometry step, one with features and one under selective
//! finetuning, per pass (timestamps) and as the wall clock, beside the CPU twins.

use std::time::Instant;

use super::BenchRow;
use crate::field::kernels::feature_step::FeatureCounters;
use crate::field::kernels::geometry_step::MarchCounters;
use crate::gpu::GpuContext;
use crate::gpu::timing::GpuTimer;
use crate::rng::Rng;

/// Training steps on a dataset's rays, in three phases: geometry only (after `warm_up` untimed
/// steps), then with the contrastive feature step, then with features and only the middle
/// ninth of the voxels trainable (selective finetuning's masked step). Each phase gives the
/// GPU passes by timestamps and the wall clock of a whole step (encode, submit, wait for
/// completion); then the CPU twins of one step with features, by wall clock, and what the
/// step's walks do (`StepCounters`).
pub fn fit_step(
    ctx: &GpuContext,
    data: &crate::data::Dataset,
    settings: crate::field::train::fit::FitSettings,
    warm_up: u32,
    steps: u32,
) -> Result<(Vec<BenchRow>, StepCounters), crate::field::train::fit::FitError> {
    use crate::field::train::fit::{FitError, Fitter};
    use crate::field::train::training_rays::TrainingRays;

    let steps = steps.max(1);
    let rays = TrainingRays::from_dataset(data)?;
    // Consistency from the first step; features from the second phase, so that every pass of
    // the default fit's last quarter is timed.
    const FEATURE_WARM_UP: u32 = 4;
    let geometry_steps = warm_up + steps;
    let mut settings = settings;
    settings.consistency_start_fraction = 0.0;
    settings.iters = 2 * geometry_steps;
    settings.features.start_fraction = 0.5;
    let mut fitter = Fitter::for_dataset(ctx, data, &rays, settings)?;
    let device = ctx.summary.name.clone();
    let n = settings.rays_per_step as u64;
    let mut rows = Vec::new();
    let phase = |fitter: &mut Fitter,
                 label: &str,
                 warm_up: u32,
                 names: &[&str]|
     -> Result<Vec<BenchRow>, FitError> {
        let mut passes = vec![Vec::new(); names.len()];
        let mut wall = Vec::new();
        for i in 0..warm_up + steps {
            let mut timer = GpuTimer::new(ctx, 7);
            let start = Instant::now();
            fitter.step(&rays, timer.as_mut());
            ctx.wait()?;
            let seconds = start.elapsed().as_secs_f64();
            fitter.last_losses()?;
            if i < warm_up {
                continue;
            }
            wall.push(seconds);
            if let Some(t) = &timer {
                let s = t.read_seconds(ctx)?;
                // passes: geometry step, TV, Adam, then the feature step and its Adam
                for (k, times) in passes.iter_mut().enumerate() {
                    times.push(s.get(k).copied().unwrap_or(0.0));
                }
            }
        }
        let mut out: Vec<BenchRow> = names
            .iter()
            .zip(&passes)
            .filter(|(_, t)| !t.is_empty())
            .map(|(name, t)| {
                BenchRow::new(
                    &format!("fit step ({label}): {name}"),
                    &device,
                    n,
                    "rays",
                    t.clone(),
                )
            })
            .collect();
        if passes.iter().all(|t| !t.is_empty()) {
            let total = (0..steps as usize)
                .map(|i| passes.iter().map(|t| t[i]).sum())
                .collect();
            out.push(BenchRow::new(
                &format!("fit step ({label}): all passes, timestamps"),
                &device,
                n,
                "rays",
                total,
            ));
        }
        out.push(BenchRow::new(
            &format!("fit step ({label}): wall clock, submit to completion"),
            &device,
            n,
            "rays",
            wall,
        ));
        Ok(out)
    };
    let geometry = ["forward+backward (fused)", "total variation", "Adam"];
    rows.extend(phase(&mut fitter, "geometry", warm_up, &geometry)?);
    let features = [
        geometry[0],
        geometry[1],
        geometry[2],
        "contrastive step (768 pairs)",
        "feature Adam",
    ];
    rows.extend(phase(
        &mut fitter,
        "with features",
        FEATURE_WARM_UP,
        &features,
    )?);
    // Selective finetuning trains a few percent of the voxels
    let trainable = super::middle_ninth_trainable(&fitter.grid());
    fitter.set_trainable(&trainable)?;
    let share = 100.0 * trainable.iter().sum::<u32>() as f64 / trainable.len() as f64;
    let label = format!("selective finetuning, {share:.0}% of voxels trainable");
    rows.extend(phase(&mut fitter, &label, FEATURE_WARM_UP, &features)?);
    let (twin, counters) = twin_step(&fitter, &rays, &settings)?;
    rows.push(twin);
    Ok((rows, counters))
}

/// What one training step's walks do, from the twins' replays on the trained field.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StepCounters {
    /// The geometry step's rays.
    pub march: MarchCounters,
    /// The contrastive step's pairs; `None` when the fit has no feature fields.
    pub features: Option<FeatureCounters>,
}

impl StepCounters {
    /// One paragraph per step kind.
    pub fn summary(&self) -> String {
        match &self.features {
            Some(f) => format!("{}\n{}", self.march.summary(), f.summary()),
            None => self.march.summary(),
        }
    }
}

/// The CPU twins of one training step with features, on the trained field and a fresh batch
/// (the median of three runs: the first pays for touching fresh buffers), and the counters of
/// that batch.
fn twin_step(
    fitter: &crate::field::train::fit::Fitter,
    rays: &crate::field::train::training_rays::TrainingRays,
    settings: &crate::field::train::fit::FitSettings,
) -> Result<(BenchRow, StepCounters), crate::field::train::fit::FitError> {
    use crate::field::GeometryField;
    use crate::field::kernels::adam::{
        AdamBlocksParams, AdamParams, AdamSettings, adam_blocks_cpu, adam_cpu,
    };
    use crate::field::kernels::feature_step::{
        FeatureParams, feature_counters, feature_step_cpu_into,
    };
    use crate::field::kernels::geometry_step::{GeometryParams, geometry_step_cpu, march_counters};
    use crate::field::kernels::tv::{TvParams, tv_grad_cpu};

    let n = settings.rays_per_step as usize;
    let mut field = fitter.field()?;
    let mut rng = Rng::new(9);
    let mut batch = Vec::new();
    rays.sample_batch(&mut rng, n, settings.labelled_fraction, &mut batch);
    let weights = settings.weights(settings.iters);
    let (occ, occupancy) = fitter.occupancy()?;
    let p = GeometryParams::new(field.grid, occ, &settings.march(), &weights, &batch);
    let counters = march_counters(&field, &p, &occupancy, &batch);
    let v = field.grid.voxel_count();
    let (mut m1, mut m2) = (vec![0.0; field.values.len()], vec![0.0; field.values.len()]);
    let trainable = vec![1u32; v];
    let mut features = fitter.features()?;
    let mut pairs = Vec::new();
    rays.sample_pairs(&mut rng, settings.features.pairs_per_level, &mut pairs);
    let (mut f1, mut f2) = match &features {
        Some(f) => (vec![0.0; f.values.len()], vec![0.0; f.values.len()]),
        None => (Vec::new(), Vec::new()),
    };
    let mut counters = StepCounters {
        march: counters,
        features: None,
    };
    // persistent, as on the device: the feature Adam resets what the step wrote
    let mut feature_grads = vec![0.0; f1.len()];
    let mut feature_touched = vec![0u32; v];
    // The twins of TV and Adam take the training kernels' layout, the geometry step's twin the
    // field's own: the conversions between them are left out of the time.
    let mut values = field.device_values();
    let fs = settings.features;
    let feature_params = features.as_ref().map(|f| {
        FeatureParams::new(f, occ, &settings.march(), fs.margin, fs.weight, pairs.len())
            .on_training_field()
    });
    if let (Some(f), Some(fp)) = (&features, &feature_params) {
        counters.features = Some(feature_counters(&values, f, fp, &occupancy, &pairs));
    }
    let mut cpu = Vec::new();
    for _ in 0..3 {
        let start = Instant::now();
        if let (Some(f), Some(fp)) = (features.as_mut(), &feature_params) {
            let (grads, touched) = (&mut feature_grads, &mut feature_touched);
            feature_step_cpu_into(&values, f, fp, &occupancy, &pairs, grads, touched);
            let blocks =
                AdamBlocksParams::new(&AdamSettings::default(), 1, 0, v, f.values.len() / v);
            adam_blocks_cpu(&blocks, &mut f.values, grads, &mut f1, &mut f2, touched);
        }
        let (_, grads) = geometry_step_cpu(&field, &p, &occupancy, &batch);
        let mut elapsed = start.elapsed().as_secs_f64();
        let grid = field.grid;
        let mut grads = GeometryField {
            grid,
            values: grads,
        }
        .device_values();
        let start = Instant::now();
        let tv = TvParams::new(&field.grid, occ, settings.w_tv);
        tv_grad_cpu(&tv, &values, &occupancy, &mut grads);
        let adam = AdamSettings::default();
        let adam = AdamParams::new(field.grid, occ, &adam, &adam, 1);
        adam_cpu(&adam, &mut values, &mut grads, &mut m1, &mut m2, &trainable);
        elapsed += start.elapsed().as_secs_f64();
        field = GeometryField::from_device(grid, &values);
        cpu.push(elapsed);
    }
    let threads = format!("CPU twins, rayon x{}", rayon::current_num_threads());
    let name = "fit step (with features): all passes, wall clock";
    Ok((
        BenchRow::new(name, &threads, n as u64, "rays", cpu),
        counters,
    ))
}
