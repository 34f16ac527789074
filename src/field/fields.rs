//! The fields themselves, as every stage holds them: the geometry field (density and normals)
//! and the three contrastive feature fields. Their layouts are the kernels' (geometry_step.wgsl,
//! feature_step.wgsl) and the files' (field.safetensors, `field::io`).

use super::grid::{DenseGrid, GridParams};
use crate::gpu::constants::LEVELS;
use crate::rng::Rng;

/// Density and normal grids in one buffer: `values[0..V)` raw density, `values[V + 3 v + j]`
/// raw normal channel j of voxel v, as the files and every stage hold them. The training
/// kernels take them interleaved (`device_values`).
#[derive(Debug, Clone, PartialEq)]
pub struct GeometryField {
    pub grid: GridParams,
    pub values: Vec<f32>,
}

impl GeometryField {
    pub const CHANNELS: usize = 4;

    /// Uniform raw density `density`, normals at sigmoid(0) (i.e. the zero vector decoded).
    pub fn new(grid: GridParams, density: f32) -> Self {
        let v = grid.voxel_count();
        let mut values = vec![0.0; v * Self::CHANNELS];
        values[..v].fill(density);
        Self { grid, values }
    }

    /// Element of channel `ch` (0 density, 1..3 the raw normal) of voxel `v` in the `values` of
    /// a field of `voxels` voxels.
    pub fn element(voxels: usize, v: usize, ch: usize) -> usize {
        if ch == 0 { v } else { voxels + 3 * v + ch - 1 }
    }

    /// Floats between one voxel's density and the next in the training kernels' layout.
    pub const DEVICE_STRIDE: usize = Self::CHANNELS;

    /// Element of channel `ch` of voxel `v` in the training kernels' layout (`device_values`);
    /// twin of `geometry_element` in shaders/shared/grid.wgsl.
    pub fn device_element(v: usize, ch: usize) -> usize {
        Self::DEVICE_STRIDE * v + ch
    }

    /// The values in the training kernels' layout: each voxel's density and raw normal side by
    /// side, `[4 v + ch]`. A trilinear corner is then one 16-byte load, which on lavapipe costs
    /// under two scalar loads instead of four (BENCHMARKS.md, 2026-12-21, twelfth session).
    pub fn device_values(&self) -> Vec<f32> {
        let v = self.grid.voxel_count();
        let mut out = vec![0.0; v * Self::CHANNELS];
        for (x, voxel) in out.chunks_exact_mut(Self::CHANNELS).enumerate() {
            for (ch, value) in voxel.iter_mut().enumerate() {
                *value = self.values[Self::element(v, x, ch)];
            }
        }
        out
    }

    /// The field of `device` values (`device_values`' layout) over `grid`.
    pub fn from_device(grid: GridParams, device: &[f32]) -> Self {
        let v = grid.voxel_count();
        let mut values = vec![0.0; v * Self::CHANNELS];
        for (x, voxel) in device.chunks_exact(Self::CHANNELS).enumerate() {
            for (ch, &value) in voxel.iter().enumerate() {
                values[Self::element(v, x, ch)] = value;
            }
        }
        Self { grid, values }
    }

    pub fn density(&self) -> &[f32] {
        &self.values[..self.grid.voxel_count()]
    }

    /// Per voxel: whether its alpha over one voxel length, 1 - exp(-softplus(d + shift)),
    /// reaches `alpha` (the object voxels of `points`, `visibility` and the action sweep).
    pub fn solid(&self, shift: f32, alpha: f32) -> Vec<bool> {
        self.density()
            .iter()
            .map(|&d| 1.0 - (-super::ray::softplus(d + shift)).exp() >= alpha)
            .collect()
    }

    /// The raw density as a one-channel grid, as the ray marcher takes it.
    pub fn density_grid(&self) -> DenseGrid {
        DenseGrid {
            params: self.grid,
            channels: 1,
            data: self.density().to_vec(),
        }
    }
}

/// Three feature grids of `dim` channels in one buffer. Keep in sync with the shader:
/// voxel v, level l, channel c at `values[(v * LEVELS + l) * dim + c]`.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureField {
    pub grid: GridParams,
    pub dim: usize,
    pub values: Vec<f32>,
}

impl FeatureField {
    /// Small random values (normal, std 0.1): identical zeros would give every pair distance 0.
    pub fn random(grid: GridParams, dim: usize, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let values = (0..grid.voxel_count() * LEVELS as usize * dim)
            .map(|_| 0.1 * rng.normal())
            .collect();
        Self { grid, dim, values }
    }

    pub fn index(&self, v: usize, level: usize, c: usize) -> usize {
        (v * LEVELS as usize + level) * self.dim + c
    }

    /// One level (0 coarse, 1 mid, 2 fine) as a `dim`-channel grid, as the ray marcher takes it.
    pub fn level_grid(&self, level: usize) -> DenseGrid {
        let v = self.grid.voxel_count();
        let data = (0..v)
            .flat_map(|x| (0..self.dim).map(move |c| self.index(x, level, c)))
            .map(|i| self.values[i])
            .collect();
        DenseGrid {
            params: self.grid,
            channels: self.dim,
            data,
        }
    }
}
