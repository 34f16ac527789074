//! The visibility field (paper Eq. 3): how well each object voxel was seen by the training
//! rays. For every training ray and every sample along it, the nearest voxel's visibility is
//! raised to T, the transmittance before the sample; voxels whose alpha over one voxel length
//! is below the surface threshold are not object voxels and get `NOT_OBJECT` (-1). This reads
//! the paper's max T * sigma with sigma thresholded ("defined on object voxels, obtained by
//! thresholding sigma"): U lies in [0, 1], 1 for a surface seen with nothing in front of it.
//! (T times the sample's own alpha would rate a surface seen head-on at about 0.6, since the
//! trilinear density ramps up across the surface voxel.)
//! Owns `shaders/visibility.wgsl`; `visibility_cpu` is its twin.

mod file;
mod pictures;

use std::sync::atomic::{AtomicU32, Ordering};

use glam::Vec3;
use rayon::prelude::*;

use crate::field::FieldError;
use crate::field::GeometryField;
use crate::field::grid::{DenseGrid, GridParams};
use crate::field::kernels::lattice::Lattice;
use crate::field::kernels::occupancy::{OccupancyBuilder, OccupancyParams, occupancy_cpu};
use crate::field::kernels::raymarch::MarchSettings;
use crate::field::ray::{GpuRay, softplus};
use crate::gpu::kernel::Kernel;
use crate::gpu::{GpuContext, buffers};

pub use file::{VisibilityFileError, load_visibility, save_visibility};
pub use pictures::{render_visibility, visibility_color};

/// Voxels that are not object voxels carry this visibility.
pub const NOT_OBJECT: f32 = -1.0;

/// Rays per dispatch (16 MiB of rays): bounded memory and a progress step.
pub const RAYS_PER_DISPATCH: usize = 1 << 19;

/// Keep in sync with `VisibilityParams` in shaders/visibility.wgsl (64 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct VisibilityParams {
    grid: GridParams,
    occ: OccupancyParams,
    n_rays: u32,
    step: f32,
    shift: f32,
    t_stop: f32,
    max_samples: u32,
    _pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<VisibilityParams>() == 80);

/// The visibility of every voxel of a grid (`NOT_OBJECT` off the objects).
#[derive(Debug, Clone, PartialEq)]
pub struct VisibilityField {
    pub grid: GridParams,
    pub values: Vec<f32>,
}

impl VisibilityField {
    pub fn is_object(&self, v: usize) -> bool {
        self.values[v] >= 0.0
    }

    /// The better of two visibilities of one grid per voxel (a voxel is an object voxel when
    /// either says so): what the views of both saw.
    pub fn max_with(&self, other: &VisibilityField) -> VisibilityField {
        VisibilityField {
            grid: self.grid,
            values: self
                .values
                .iter()
                .zip(&other.values)
                .map(|(&a, &b)| a.max(b))
                .collect(),
        }
    }

    /// Whether each surface point's voxel was seen (visibility at least `threshold`) from the
    /// views this field was computed from; points of another grid's voxels count as unseen.
    pub fn seen_points(
        &self,
        points: &crate::field::points::SurfacePoints,
        threshold: f32,
    ) -> Vec<bool> {
        points
            .voxels
            .iter()
            .map(|&v| self.values.get(v as usize).is_some_and(|&u| u >= threshold))
            .collect()
    }

    /// Object voxels below `threshold`: the unseen surface the action sweep wants revealed.
    pub fn low_count(&self, threshold: f32) -> usize {
        self.values
            .iter()
            .filter(|&&u| (0.0..threshold).contains(&u))
            .count()
    }
}

/// Raw per-voxel maxima of T over `rays` (no object mask), accumulated into `acc`; samples
/// skipped by `occupancy_cpu` of the same density, as the kernel skips them.
pub fn visibility_cpu(density: &DenseGrid, rays: &[GpuRay], s: &MarchSettings, acc: &[AtomicU32]) {
    let g = &density.params;
    let build = s.occupancy_build(*g);
    let occupancy = occupancy_cpu(&build, &density.data);
    let interval = s.step / g.voxel_size;
    rays.par_iter().for_each(|ray| {
        let ray_span = (Vec3::from(ray.origin), Vec3::from(ray.dir));
        let walk = Lattice::for_ray(g, ray_span, (ray.t_min, ray.t_max), s.step, s.max_samples);
        let next = |k: u32| walk.next_occupied(&build.occ, g, &occupancy, k).0;
        let mut transmittance = 1.0f32;
        let mut k = next(0);
        while k < walk.count {
            let p = walk.point(k);
            let (index, weight) = g.trilinear_corners(p);
            let mut raw = 0.0;
            for j in 0..8 {
                raw += weight[j] * density.data[index[j]];
            }
            let sigma = softplus(raw + s.shift);
            acc[g.nearest_index(p)].fetch_max(transmittance.to_bits(), Ordering::Relaxed);
            transmittance *= (-sigma * interval).exp();
            if transmittance < s.t_stop {
                break;
            }
            k = next(k + 1);
        }
    });
}

/// The GPU kernel.
pub struct VisibilityKernel {
    kernel: Kernel,
    occupancy: OccupancyBuilder,
}

impl VisibilityKernel {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "visibility")?,
            occupancy: OccupancyBuilder::new(ctx)?,
        })
    }

    /// Raw per-voxel maxima over all `rays` (no object mask), `progress(done, total)` after
    /// each dispatch of `RAYS_PER_DISPATCH` rays.
    pub fn run(
        &self,
        ctx: &GpuContext,
        density: &DenseGrid,
        rays: &[GpuRay],
        s: &MarchSettings,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<Vec<f32>, FieldError> {
        let v = density.params.voxel_count();
        let density_buf = buffers::upload(ctx, "density", &density.data)?;
        let acc = buffers::zeroed(ctx, "visibility", v as u64 * 4)?;
        let build = s.occupancy_build(density.params);
        let cells = build.occ.cell_count();
        let occupancy = buffers::zeroed(ctx, "occupancy", cells as u64 * 4)?;
        let build_params = buffers::uniform(ctx, "occupancy build params", &build);
        let occupancy_group = self
            .occupancy
            .bind(ctx, &build_params, &density_buf, &occupancy);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        self.occupancy
            .encode(&mut encoder, &occupancy_group, cells as u32);
        ctx.queue.submit([encoder.finish()]);
        for (k, chunk) in rays.chunks(RAYS_PER_DISPATCH).enumerate() {
            let n_rays = chunk.len() as u32;
            let params = VisibilityParams {
                grid: density.params,
                occ: build.occ,
                n_rays,
                step: s.step,
                shift: s.shift,
                t_stop: s.t_stop,
                max_samples: s.max_samples,
                _pad: [0; 3],
            };
            let params = buffers::uniform(ctx, "visibility params", &params);
            let rays_buf = buffers::upload(ctx, "rays", chunk)?;
            let group = self.kernel.bind(
                ctx,
                0,
                &[&params, &density_buf, &rays_buf, &acc, &occupancy],
            );
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            self.kernel
                .dispatch_1d(&mut encoder, &[&group], n_rays, None);
            ctx.queue.submit([encoder.finish()]);
            ctx.wait()?;
            progress(
                (k * RAYS_PER_DISPATCH + chunk.len()).min(rays.len()),
                rays.len(),
            );
        }
        let bits: Vec<u32> = buffers::read_back(ctx, &acc, v)?;
        Ok(bits.into_iter().map(f32::from_bits).collect())
    }
}

/// The visibility field of `field` from `rays`: raw maxima (GPU), masked to object voxels.
pub fn visibility_field(
    ctx: &GpuContext,
    field: &GeometryField,
    shift: f32,
    surface_alpha: f32,
    rays: &[GpuRay],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<VisibilityField, FieldError> {
    let march = MarchSettings {
        shift,
        ..MarchSettings::for_voxel(field.grid.voxel_size)
    };
    let raw =
        VisibilityKernel::new(ctx)?.run(ctx, &field.density_grid(), rays, &march, progress)?;
    Ok(mask_to_objects(field, shift, surface_alpha, raw))
}

/// `raw` with every voxel below the surface threshold set to `NOT_OBJECT`.
pub fn mask_to_objects(
    field: &GeometryField,
    shift: f32,
    surface_alpha: f32,
    raw: Vec<f32>,
) -> VisibilityField {
    let values = raw
        .into_iter()
        .zip(field.solid(shift, surface_alpha))
        .map(|(u, solid)| if solid { u } else { NOT_OBJECT })
        .collect();
    VisibilityField {
        grid: field.grid,
        values,
    }
}

/// Every pixel ray of the dataset's training frames.
pub fn training_pixel_rays(data: &crate::data::Dataset) -> Vec<GpuRay> {
    data.frames_in(crate::data::Split::Train)
        .flat_map(crate::field::train::training_rays::frame_rays)
        .map(|(o, d, _)| GpuRay::new(o, d))
        .collect()
}

#[cfg(test)]
mod tests;
