// Orders a batch of training rays for the geometry step: the live rays (those whose lattice
// meets an occupied cell) first, the dead ones after them, and each ray's first occupied
// lattice index. A SIMD group of the geometry step then holds live rays only or dead rays
// only: it runs as long as its longest ray, so a group that mixes one live ray with seven dead
// ones costs as much as eight live ones. The order changes which invocation takes which ray,
// not what any ray computes. Under selective finetuning a ray whose occupied samples all lie in
// cells with no trainable voxel near (CELL_NEAR_TRAINABLE) is dead too, its first index its
// lattice's length: its gradient would reach frozen voxels only, so the step skips it (its
// loss then reads as an empty ray's). One invocation per ray. CPU twin:
// field::live_rays::live_rays_cpu.
#import dispatch
#import grid
#import ray
#import occupancy
#import lattice
#import train_batch

@group(0) @binding(0) var<uniform> params: GeometryParams;
@group(0) @binding(1) var<storage, read> rays: array<TrainRay>;
@group(0) @binding(2) var<storage, read> occupancy: array<u32>;
@group(0) @binding(3) var<storage, read_write> order: array<u32>;
@group(0) @binding(4) var<storage, read_write> first: array<u32>;
// (live rays so far, dead rays so far); cleared before each step
@group(0) @binding(5) var<storage, read_write> counts: array<atomic<u32>, 2>;
// per occupancy cell, CELL_HOLDS_TRAINABLE and CELL_NEAR_TRAINABLE
@group(0) @binding(6) var<storage, read> trainable_cells: array<u32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    if (i >= params.n_rays) {
        return;
    }
    let ray = rays[i];
    let g = params.grid;
    let walk = ray_lattice(g, ray.origin, ray.dir, ray.t_min, ray.t_max, params.step, params.max_samples);
    let k = next_occupied(walk, params.occ, g, 0u);
    // the first occupied sample near a trainable voxel (k itself in a fit)
    var useful = k;
    while (useful < walk.count) {
        let c = occupancy_cell_coords(params.occ, g, lattice_point(walk, useful));
        if ((trainable_cells[occupancy_cell_index(params.occ, c)] & CELL_NEAR_TRAINABLE) != 0u) {
            break;
        }
        useful = next_occupied(walk, params.occ, g, lattice_after_cell(walk, params.occ, g, c, useful));
    }
    let live = useful < walk.count;
    first[i] = select(walk.count, k, live);
    if (live) {
        order[atomicAdd(&counts[0], 1u)] = i;
    } else {
        order[params.n_rays - 1u - atomicAdd(&counts[1], 1u)] = i;
    }
}
