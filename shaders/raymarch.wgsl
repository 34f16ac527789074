// Ray marcher over a dense density grid: trilinear density, DVGO alpha, front-to-back
// compositing into opacity, expected depth, final transmittance and optional value channels,
// with early termination. One invocation per ray. Samples in occupancy cells whose alpha is
// below the march's skip threshold (occupancy.wgsl, built from the same density) are jumped
// over along the ray's lattice (shared/lattice.wgsl); the others are the samples of a dense
// march. CPU twin: field::raymarch::raymarch_cpu.
#import dispatch
#import grid
#import ray
#import occupancy
#import lattice

// Keep in sync with field::raymarch::MarchParams (80 bytes).
struct MarchParams {
    grid: GridParams,
    occ: OccupancyParams,
    n_rays: u32,
    channels: u32,       // value channels composited per ray (0..=MAX_RAY_CHANNELS)
    step: f32,           // metres between samples
    shift: f32,          // added to raw density before softplus
    t_stop: f32,         // stop once transmittance falls below this
    max_samples: u32,
    _pad0: u32,
    _pad1: u32,
}

// Keep in sync with field::raymarch::RayResult (20 bytes).
struct RayResult {
    opacity: f32,        // sum of weights
    depth: f32,          // sum of weight * t (metres, not normalised by opacity)
    transmittance: f32,  // left after the last sample
    samples: u32,        // lattice positions up to termination (skipped ones included)
    median_depth: f32,   // t where the opacity reaches 0.5 (linear within the sample), 0 if never
}

@group(0) @binding(0) var<uniform> params: MarchParams;
@group(0) @binding(1) var<storage, read> density: array<f32>;
@group(0) @binding(2) var<storage, read> values: array<f32>;   // channels per voxel, interleaved
@group(0) @binding(3) var<storage, read> rays: array<Ray>;
@group(0) @binding(4) var<storage, read_write> results: array<RayResult>;
@group(0) @binding(5) var<storage, read_write> ray_values: array<f32>; // channels per ray
@group(0) @binding(6) var<storage, read> occupancy: array<u32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    if (i >= params.n_rays) {
        return;
    }
    let ray = rays[i];
    let g = params.grid;
    let walk = ray_lattice(g, ray.origin, ray.dir, ray.t_min, ray.t_max, params.step, params.max_samples);
    let interval = params.step / g.voxel_size;

    var acc: array<f32, MAX_RAY_CHANNELS>;
    var transmittance = 1.0;
    var opacity = 0.0;
    var depth = 0.0;
    var samples = walk.count;
    var median_depth = 0.0;
    var k = next_occupied(walk, params.occ, g, 0u);
    while (k < walk.count) {
        let t = lattice_t(walk, k);
        let corners = trilinear_corners(g, lattice_point(walk, k));
        var raw = 0.0;
        for (var j = 0u; j < 8u; j++) {
            raw += corners.weight[j] * density[corners.index[j]];
        }
        let alpha = 1.0 - exp(-softplus(raw + params.shift) * interval);
        let w = transmittance * alpha;
        if (opacity < 0.5 && opacity + w >= 0.5) {
            median_depth = t + params.step * ((0.5 - opacity) / w - 0.5);
        }
        opacity += w;
        depth += w * t;
        for (var c = 0u; c < params.channels; c++) {
            var v = 0.0;
            for (var j = 0u; j < 8u; j++) {
                v += corners.weight[j] * values[corners.index[j] * params.channels + c];
            }
            acc[c] += w * v;
        }
        transmittance *= 1.0 - alpha;
        if (transmittance < params.t_stop) {
            samples = k + 1u;
            break;
        }
        k = next_occupied(walk, params.occ, g, k + 1u);
    }
    results[i] = RayResult(opacity, depth, transmittance, samples, median_depth);
    for (var c = 0u; c < params.channels; c++) {
        ray_values[i * params.channels + c] = acc[c];
    }
}
