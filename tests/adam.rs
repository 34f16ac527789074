//! `shaders/adam.wgsl` (masked Adam with freeze and clear) and `shaders/adam_blocks.wgsl`
//! (sparse Adam over the touched blocks, over split bindings) against their CPU twins.

mod common;

use common::cells::*;
use ingrid::field::kernels::active_cells::{active_cells_cpu, all_trainable};
use ingrid::field::kernels::adam::{AdamSettings, AdamStep, adam_update};
use ingrid::gpu::buffers;
use ingrid::gpu::harness::{Tolerance, compare, random_vec};
use ingrid::rng::Rng;

/// Masked Adam over every parameter: the reference the sparse block step must equal.
fn masked_adam(step: &AdamStep, values: &mut [f32], grads: &[f32], m1: &mut [f32], m2: &mut [f32]) {
    for i in 0..values.len() {
        if grads[i] != 0.0 {
            values[i] -= adam_update(grads[i], &mut m1[i], &mut m2[i], step);
        }
    }
}

#[test]
fn geometry_adam_matches_cpu_twin_with_freeze_and_clears_its_gradient() {
    use ingrid::field::kernels::adam::{Adam, AdamParams, adam_cpu};
    let ctx = common::gpu();
    let mut rng = Rng::new(5);
    let (grid, occ, occupancy) = case(&mut rng);
    let v = grid.voxel_count();
    let [_, active] = active_cells_cpu(&occ, &occupancy, &all_trainable(&occ));
    let cells = lists_on_device(&ctx, &occ, &occupancy);
    let trainable: Vec<u32> = (0..v).map(|_| (rng.below(10) < 7) as u32).collect();
    let mut values = random_vec(&mut rng, 4 * v, -1.0, 1.0);
    let (mut m1, mut m2) = (vec![0.0; 4 * v], vec![0.0; 4 * v]);
    let values_buf = buffers::upload(&ctx, "values", &values).unwrap();
    let grads_buf = buffers::zeroed(&ctx, "grads", 16 * v as u64).unwrap();
    let [m1_buf, m2_buf] = ["m1", "m2"].map(|l| buffers::zeroed(&ctx, l, 16 * v as u64).unwrap());
    let trainable_buf = buffers::upload(&ctx, "trainable", &trainable).unwrap();
    let adam = Adam::new(&ctx).unwrap();
    let normal = AdamSettings {
        lr: 0.01,
        ..Default::default()
    };
    // gradients only where one can arrive (active cells), a fifth of them exactly zero; the
    // training kernels' layout: voxel x's four parameters at 4 x .. 4 x + 4
    let owner = |i: usize| i / 4;
    let reachable: Vec<bool> = (0..v).map(|x| in_cells(&grid, &occ, &active, x)).collect();
    for t in 1..=4u32 {
        let mut grads: Vec<f32> = (0..4 * v)
            .map(
                |i| match reachable[owner(i)] && !(i + t as usize).is_multiple_of(5) {
                    true => rng.range(-2.0, 2.0),
                    false => 0.0,
                },
            )
            .collect();
        ctx.queue
            .write_buffer(&grads_buf, 0, bytemuck::cast_slice(&grads));
        let p = AdamParams::new(grid, occ, &AdamSettings::default(), &normal, t);
        adam_cpu(&p, &mut values, &mut grads, &mut m1, &mut m2, &trainable);
        assert!(
            grads.iter().all(|g| *g == 0.0),
            "the twin clears the gradient"
        );
        let params = buffers::uniform(&ctx, "adam params", &p);
        let buffers5 = [&params, &values_buf, &grads_buf, &m1_buf, &m2_buf];
        let group = adam.bind(&ctx, buffers5, &trainable_buf, &cells);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        adam.encode(&mut encoder, &group, &cells, None);
        ctx.queue.submit([encoder.finish()]);
    }
    let left: Vec<f32> = buffers::read_back(&ctx, &grads_buf, 4 * v).unwrap();
    assert!(
        left.iter().all(|g| *g == 0.0),
        "the kernel clears the gradient"
    );
    let tol = Tolerance {
        abs: 1e-6,
        rel: 1e-5,
    };
    let gpu_values: Vec<f32> = buffers::read_back(&ctx, &values_buf, 4 * v).unwrap();
    compare("values", &gpu_values, &values, tol).unwrap();
    compare(
        "m2",
        &buffers::read_back(&ctx, &m2_buf, 4 * v).unwrap(),
        &m2,
        tol,
    )
    .unwrap();
    // frozen voxels and unreachable ones kept their moments; trainable reachable ones moved
    let frozen = (0..v).find(|&x| trainable[x] == 0 && reachable[x]).unwrap();
    let moved = (0..v).find(|&x| trainable[x] == 1 && reachable[x]).unwrap();
    assert_eq!((m2[4 * frozen], m2[4 * frozen + 2]), (0.0, 0.0));
    assert!(m2[4 * moved] > 0.0 && m2[4 * moved + 3] > 0.0);
    assert!(
        (0..v).any(|x| !reachable[x])
            && (0..v)
                .filter(|&x| !reachable[x])
                .all(|x| m2[4 * x..4 * x + 4] == [0.0; 4])
    );
}

#[test]
fn sparse_block_adam_equals_masked_adam_and_its_twin_over_split_bindings() {
    let ctx = common::gpu();
    // 24 parameters per block run four at a time (VEC4_CHANNELS), 18 one at a time
    for block in [24, 18] {
        sparse_block_adam_case(&ctx, block);
    }
}

fn sparse_block_adam_case(ctx: &ingrid::gpu::GpuContext, block: usize) {
    use ingrid::field::kernels::adam::{
        AdamBlocks, AdamBlocksParams, TouchedList, adam_blocks_cpu,
    };
    use ingrid::gpu::constants::TOUCHED_FROZEN;
    use ingrid::gpu::split::{SplitBuffer, SplitLayout};
    let adam = AdamBlocks::new(ctx, block).unwrap();
    let mut rng = Rng::new(12);
    let blocks = 3000;
    let n = blocks * block;
    let start = random_vec(&mut rng, n, -1.0, 1.0);
    let (mut dense, mut sparse) = (start.clone(), start.clone());
    let (mut dm1, mut dm2, mut sm1, mut sm2) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    // The GPU side runs split across two bindings, one pass per binding, as a big grid would.
    let layout = SplitLayout::new("adam test", n, block, 1700 * block as u64 * 4).unwrap();
    assert_eq!(layout.used, 2);
    let values = SplitBuffer::upload(ctx, "values", layout, &start).unwrap();
    let [grads_buf, m1, m2] =
        ["grads", "m1", "m2"].map(|l| SplitBuffer::zeroed(ctx, l, layout).unwrap());
    let touched_buf = buffers::zeroed(ctx, "touched", blocks as u64 * 4).unwrap();
    let list = TouchedList::new(ctx, blocks).unwrap();
    let settings = AdamSettings::default();
    // Finetuning freezes some blocks: they receive gradient but are never listed or changed.
    let frozen: Vec<bool> = (0..blocks).map(|_| rng.chance(0.05)).collect();
    let is_frozen = |i: usize| frozen[i / block];
    for t in 1..=3u32 {
        // A tenth of the blocks receive gradient, some of its entries exactly zero.
        let touched: Vec<u32> = (0..blocks)
            .map(|b| match frozen[b] {
                true => TOUCHED_FROZEN,
                false => rng.chance(0.1) as u32,
            })
            .collect();
        let grads: Vec<f32> = (0..n)
            .map(|i| {
                if touched[i / block] != 0 && !rng.chance(0.1) {
                    rng.range(-1.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect();
        let step = AdamStep::new(&settings, t);
        let unfrozen: Vec<f32> = (0..n)
            .map(|i| if is_frozen(i) { 0.0 } else { grads[i] })
            .collect();
        masked_adam(&step, &mut dense, &unfrozen, &mut dm1, &mut dm2);
        let (mut g, mut flags) = (grads.clone(), touched.clone());
        ctx.queue
            .write_buffer(&touched_buf, 0, bytemuck::cast_slice(&touched));
        // the list as the backward kernel leaves it: any order, with its dispatch size
        let mut listed: Vec<u32> = (0..blocks as u32)
            .filter(|&b| touched[b as usize] == 1)
            .collect();
        listed.reverse();
        let n = listed.len() as u32;
        ctx.queue
            .write_buffer(&list.list, 0, bytemuck::cast_slice(&listed));
        let args = [n, n.div_ceil(64), 1, 1];
        ctx.queue
            .write_buffer(&list.args, 0, bytemuck::cast_slice(&args));
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        for c in 0..layout.used {
            let r = layout.range(c);
            let p = AdamBlocksParams::new(&settings, t, r.start / block, r.len() / block, block);
            let (v, gc) = (&mut sparse[r.clone()], &mut g[r.clone()]);
            let (a, b) = (&mut sm1[r.clone()], &mut sm2[r.clone()]);
            adam_blocks_cpu(&p, v, gc, a, b, &mut flags);
            ctx.queue
                .write_buffer(&grads_buf.chunks[c], 0, bytemuck::cast_slice(&grads[r]));
            let params = buffers::uniform(ctx, "p", &p);
            let chunk = [&values, &grads_buf, &m1, &m2].map(|b| &b.chunks[c]);
            let group = adam.bind(
                ctx,
                [
                    &params,
                    chunk[0],
                    chunk[1],
                    chunk[2],
                    chunk[3],
                    &touched_buf,
                ],
                &list,
            );
            adam.encode(&mut encoder, &group, &list, None);
        }
        ctx.queue.submit([encoder.finish()]);
        assert!(
            g.iter().enumerate().all(|(i, x)| *x == 0.0 || is_frozen(i))
                && (0..blocks).all(|b| flags[b] == if frozen[b] { TOUCHED_FROZEN } else { 0 }),
            "the twin resets what it visits, and only that"
        );
    }
    assert_eq!(
        sparse, dense,
        "sparse block Adam is masked Adam, bit for bit"
    );
    let tol = Tolerance {
        abs: 1e-6,
        rel: 1e-5,
    };
    compare("values", &values.read_back(ctx).unwrap(), &sparse, tol).unwrap();
    compare("m2", &m2.read_back(ctx).unwrap(), &sm2, tol).unwrap();
    let left: Vec<f32> = grads_buf.read_back(ctx).unwrap();
    assert!(
        left.iter()
            .enumerate()
            .all(|(i, g)| *g == 0.0 || is_frozen(i)),
        "the kernel resets the gradients it consumed"
    );
    assert!(
        (0..n).all(|i| !is_frozen(i) || sparse[i] == start[i]),
        "frozen blocks keep their values"
    );
}
