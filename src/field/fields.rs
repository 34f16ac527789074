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

    /// This field resampled onto `grid` (coarse to fine): each voxel of `grid` gets the
    /// trilinear raw density and raw normal of this field at its centre, as a ray samples it
    /// (on a grid that halves the voxel, trilinear over the fine voxels then gives back the
    /// coarse field exactly). Density is per voxel length (an alpha over one voxel), so it is
    /// rescaled by the ratio of voxel sizes through softplus with the fit's `shift`: a ray
    /// crosses the same opacity per metre at either size.
    pub fn resampled(&self, grid: GridParams, shift: f32) -> GeometryField {
        use rayon::prelude::*;
        let (from, to) = (self.grid.voxel_count(), grid.voxel_count());
        let scale = grid.voxel_size / self.grid.voxel_size;
        let mut values = vec![0.0; to * Self::CHANNELS];
        let samples: Vec<[f32; 4]> = (0..to)
            .into_par_iter()
            .map(|v| {
                let (index, weight) = self.grid.trilinear_corners(grid.centre(v));
                let mut out = [0.0; 4];
                for (&c, &w) in index.iter().zip(&weight) {
                    out[0] += w * self.values[c];
                    for (ch, o) in out.iter_mut().enumerate().skip(1) {
                        *o += w * self.values[Self::element(from, c, ch)];
                    }
                }
                let sigma = super::ray::softplus(out[0] + shift) * scale;
                out[0] = super::ray::softplus_inverse(sigma) - shift;
                out
            })
            .collect();
        for (v, s) in samples.iter().enumerate() {
            for (ch, &value) in s.iter().enumerate() {
                values[Self::element(to, v, ch)] = value;
            }
        }
        GeometryField { grid, values }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::ray::{softplus, softplus_inverse};
    use glam::Vec3;

    #[test]
    fn softplus_inverse_undoes_softplus_down_to_carved_densities() {
        for x in [-12.6f32, -8.0, -1.0, 0.0, 0.5, 3.0, 19.0, 25.0] {
            let back = softplus_inverse(softplus(x));
            // softplus itself keeps ~1e-7 / e^x of its value below -8 (ln of 1 + tiny)
            let tolerance = if x < -8.0 {
                0.1
            } else {
                1e-3 * x.abs().max(1.0)
            };
            assert!((back - x).abs() < tolerance, "{x} -> {back}");
        }
        // below about -17 softplus rounds to 0 in f32 (as in WGSL): the inverse stays finite
        // and at least as empty
        let back = softplus_inverse(softplus(-30.0));
        assert!(back.is_finite() && back <= -15.0, "{back}");
    }

    /// Resampled onto a grid of half the voxel size, the density per metre is the coarse
    /// field's at shared centres and that of its trilinear raw density between them; normals
    /// are interpolated.
    #[test]
    fn resampling_keeps_the_density_per_metre_and_interpolates_normals() {
        let coarse_grid = GridParams::covering(Vec3::ZERO, Vec3::splat(0.08), 0.02);
        let fine_grid = GridParams::covering(Vec3::ZERO, Vec3::splat(0.08), 0.01);
        let shift = -4.6;
        let n = coarse_grid.voxel_count();
        let mut coarse = GeometryField::new(coarse_grid, 0.0);
        let mut rng = Rng::new(3);
        for x in coarse.values.iter_mut() {
            *x = rng.range(-10.0, 6.0);
        }
        let fine = coarse.resampled(fine_grid, shift);
        let m = fine_grid.voxel_count();
        let per_metre =
            |f: &GeometryField, v: usize| softplus(f.values[v] + shift) / f.grid.voxel_size;
        let normal = |f: &GeometryField, voxels: usize, v: usize| {
            f.values[GeometryField::element(voxels, v, 2)]
        };
        // softplus of a very negative raw value keeps few digits in f32 (as in WGSL), so the
        // tolerance has an absolute part: 1e-3 per metre, an alpha of 1e-5 over a voxel
        let close = |a: f32, b: f32| (a - b).abs() <= 1e-4 * a.abs().max(b.abs()) + 1e-3;
        for (x, y, z) in [(0, 0, 0), (1, 2, 3), (4, 4, 4), (2, 0, 3)] {
            let (c, f) = (
                coarse_grid.index(x, y, z),
                fine_grid.index(2 * x, 2 * y, 2 * z),
            );
            let (a, b) = (per_metre(&coarse, c), per_metre(&fine, f));
            assert!(close(a, b), "shared centre ({x},{y},{z}): {a} vs {b}");
            assert!(close(normal(&coarse, n, c), normal(&fine, m, f)));
        }
        // halfway between two coarse centres along x
        let (c0, c1) = (coarse_grid.index(1, 2, 3), coarse_grid.index(2, 2, 3));
        let f = fine_grid.index(3, 4, 6);
        let raw = 0.5 * (coarse.values[c0] + coarse.values[c1]);
        let mean = softplus(raw + shift) / coarse_grid.voxel_size;
        assert!(
            close(mean, per_metre(&fine, f)),
            "{mean} vs {}",
            per_metre(&fine, f)
        );
        let mean = 0.5 * (normal(&coarse, n, c0) + normal(&coarse, n, c1));
        assert!(close(mean, normal(&fine, m, f)));
    }
}
