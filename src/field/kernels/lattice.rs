//! The sample lattice of one ray and the walk over its occupied samples: CPU twin of
//! shaders/shared/lattice.wgsl (same operations, same order). Sample k lies at
//! `t0 + (k + 1/2) step` for `k < count`; an empty occupancy cell is jumped over in one trip to
//! the first lattice index past the ray's exit from it, so skipping changes no sample.

use glam::{UVec3, Vec3};

use super::occupancy::OccupancyParams;
use crate::field::grid::GridParams;
use crate::gpu::constants::LATTICE_MARGIN;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    pub origin: Vec3,
    pub t0: f32,
    pub dir: Vec3,
    pub step: f32,
    pub inv_dir: Vec3,
    pub count: u32,
}

impl Lattice {
    /// The lattice over `[t0, t1)` at `step`, at most `max_samples` long.
    pub fn over(origin: Vec3, dir: Vec3, t0: f32, t1: f32, step: f32, max_samples: u32) -> Self {
        let n = ((t1 - t0) / step - 0.5).ceil();
        let count = if n > 0.0 {
            n.min(max_samples as f32) as u32
        } else {
            0
        };
        Self {
            origin,
            t0,
            dir,
            step,
            inv_dir: Vec3::ONE / dir,
            count,
        }
    }

    /// The lattice of a ray through the grid's box, within `[t_min, t_max)`.
    pub fn for_ray(
        g: &GridParams,
        (origin, dir): (Vec3, Vec3),
        (t_min, t_max): (f32, f32),
        step: f32,
        max_samples: u32,
    ) -> Self {
        let (near, far) = crate::field::ray::clip_to_box(origin, dir, g.min(), g.max());
        Self::over(
            origin,
            dir,
            near.max(t_min),
            far.min(t_max),
            step,
            max_samples,
        )
    }

    pub fn t(&self, k: u32) -> f32 {
        self.t0 + (k as f32 + 0.5) * self.step
    }

    pub fn point(&self, k: u32) -> Vec3 {
        self.origin + self.t(k) * self.dir
    }

    /// The first lattice index after `k` that may lie outside cell `c` (which holds sample k).
    pub fn after_cell(&self, o: &OccupancyParams, g: &GridParams, c: UVec3, k: u32) -> u32 {
        let size = g.voxel_size * o.cell() as f32;
        let lo = g.min() + c.as_vec3() * size;
        let far = Vec3::select(self.dir.cmpge(Vec3::ZERO), lo + Vec3::splat(size), lo);
        let t_axis = (far - self.origin) * self.inv_dir;
        let t_exit = t_axis.x.min(t_axis.y).min(t_axis.z);
        // NaN or a cell behind the sample (rounding at the grid's border): one step
        if t_exit.partial_cmp(&self.t(k)) != Some(std::cmp::Ordering::Greater) {
            return k + 1;
        }
        let j = ((t_exit - self.t0) / self.step - 0.5).ceil();
        let inside = self.t0 + (j - 0.5) * self.step < t_exit - LATTICE_MARGIN * self.step;
        let next = if inside { j } else { j - 1.0 };
        (k + 1).max(next.min(self.count as f32) as u32)
    }

    /// The first occupied sample at or after `k` (`count` when none), and the loop trips taken.
    pub fn next_occupied(
        &self,
        o: &OccupancyParams,
        g: &GridParams,
        occupancy: &[u32],
        k: u32,
    ) -> (u32, u32) {
        let (mut k, mut trips) = (k, 0);
        while k < self.count {
            trips += 1;
            let c = o.cell_coords(g, self.point(k));
            if occupancy[o.cell_index(c)] != 0 {
                break;
            }
            k = self.after_cell(o, g, c, k);
        }
        (k, trips)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Walking with jumps visits exactly the occupied samples that testing every lattice index
    /// finds, on random grids, occupancies and rays (including axis-parallel ones).
    #[test]
    fn jumps_skip_only_empty_samples() {
        let mut rng = Rng::new(3);
        let (mut positions, mut trips, mut occupied) = (0, 0, 0);
        for trial in 0..40 {
            let min = Vec3::new(-0.1, 0.05, 0.0);
            let size = Vec3::new(
                0.08 + 0.01 * (trial % 7) as f32,
                0.11,
                0.04 + 0.01 * (trial % 4) as f32,
            );
            let grid = GridParams::covering(min, min + size, 0.01);
            let o = OccupancyParams::for_grid(&grid, [1, 2, 4][trial % 3]);
            let occupancy: Vec<u32> = (0..o.cell_count())
                .map(|_| (rng.f32() < 0.3) as u32)
                .collect();
            for r in 0..50 {
                let origin = grid.min() + Vec3::new(rng.f32(), rng.f32(), 2.0) * 0.3
                    - Vec3::new(0.1, 0.1, 0.0);
                let target = grid.min() + Vec3::new(rng.f32(), rng.f32(), rng.f32()) * size;
                let mut dir = target - origin;
                if r % 10 == 0 {
                    dir.x = 0.0; // parallel to the x faces
                }
                let dir = dir.normalize();
                let (near, far) =
                    crate::field::ray::clip_to_box(origin, dir, grid.min(), grid.max());
                let step = [0.005, 0.0037, 0.01][r % 3];
                let l = Lattice::over(origin, dir, near.max(0.0), far, step, 10_000);
                let expect: Vec<u32> = (0..l.count)
                    .filter(|&k| occupancy[o.cell_of(&grid, l.point(k))] != 0)
                    .collect();
                let mut got = Vec::new();
                let mut walk = l.next_occupied(&o, &grid, &occupancy, 0);
                while walk.0 < l.count {
                    got.push(walk.0);
                    trips += walk.1;
                    walk = l.next_occupied(&o, &grid, &occupancy, walk.0 + 1);
                }
                trips += walk.1;
                assert_eq!(got, expect, "trial {trial}, ray {r}");
                positions += l.count;
                occupied += expect.len() as u32;
            }
        }
        // the walk really jumps, and the rays really meet occupied cells
        assert!(occupied > 1000, "{occupied} occupied samples");
        assert!(
            10 * trips < 7 * positions,
            "{trips} trips for {positions} positions"
        );
    }
}
