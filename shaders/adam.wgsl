// Masked Adam on the geometry field (DVGO's masked Adam), with selective finetuning's freeze
// and the gradient's clear folded in: a voxel's four parameters (density, three raw normal
// channels; one vec4) have their gradient read and reset to zero; a voxel that is not
// trainable, or a parameter whose gradient is exactly zero this step, keeps value and moments.
// One workgroup per active cell of the cell list (active_cells.wgsl, indirect dispatch): every
// voxel a gradient can reach lies in one, so the result equals a sweep over the whole grid and
// the gradient buffer is all zeros again afterwards (under selective finetuning, only in the
// listed cells: the others hold no trainable voxel, and their gradient is never read).
// CPU twin: field::adam::adam_cpu.
#import dispatch
#import grid
#import occupancy
#import adam

// Keep in sync with field::adam::AdamParams (112 bytes).
struct AdamParams {
    grid: GridParams,
    occ: OccupancyParams,
    density: AdamStep,
    normal: AdamStep,
}

@group(0) @binding(0) var<uniform> params: AdamParams;
// One vec4 per voxel (density, normal xyz: GeometryField::device_values), each array alike.
@group(0) @binding(1) var<storage, read_write> values: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> grads: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> m1: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> m2: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> lists: array<u32>;     // the active cells at `cells`
@group(0) @binding(6) var<storage, read> args: array<u32>;      // args[4]: their number
@group(0) @binding(7) var<storage, read> trainable: array<u32>; // one per voxel, 0 = frozen

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let n = flat_workgroup(wid, groups);
    if (n >= args[4]) {
        return;
    }
    let o = params.occ;
    let c = unpack_cell(lists[o.dims.x * o.dims.y * o.dims.z + n]);
    let g = params.grid;
    let d = g.dims;
    let per_cell = 1u << (3u * o.cell_shift);
    for (var l = lid; l < per_cell; l += WORKGROUP_SIZE) {
        let p = cell_voxel(o, c, l);
        if (any(p >= d)) {
            continue;
        }
        let v = voxel_index(g, p.x, p.y, p.z);
        let frozen = trainable[v] == 0u;
        // the four parameters at once; a zero gradient keeps its value and moments
        let grad = grads[v];
        let live = grad != vec4<f32>(0.0);
        if (!any(live)) {
            continue;
        }
        grads[v] = vec4<f32>(0.0);
        if (frozen) {
            continue;
        }
        let old1 = m1[v];
        let old2 = m2[v];
        let u = adam_update4(grad, old1, old2, params.density, params.normal);
        m1[v] = select(old1, u.m1, live);
        m2[v] = select(old2, u.m2, live);
        values[v] -= select(vec4<f32>(0.0), u.step, live);
    }
}
