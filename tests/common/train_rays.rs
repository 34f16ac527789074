//! Training rays and occupancy on a small grid, for the geometry step's and live_rays' tests.

use glam::Vec3;
use ingrid::field::GridParams;
use ingrid::field::kernels::geometry_step::TrainRay;
use ingrid::field::kernels::occupancy::OccupancyParams;
use ingrid::rng::Rng;

/// A 10 x 8 x 6 cm grid of 8 mm voxels.
pub fn small_grid() -> GridParams {
    GridParams::covering(
        Vec3::new(-0.05, -0.04, 0.0),
        Vec3::new(0.05, 0.04, 0.06),
        0.008,
    )
}

/// Occupancy cells of 2 voxels, two thirds of them occupied at random.
pub fn two_thirds_occupied(rng: &mut Rng, grid: &GridParams) -> (OccupancyParams, Vec<u32>) {
    let occ = OccupancyParams::for_grid(grid, 2);
    let occupancy = (0..occ.cell_count())
        .map(|_| (rng.below(3) > 0) as u32)
        .collect();
    (occ, occupancy)
}

pub fn random_rays(rng: &mut Rng, grid: GridParams, n: usize) -> Vec<TrainRay> {
    let centre = 0.5 * (grid.min() + grid.max());
    let size = (grid.max() - grid.min()).length();
    (0..n)
        .map(|k| {
            let dir = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let origin = centre - size * dir
                + 0.2 * size * Vec3::new(rng.normal(), rng.normal(), rng.normal());
            let labelled = k % 2 == 0;
            let normal = match k % 4 {
                0 => Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize(),
                _ => Vec3::ZERO, // unknown normal, or a background ray
            };
            TrainRay {
                origin: origin.to_array(),
                t_min: 0.0,
                dir: dir.to_array(),
                t_max: f32::MAX,
                normal: normal.to_array(),
                labelled: if labelled { 1.0 } else { 0.0 },
            }
        })
        .collect()
}
