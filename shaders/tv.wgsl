// Total-variation regulariser: adds the gradient of
//   L = weight / V * sum_voxels sum_axes sum_channels (x[v + e] - x[v])^2
// over one grid (channels interleaved, starting at `offset` in the parameter buffer) to the
// gradient buffer (bind group 1), for the voxels of occupied cells only: empty space is
// uniform and never sampled, and skipping it makes the pass as sparse as the scene.
// One invocation per voxel; CPU twin: field::tv::tv_grad_cpu.
#import dispatch
#import grad_atomics
#import grid
#import occupancy

// Keep in sync with field::tv::TvParams (48 bytes).
struct TvParams {
    dims: vec3<u32>,
    offset: u32,
    occ: OccupancyParams,
    channels: u32,
    weight: f32,         // already divided by the voxel count
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: TvParams;
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read> occupancy: array<u32>;

fn at(v: u32, c: u32) -> f32 {
    return values[params.offset + v * params.channels + c];
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let v = flat_index(gid, groups);
    let d = params.dims;
    if (v >= d.x * d.y * d.z) {
        return;
    }
    let p = vec3<u32>(v % d.x, (v / d.x) % d.y, v / (d.x * d.y));
    if (occupancy[occupancy_cell_of_voxel(params.occ, p)] == 0u) {
        return;
    }
    let stride = vec3<u32>(1u, d.x, d.x * d.y);
    for (var c = 0u; c < params.channels; c++) {
        let x = at(v, c);
        var g = 0.0;
        for (var a = 0u; a < 3u; a++) {
            if (p[a] > 0u) {
                g += x - at(v - stride[a], c);
            }
            if (p[a] + 1u < d[a]) {
                g -= at(v + stride[a], c) - x;
            }
        }
        if (g != 0.0) {
            grad_add(params.offset + v * params.channels + c, 2.0 * params.weight * g);
        }
    }
}
