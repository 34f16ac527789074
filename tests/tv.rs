//! `shaders/tv.wgsl` against its CPU twin (`tv_grad_cpu`).

mod common;

use common::cells::*;
use ingrid::gpu::buffers;
use ingrid::gpu::harness::{Tolerance, compare, random_vec};
use ingrid::rng::Rng;

#[test]
fn total_variation_matches_cpu_twin() {
    use ingrid::field::kernels::tv::{TotalVariation, TvParams, tv_grad_cpu};
    let ctx = common::gpu();
    let mut rng = Rng::new(8);
    let (grid, occ, occupancy) = case(&mut rng);
    let v = grid.voxel_count();
    let values = random_vec(&mut rng, 4 * v, -3.0, 3.0);
    // the geometry step's gradient is already there: TV adds to it
    let before = random_vec(&mut rng, 4 * v, -1e-3, 1e-3);
    let p = TvParams::new(&grid, occ, 1e-2);
    let mut cpu = before.clone();
    tv_grad_cpu(&p, &values, &occupancy, &mut cpu);
    let changed = cpu.iter().zip(&before).filter(|(a, b)| a != b).count();
    assert!(
        changed > v / 8 && changed < 4 * v - v / 8,
        "{changed} of {}",
        4 * v
    );
    let cells = lists_on_device(&ctx, &occ, &occupancy);
    let values_buf = buffers::upload(&ctx, "values", &values).unwrap();
    let grads_buf = buffers::upload(&ctx, "grads", &before).unwrap();
    let params = buffers::uniform(&ctx, "tv params", &p);
    let tv = TotalVariation::new(&ctx).unwrap();
    let group = tv.bind(&ctx, &params, &values_buf, &cells, &grads_buf);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    tv.encode(&mut encoder, &group, &cells, None);
    ctx.queue.submit([encoder.finish()]);
    let gpu: Vec<f32> = buffers::read_back(&ctx, &grads_buf, 4 * v).unwrap();
    let tol = Tolerance {
        abs: 1e-9,
        rel: 1e-5,
    };
    compare("tv", &gpu, &cpu, tol).unwrap();
}
