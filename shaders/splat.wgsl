// Trilinear splatting: scatter one value per point into the 8 surrounding voxels of a grid with
// float atomic adds. This is how every backward kernel accumulates a gradient into a grid.
// Native atomic<f32> where the device has it; otherwise a compare-exchange loop on the f32 bits
// held in atomic<u32> (exact, slower under contention). CPU twin: field::splat::splat_cpu.
#import grid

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
#ifdef NATIVE_F32_ATOMIC
@group(0) @binding(2) var<storage, read_write> grid: array<atomic<f32>>;

fn grid_add(i: u32, v: f32) {
    atomicAdd(&grid[i], v);
}
#else
@group(0) @binding(2) var<storage, read_write> grid: array<atomic<u32>>;

fn grid_add(i: u32, v: f32) {
    var old = atomicLoad(&grid[i]);
    loop {
        let swap = atomicCompareExchangeWeak(&grid[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if (swap.exchanged) {
            break;
        }
        old = swap.old_value;
    }
}
#endif

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = gid.x + gid.y * groups.x * WORKGROUP_SIZE;
    if (i >= params.n_points) {
        return;
    }
    let p = points[i];
    let corners = trilinear_corners(params.grid, p.position);
    for (var k = 0u; k < 8u; k++) {
        grid_add(corners.index[k], corners.weight[k] * p.value);
    }
}
