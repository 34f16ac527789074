//! Dense voxel grids over an axis-aligned box. CPU twin of shaders/shared/grid.wgsl.

use bytemuck::{Pod, Zeroable};
use glam::{UVec3, Vec3};

/// Grid geometry as the GPU sees it. Keep in sync with `GridParams` in shaders/shared/grid.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GridParams {
    /// World position of voxel (0, 0, 0), metres.
    pub origin: [f32; 3],
    pub voxel_size: f32,
    /// Voxels along x, y, z; each at least 2.
    pub dims: [u32; 3],
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<GridParams>() == 32);

impl GridParams {
    /// A grid whose voxel centres span `[min, max]` at `voxel_size` (the last voxel may overhang):
    /// the default workspace at 5 mm has 100 x 120 x 60 cells, 101 x 121 x 61 voxel centres.
    pub fn covering(min: Vec3, max: Vec3, voxel_size: f32) -> Self {
        // Round-off must not add a cell: 0.6 / 0.005 is 120.00001 in f32.
        // Saturating: an absurd voxel size must give a huge grid (refused by its size), not wrap.
        let n = ((max - min) / voxel_size - 1e-3)
            .ceil()
            .as_uvec3()
            .saturating_add(UVec3::ONE);
        Self {
            origin: min.to_array(),
            voxel_size,
            dims: n.max(UVec3::splat(2)).to_array(),
            _pad: 0,
        }
    }

    /// Why a grid read from a file cannot be used, as (field, message): a voxel size that is
    /// not a positive finite number, an origin that is not finite, fewer than 2 voxels along
    /// an axis, or more voxels than a u32 index reaches (what every kernel indexes with).
    pub fn problem(&self) -> Option<(&'static str, String)> {
        if !(self.voxel_size.is_finite() && self.voxel_size > 0.0) {
            let v = self.voxel_size;
            return Some(("voxel_size", format!("{v} is not a positive finite size")));
        }
        if self.origin.iter().any(|x| !x.is_finite()) {
            return Some(("origin", format!("{:?} is not finite", self.origin)));
        }
        if self.dims.iter().any(|&d| d < 2) {
            return Some((
                "dims",
                format!("{:?}: at least 2 voxels per axis", self.dims),
            ));
        }
        let voxels: u128 = self.dims.iter().map(|&d| d as u128).product();
        if voxels > u32::MAX as u128 {
            return Some((
                "dims",
                format!("{:?}: {voxels} voxels, more than 2^32", self.dims),
            ));
        }
        None
    }

    pub fn voxel_count(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    pub fn index(&self, x: u32, y: u32, z: u32) -> usize {
        let [nx, ny, _] = self.dims;
        x as usize + nx as usize * (y as usize + ny as usize * z as usize)
    }

    pub fn min(&self) -> Vec3 {
        Vec3::from(self.origin)
    }

    pub fn max(&self) -> Vec3 {
        self.min() + (UVec3::from(self.dims) - UVec3::ONE).as_vec3() * self.voxel_size
    }

    /// The centre of voxel `v` (x fastest, then y, then z; `index`'s order), metres.
    pub fn centre(&self, v: usize) -> Vec3 {
        let [nx, ny, _] = self.dims;
        let (x, y, z) = (v as u32 % nx, (v as u32 / nx) % ny, v as u32 / (nx * ny));
        self.min() + UVec3::new(x, y, z).as_vec3() * self.voxel_size
    }

    /// The voxel whose centre is nearest to `p` (floor(x + 0.5) per axis, clamped to the
    /// grid). Twin of `nearest_voxel` in shaders/shared/grid.wgsl.
    pub fn nearest_index(&self, p: Vec3) -> usize {
        let top = UVec3::from(self.dims).as_vec3() - 1.0;
        let q = ((p - self.min()) / self.voxel_size + 0.5)
            .floor()
            .clamp(Vec3::ZERO, top);
        self.index(q.x as u32, q.y as u32, q.z as u32)
    }

    /// The 8 corner indices and weights of a trilinear lookup at `p`; points outside clamp to
    /// the border. Same operations, in the same order, as `trilinear_corners` in WGSL.
    pub fn trilinear_corners(&self, p: Vec3) -> ([usize; 8], [f32; 8]) {
        let dims = UVec3::from(self.dims);
        let top = (dims - UVec3::ONE).as_vec3();
        let q = ((p - self.min()) / self.voxel_size).clamp(Vec3::ZERO, top);
        let i0 = q.floor().as_uvec3().min(dims - UVec3::splat(2));
        let f = q - i0.as_vec3();
        let mut index = [0; 8];
        let mut weight = [0.0; 8];
        for k in 0..8u32 {
            let bit = UVec3::new(k & 1, (k >> 1) & 1, (k >> 2) & 1);
            let w = |b: u32, f: f32| if b == 1 { f } else { 1.0 - f };
            index[k as usize] = self.index(i0.x + bit.x, i0.y + bit.y, i0.z + bit.z);
            weight[k as usize] = w(bit.x, f.x) * w(bit.y, f.y) * w(bit.z, f.z);
        }
        (index, weight)
    }

    /// d weight[k] / dp of `trilinear_corners` (1/m), zero along axes where p lies outside the
    /// grid. Same operations as `trilinear_weight_gradients` in WGSL.
    pub fn trilinear_weight_gradients(&self, p: Vec3) -> [Vec3; 8] {
        let dims = UVec3::from(self.dims);
        let top = (dims - UVec3::ONE).as_vec3();
        let raw_q = (p - self.min()) / self.voxel_size;
        let q = raw_q.clamp(Vec3::ZERO, top);
        let i0 = q.floor().as_uvec3().min(dims - UVec3::splat(2));
        let f = q - i0.as_vec3();
        let inside = Vec3::select(
            raw_q.cmpeq(q),
            Vec3::splat(1.0 / self.voxel_size),
            Vec3::ZERO,
        );
        let mut d = [Vec3::ZERO; 8];
        for (k, d) in d.iter_mut().enumerate() {
            let bit = UVec3::new(k as u32 & 1, (k as u32 >> 1) & 1, (k as u32 >> 2) & 1);
            let w = |b: u32, f: f32| if b == 1 { f } else { 1.0 - f };
            let sign = |b: u32| if b == 1 { 1.0 } else { -1.0 };
            let (wx, wy, wz) = (w(bit.x, f.x), w(bit.y, f.y), w(bit.z, f.z));
            *d = inside
                * Vec3::new(
                    sign(bit.x) * wy * wz,
                    sign(bit.y) * wx * wz,
                    sign(bit.z) * wx * wy,
                );
        }
        d
    }
}

/// A grid of `channels` floats per voxel, voxel-major (channels interleaved).
#[derive(Debug, Clone, PartialEq)]
pub struct DenseGrid {
    pub params: GridParams,
    pub channels: usize,
    pub data: Vec<f32>,
}

impl DenseGrid {
    pub fn filled(params: GridParams, channels: usize, value: f32) -> Self {
        Self {
            params,
            channels,
            data: vec![value; params.voxel_count() * channels],
        }
    }

    /// Trilinear interpolation of channel `c` at `p`.
    pub fn sample(&self, p: Vec3, c: usize) -> f32 {
        let (index, weight) = self.params.trilinear_corners(p);
        let mut v = 0.0;
        for k in 0..8 {
            v += weight[k] * self.data[index[k] * self.channels + c];
        }
        v
    }
}

impl DenseGrid {
    /// A grid of the chosen channels only, in that order.
    pub fn select_channels(&self, channels: &[usize]) -> DenseGrid {
        let data = self
            .data
            .chunks_exact(self.channels)
            .flat_map(|voxel| channels.iter().map(move |&c| voxel[c]))
            .collect();
        DenseGrid {
            params: self.params,
            channels: channels.len(),
            data,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_workspace_at_5mm_has_the_documented_size() {
        let g = GridParams::covering(
            Vec3::new(-0.25, -0.3, 0.0),
            Vec3::new(0.25, 0.3, 0.3),
            0.005,
        );
        assert_eq!(g.dims, [101, 121, 61]);
        assert!((g.max() - Vec3::new(0.25, 0.3, 0.3)).abs().max_element() < 1e-5);
    }

    #[test]
    fn trilinear_reproduces_a_linear_field() {
        let params = GridParams::covering(Vec3::ZERO, Vec3::new(0.1, 0.2, 0.05), 0.01);
        let mut grid = DenseGrid::filled(params, 1, 0.0);
        let f = |p: Vec3| 2.0 * p.x - 3.0 * p.y + 5.0 * p.z + 0.5;
        let [nx, ny, nz] = params.dims;
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let p = params.min() + Vec3::new(x as f32, y as f32, z as f32) * 0.01;
                    grid.data[params.index(x, y, z)] = f(p);
                }
            }
        }
        for p in [
            Vec3::new(0.013, 0.077, 0.031),
            Vec3::new(0.1, 0.2, 0.05),
            Vec3::splat(0.0),
        ] {
            assert!((grid.sample(p, 0) - f(p)).abs() < 1e-5, "at {p}");
        }
        let (_, w) = params.trilinear_corners(Vec3::new(0.0131, 0.0772, 0.0313));
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn weight_gradients_match_finite_differences() {
        let params = GridParams::covering(Vec3::ZERO, Vec3::new(0.1, 0.2, 0.05), 0.01);
        let eps = 1e-4;
        for p in [
            Vec3::new(0.0131, 0.0772, 0.0313),
            Vec3::new(0.0919, 0.1504, 0.0071),
        ] {
            let d = params.trilinear_weight_gradients(p);
            for (axis, e) in Vec3::AXES.iter().enumerate() {
                let e = *e * eps;
                let (_, up) = params.trilinear_corners(p + e);
                let (_, down) = params.trilinear_corners(p - e);
                for k in 0..8 {
                    let fd = (up[k] - down[k]) / (2.0 * eps);
                    assert!(
                        (fd - d[k][axis]).abs() < 1e-2,
                        "corner {k} axis {axis} at {p}: {fd} vs {}",
                        d[k][axis]
                    );
                }
            }
        }
        // Outside the grid the lookup clamps, so the weights do not move.
        let outside = params.trilinear_weight_gradients(Vec3::new(-0.05, 0.1, 0.02));
        assert!(outside.iter().all(|d| d.x == 0.0) && outside.iter().any(|d| d.y != 0.0));
    }
}
