// Trilinear splatting: scatter one value per point into the 8 surrounding voxels of a grid with
// float atomic adds (shared/grad_atomics.wgsl, bind group 1): how every backward kernel
// accumulates a gradient into a grid. CPU twin: field::splat::splat_cpu.
#import dispatch
#import grid
#import grad_atomics

// Keep in sync with field::splat::SplatParams (48 bytes).
struct SplatParams {
    grid: GridParams,
    n_points: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Keep in sync with field::splat::SplatPoint (16 bytes).
struct SplatPoint {
    position: vec3<f32>,
    value: f32,
}

@group(0) @binding(0) var<uniform> params: SplatParams;
@group(0) @binding(1) var<storage, read> points: array<SplatPoint>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    if (i >= params.n_points) {
        return;
    }
    let p = points[i];
    let corners = trilinear_corners(params.grid, p.position);
    for (var k = 0u; k < 8u; k++) {
        grad_add(corners.index[k], corners.weight[k] * p.value);
    }
}
