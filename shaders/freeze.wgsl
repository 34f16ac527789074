// Selective finetuning (paper IV-D): zeroes the geometry gradient (density and the three
// normal channels) of every voxel that is not trainable, so that masked Adam leaves those
// voxels and their moments exactly as they were. One invocation per voxel.
// CPU twin: field::freeze::freeze_cpu.
#import dispatch

// Keep in sync with field::freeze::FreezeParams (16 bytes).
struct FreezeParams {
    voxels: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: FreezeParams;
// 1 = trainable, one u32 per voxel
@group(0) @binding(1) var<storage, read> trainable: array<u32>;
// layout of field::geometry_step::GeometryField: [density; V] then [normal xyz; V]
@group(0) @binding(2) var<storage, read_write> grads: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let v = flat_index(gid, groups);
    if (v >= params.voxels || trainable[v] != 0u) {
        return;
    }
    grads[v] = 0.0;
    let n = params.voxels + 3u * v;
    grads[n] = 0.0;
    grads[n + 1u] = 0.0;
    grads[n + 2u] = 0.0;
}
