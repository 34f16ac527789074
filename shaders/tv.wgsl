// Total-variation regulariser of the geometry field: adds the gradient of
//   L = weight / V * sum_voxels sum_axes sum_channels (x[v + e] - x[v])^2
// over its four channels (density and the three raw normal channels, one vec4 per voxel in the
// training kernels' layout) to the gradient of the voxels of occupied cells only: empty space is
// uniform and never sampled.
// One workgroup per occupied cell of the cell list (active_cells.wgsl, indirect dispatch); each
// invocation owns its voxels' gradient entries, so plain adds suffice. Runs after the geometry
// step and before Adam. CPU twin: field::tv::tv_grad_cpu.
#import dispatch
#import grid
#import occupancy

// Keep in sync with field::tv::TvParams (64 bytes).
struct TvParams {
    grid: GridParams,
    occ: OccupancyParams,
    weight: f32,         // already divided by the voxel count
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: TvParams;
@group(0) @binding(1) var<storage, read> values: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> lists: array<u32>;     // the occupied cells first
@group(0) @binding(3) var<storage, read> args: array<u32>;      // args[0]: their number
// the same layout (GeometryField::device_values): voxel v's four gradients at grads[v]
@group(0) @binding(4) var<storage, read_write> grads: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let n = flat_workgroup(wid, groups);
    if (n >= args[0]) {
        return;
    }
    let c = unpack_cell(lists[n]);
    let g = params.grid;
    let d = g.dims;
    let stride = vec3<u32>(1u, d.x, d.x * d.y);
    let per_cell = 1u << (3u * params.occ.cell_shift);
    for (var l = lid; l < per_cell; l += WORKGROUP_SIZE) {
        let p = cell_voxel(params.occ, c, l);
        if (any(p >= d)) {
            continue;
        }
        let v = voxel_index(g, p.x, p.y, p.z);
        // the four channels at once: the same sums per channel as one at a time
        let x = values[v];
        var t = vec4<f32>(0.0);
        for (var a = 0u; a < 3u; a++) {
            if (p[a] > 0u) {
                t += x - values[v - stride[a]];
            }
            if (p[a] + 1u < d[a]) {
                t -= values[v + stride[a]] - x;
            }
        }
        if (any(t != vec4<f32>(0.0))) {
            // a channel whose t is 0 keeps its gradient: g + 0 is g
            grads[v] += select(vec4<f32>(0.0), 2.0 * params.weight * t, t != vec4<f32>(0.0));
        }
    }
}
