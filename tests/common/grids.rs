//! Random grids and rays for the ray-marching kernels' tests (the ray marcher, visibility).

use glam::Vec3;
use ingrid::field::kernels::occupancy::occupancy_cpu;
use ingrid::field::kernels::raymarch::MarchSettings;
use ingrid::field::{DenseGrid, GpuRay, GridParams};
use ingrid::rng::Rng;

/// A random grid of raw densities: a few dense blobs over a mostly empty background, so rays
/// both pass through and terminate early.
pub fn random_density(rng: &mut Rng, params: GridParams) -> DenseGrid {
    let mut grid = DenseGrid::filled(params, 1, 0.0);
    let blobs: Vec<(Vec3, f32)> = (0..6)
        .map(|_| {
            let c = params.min()
                + (params.max() - params.min()) * Vec3::new(rng.f32(), rng.f32(), rng.f32());
            (c, rng.range(0.01, 0.03))
        })
        .collect();
    let [nx, ny, nz] = params.dims;
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let p = params.min() + Vec3::new(x as f32, y as f32, z as f32) * params.voxel_size;
                let inside = blobs.iter().any(|(c, r)| p.distance(*c) < *r);
                let base = if inside {
                    rng.range(2.0, 8.0)
                } else {
                    rng.range(-12.0, -4.0)
                };
                grid.data[params.index(x, y, z)] = base;
            }
        }
    }
    grid
}

/// The outside of the blobs in the grid's far half (x) as a fit empties space (alpha ~1e-11),
/// so that marchers skip it.
pub fn empty_far_half(rng: &mut Rng, density: &mut DenseGrid) {
    let params = density.params;
    let [nx, ny, nz] = params.dims;
    for z in 0..nz {
        for y in 0..ny {
            for x in nx / 2..nx {
                let d = &mut density.data[params.index(x, y, z)];
                if *d < 0.0 {
                    *d = rng.range(-30.0, -20.0);
                }
            }
        }
    }
}

/// The march's occupancy grid of `density` has a real share of empty cells.
pub fn assert_skips(density: &DenseGrid, settings: &MarchSettings) {
    let occupancy = occupancy_cpu(&settings.occupancy_build(density.params), &density.data);
    let empty = occupancy.iter().filter(|&&o| o == 0).count();
    assert!(
        5 * empty > occupancy.len(),
        "{empty} of {} cells empty",
        occupancy.len()
    );
}

pub fn random_rays(rng: &mut Rng, params: GridParams, n: usize) -> Vec<GpuRay> {
    let centre = 0.5 * (params.min() + params.max());
    (0..n)
        .map(|_| {
            let dir = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let origin =
                centre - 0.3 * dir + 0.04 * Vec3::new(rng.normal(), rng.normal(), rng.normal());
            let mut ray = GpuRay::new(origin, dir);
            ray.t_min = rng.range(0.0, 0.15);
            ray
        })
        .collect()
}
