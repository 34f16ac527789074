// The first of the two passes that order a batch of training rays for the geometry step: per
// ray, its first occupied lattice index and its count of occupied lattice positions, and the
// rays per bucket of that count (shared/train_batch.wgsl, `ray_bucket`); live_rays_order.wgsl
// then writes the order, live rays with the most occupied positions first, dead rays (whose
// lattice meets no occupied cell) last. A SIMD group of the step runs as long as its longest
// ray (lavapipe runs masked lanes too), so rays of like length side by side waste the least:
// on a fit of noisy stacked_cups after 600 steps, groups of 8 in batch order walk 1.54x the
// samples their rays need, sorted by this count 1.02x. The order changes which invocation takes
// which ray, not what any ray computes. Under selective finetuning a ray whose occupied samples
// all lie in cells with no trainable voxel near (CELL_NEAR_TRAINABLE) is dead too, its first
// index its lattice's length: its gradient would reach frozen voxels only, so the step skips
// it (its loss then reads as an empty ray's). One invocation per ray. CPU twin:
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
@group(0) @binding(3) var<storage, read_write> first: array<u32>;
// per ray, its occupied lattice positions from `first` on (0 for a dead ray)
@group(0) @binding(4) var<storage, read_write> samples: array<u32>;
// rays per bucket; cleared before each step
@group(0) @binding(5) var<storage, read_write> buckets: array<atomic<u32>, RAY_BUCKETS>;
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
    let start = select(walk.count, k, useful < walk.count);
    first[i] = start;
    // the occupied positions, a cell at a time: the samples of [j, after) all lie in cell c
    var n = 0u;
    var j = start;
    while (j < walk.count) {
        let c = occupancy_cell_coords(params.occ, g, lattice_point(walk, j));
        let after = lattice_after_cell(walk, params.occ, g, c, j);
        if (occupancy[occupancy_cell_index(params.occ, c)] != 0u) {
            n += after - j;
        }
        j = after;
    }
    samples[i] = n;
    atomicAdd(&buckets[ray_bucket(n)], 1u);
}
