// Adam over a range of parameters, one invocation per parameter. Masked (DVGO's masked Adam):
// a parameter whose gradient is exactly zero this step keeps its value and its moments, so
// voxels no ray reached do not drift. CPU twin: field::adam::adam_cpu.
#import dispatch
#import adam

// Keep in sync with field::adam::AdamParams (48 bytes).
struct AdamParams {
    offset: u32,         // first parameter of the range
    count: u32,
    masked: u32,         // 1: skip zero gradients
    _pad0: u32,
    step: AdamStep,
}

@group(0) @binding(0) var<uniform> params: AdamParams;
@group(0) @binding(1) var<storage, read_write> values: array<f32>;
@group(0) @binding(2) var<storage, read> grads: array<f32>;
@group(0) @binding(3) var<storage, read_write> m1: array<f32>;
@group(0) @binding(4) var<storage, read_write> m2: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = flat_index(gid, groups);
    if (k >= params.count) {
        return;
    }
    let i = params.offset + k;
    let g = grads[i];
    if (params.masked == 1u && g == 0.0) {
        return;
    }
    let u = adam_update(g, m1[i], m2[i], params.step);
    m1[i] = u.x;
    m2[i] = u.y;
    values[i] -= u.z;
}
