// Total-variation regulariser of the geometry field: adds the gradient of
//   L = weight / V * sum_voxels sum_axes sum_channels (x[v + e] - x[v])^2
// over its four channels (density, and the three raw normal channels in their own grid) to the
// gradient of the voxels of occupied cells only: empty space is uniform and never sampled.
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
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read> lists: array<u32>;     // the occupied cells first
@group(0) @binding(3) var<storage, read> args: array<u32>;      // args[0]: their number
// layout of field::geometry_step::GeometryField: [density; V] then [normal xyz; V]
@group(0) @binding(4) var<storage, read_write> grads: array<f32>;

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
    let voxels = d.x * d.y * d.z;
    let stride = vec3<u32>(1u, d.x, d.x * d.y);
    let per_cell = 1u << (3u * params.occ.cell_shift);
    for (var l = lid; l < per_cell; l += WORKGROUP_SIZE) {
        let p = cell_voxel(params.occ, c, l);
        if (any(p >= d)) {
            continue;
        }
        let v = voxel_index(g, p.x, p.y, p.z);
        for (var ch = 0u; ch < 4u; ch++) {
            let x = values[geometry_element(v, ch, voxels)];
            var t = 0.0;
            for (var a = 0u; a < 3u; a++) {
                if (p[a] > 0u) {
                    t += x - values[geometry_element(v - stride[a], ch, voxels)];
                }
                if (p[a] + 1u < d[a]) {
                    t -= values[geometry_element(v + stride[a], ch, voxels)] - x;
                }
            }
            if (t != 0.0) {
                let i = geometry_element(v, ch, voxels);
                grads[i] += 2.0 * params.weight * t;
            }
        }
    }
}
