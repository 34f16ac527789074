// Rebuilds the occupancy grid from the density (field[density_stride * v]: a density grid, or
// the training kernels' geometry field), one invocation per cell.
// CPU twin: field::occupancy::occupancy_cpu.
#import dispatch
#import grid
#import ray
#import occupancy

// Keep in sync with field::occupancy::OccupancyBuildParams (64 bytes).
struct OccupancyBuildParams {
    grid: GridParams,
    occ: OccupancyParams,
    shift: f32,
    interval: f32,       // step / voxel size
    threshold: f32,      // alpha below which a voxel is empty
    density_stride: u32, // floats from one voxel's density to the next
}

@group(0) @binding(0) var<uniform> params: OccupancyBuildParams;
@group(0) @binding(1) var<storage, read> field: array<f32>;
@group(0) @binding(2) var<storage, read_write> occupancy: array<u32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    let o = params.occ;
    if (i >= o.dims.x * o.dims.y * o.dims.z) {
        return;
    }
    let c = vec3<u32>(i % o.dims.x, (i / o.dims.x) % o.dims.y, i / (o.dims.x * o.dims.y));
    let g = params.grid;
    let cell = 1u << o.cell_shift;
    let lo = max(vec3<i32>(c * cell) - vec3<i32>(1), vec3<i32>(0));
    let hi = min(vec3<i32>((c + vec3<u32>(1u)) * cell) + vec3<i32>(1), vec3<i32>(g.dims) - vec3<i32>(1));
    var raw = -3.0e38;
    for (var z = lo.z; z <= hi.z; z++) {
        for (var y = lo.y; y <= hi.y; y++) {
            for (var x = lo.x; x <= hi.x; x++) {
                raw = max(raw, field[voxel_index(g, u32(x), u32(y), u32(z)) * params.density_stride]);
            }
        }
    }
    let alpha = 1.0 - exp(-softplus(raw + params.shift) * params.interval);
    occupancy[i] = select(0u, 1u, alpha >= params.threshold);
}
