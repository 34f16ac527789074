//! `shaders/occupancy.wgsl` (the occupancy grid's rebuild) against its CPU twin (`occupancy_cpu`).

mod common;

use glam::Vec3;
use ingrid::field::GridParams;
use ingrid::field::kernels::occupancy::OccupancyParams;
use ingrid::field::kernels::raymarch::MarchSettings;
use ingrid::rng::Rng;

#[test]
fn occupancy_rebuild_matches_cpu_twin() {
    use ingrid::field::kernels::occupancy::{
        OccupancyBuildParams, OccupancyBuilder, occupancy_cpu,
    };
    use ingrid::gpu::buffers;
    let ctx = common::gpu();
    let mut rng = Rng::new(4);
    let grid = GridParams::covering(Vec3::ZERO, Vec3::new(0.1, 0.08, 0.05), 0.005);
    // Mostly empty air with a few dense voxels, like a trained field.
    let density: Vec<f32> = (0..grid.voxel_count())
        .map(|_| if rng.chance(0.01) { 3.0 } else { -12.0 })
        .collect();
    let occ = OccupancyParams::for_grid(&grid, 4);
    let settings = MarchSettings::for_voxel(grid.voxel_size);
    // Read as a density grid and as the training kernels' field, whose normal channels (here
    // large, so that reading one as a density would fill the cell) lie between the densities.
    let interleaved: Vec<f32> = density.iter().flat_map(|&d| [d, 9.0, 9.0, 9.0]).collect();
    let mut cpu = Vec::new();
    for (stride, values) in [(1, &density), (4, &interleaved)] {
        let p = OccupancyBuildParams {
            grid,
            occ,
            shift: settings.shift,
            interval: 0.5,
            threshold: 1e-4,
            density_stride: stride,
        };
        cpu = occupancy_cpu(&p, values);
        let builder = OccupancyBuilder::new(&ctx).unwrap();
        let params = buffers::uniform(&ctx, "p", &p);
        let field = buffers::upload(&ctx, "density", values).unwrap();
        let out = buffers::output(&ctx, "occupancy", occ.cell_count() as u64 * 4).unwrap();
        let group = builder.bind(&ctx, &params, &field, &out);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        builder.encode(&mut encoder, &group, occ.cell_count() as u32);
        ctx.queue.submit([encoder.finish()]);
        let gpu: Vec<u32> = buffers::read_back(&ctx, &out, occ.cell_count()).unwrap();
        ingrid::gpu::harness::compare_exact("occupancy", &gpu, &cpu).unwrap();
        if stride == 4 {
            assert_eq!(
                cpu,
                occupancy_cpu(
                    &OccupancyBuildParams {
                        density_stride: 1,
                        ..p
                    },
                    &density
                )
            );
        }
    }
    let empty = cpu.iter().filter(|&&c| c == 0).count();
    assert!(
        empty > 0 && empty < cpu.len(),
        "{empty} of {} cells empty",
        cpu.len()
    );
    // Every dense voxel lies in an occupied cell.
    for z in 0..grid.dims[2] {
        for y in 0..grid.dims[1] {
            for x in 0..grid.dims[0] {
                if density[grid.index(x, y, z)] > 0.0 {
                    let p = grid.min() + Vec3::new(x as f32, y as f32, z as f32) * grid.voxel_size;
                    assert_eq!(
                        cpu[occ.cell_of(&grid, p)],
                        1,
                        "dense voxel ({x}, {y}, {z}) in an empty cell"
                    );
                }
            }
        }
    }
}
