// Sparse Adam over fixed-size blocks of parameters (one block per voxel, e.g. the 3 x D feature
// channels of a voxel): one invocation per block of the list the backward kernel built of the
// blocks it flagged in `touched` (indirect dispatch); their flags and gradients are reset
// here, so neither the whole gradient buffer nor the whole moment buffers are swept every step. Within a block the masked rule holds (zero gradients
// are skipped), so the result equals masked Adam over the whole range. CPU twin:
// field::adam::adam_blocks_cpu. Under VEC4_CHANNELS (a block a multiple of 4 long) the
// parameters are read and written four at a time, each with the same operations as alone.
#import dispatch
#import adam

// Keep in sync with field::adam::AdamBlocksParams (48 bytes).
struct AdamBlocksParams {
    blocks: u32,
    block: u32,         // parameters per block
    first_block: u32,   // of this range in `touched` (a split grid runs once per binding)
    _pad1: u32,
    step: AdamStep,
}

@group(0) @binding(0) var<uniform> params: AdamBlocksParams;
#ifdef VEC4_CHANNELS
@group(0) @binding(1) var<storage, read_write> values: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> grads: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> m1: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> m2: array<vec4<f32>>;
#else
@group(0) @binding(1) var<storage, read_write> values: array<f32>;
@group(0) @binding(2) var<storage, read_write> grads: array<f32>;
@group(0) @binding(3) var<storage, read_write> m1: array<f32>;
@group(0) @binding(4) var<storage, read_write> m2: array<f32>;
#endif
@group(0) @binding(5) var<storage, read_write> touched: array<u32>;
@group(0) @binding(6) var<storage, read> list: array<u32>;   // touched blocks, any order
@group(0) @binding(7) var<storage, read> args: array<u32>;   // args[0]: their number

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = flat_index(gid, groups);
    if (k >= args[0]) {
        return;
    }
    // a split grid runs once per binding: each run takes the blocks of its range
    let listed = list[k];
    if (listed < params.first_block || listed >= params.first_block + params.blocks) {
        return;
    }
    touched[listed] = 0u;
    let b = listed - params.first_block;
#ifdef VEC4_CHANNELS
    let quads = params.block / 4u;
    for (var j = 0u; j < quads; j++) {
        let i = b * quads + j;
        let g = grads[i];
        let live = g != vec4<f32>(0.0);
        if (!any(live)) {
            continue;
        }
        grads[i] = vec4<f32>(0.0);
        // a zero gradient keeps its parameter and moments (the masked rule)
        let old1 = m1[i];
        let old2 = m2[i];
        let value = values[i];
        let u = adam_update4(g, old1, old2, params.step, params.step);
        m1[i] = select(old1, u.m1, live);
        m2[i] = select(old2, u.m2, live);
        values[i] = select(value, value - u.step, live);
    }
#else
    for (var j = 0u; j < params.block; j++) {
        let i = b * params.block + j;
        let g = grads[i];
        if (g == 0.0) {
            continue;
        }
        grads[i] = 0.0;
        let u = adam_update(g, m1[i], m2[i], params.step);
        m1[i] = u.x;
        m2[i] = u.y;
        values[i] -= u.z;
    }
#endif
}
