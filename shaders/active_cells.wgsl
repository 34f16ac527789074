// Lists the occupancy cells the sparse optimiser passes visit, after each occupancy rebuild:
// the occupied cells (total variation's domain) and the active ones, occupied or next to an
// occupied cell (a sample's trilinear corners reach one voxel past its cell, so every voxel
// that can receive a gradient lies in an active cell). Cells are appended in any order, packed
// as x | y << 10 | z << 20; `args` gets each list's length and its indirect dispatch size (one
// workgroup per cell, folded into 2D past MAX_WORKGROUPS_PER_DIM). `args` is cleared before.
// Under selective finetuning only cells that hold a trainable voxel are listed: total variation
// and Adam would change nothing in the others (every cell of a fit holds one).
// One invocation per cell. CPU twin: field::active_cells::active_cells_cpu.
#import dispatch
#import grid
#import occupancy

@group(0) @binding(0) var<uniform> occ: OccupancyParams;
@group(0) @binding(1) var<storage, read> occupancy: array<u32>;
// [occupied cells; cell count] then [active cells; cell count]
@group(0) @binding(2) var<storage, read_write> lists: array<u32>;
// per list: (length, workgroups x, y, z)
@group(0) @binding(3) var<storage, read_write> args: array<atomic<u32>, 8>;
// per cell, CELL_HOLDS_TRAINABLE and CELL_NEAR_TRAINABLE (field::active_cells::trainable_cells)
@group(0) @binding(4) var<storage, read> trainable_cells: array<u32>;

fn append(list: u32, cell: u32) {
    let at = list * 4u;
    let n = atomicAdd(&args[at], 1u) + 1u;
    lists[list * occ.dims.x * occ.dims.y * occ.dims.z + n - 1u] = cell;
    // every size is monotone in n, so the largest n (the final length) sets it
    atomicMax(&args[at + 1u], min(n, MAX_WORKGROUPS_PER_DIM));
    atomicMax(&args[at + 2u], (n + MAX_WORKGROUPS_PER_DIM - 1u) / MAX_WORKGROUPS_PER_DIM);
    atomicMax(&args[at + 3u], 1u);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    let d = occ.dims;
    if (i >= d.x * d.y * d.z || (trainable_cells[i] & CELL_HOLDS_TRAINABLE) == 0u) {
        return;
    }
    let c = vec3<u32>(i % d.x, (i / d.x) % d.y, i / (d.x * d.y));
    let packed = pack_cell(c);
    if (occupancy[i] != 0u) {
        append(0u, packed);
    }
    let lo = vec3<i32>(c) - vec3<i32>(1);
    var near = false;
    for (var z = 0; z < 3; z++) {
        for (var y = 0; y < 3; y++) {
            for (var x = 0; x < 3; x++) {
                let n = lo + vec3<i32>(x, y, z);
                if (all(n >= vec3<i32>(0)) && all(n < vec3<i32>(d))) {
                    near = near || occupancy[occupancy_cell_index(occ, vec3<u32>(n))] != 0u;
                }
            }
        }
    }
    if (near) {
        append(1u, packed);
    }
}
