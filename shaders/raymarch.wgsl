// Ray marcher over a dense density grid: trilinear density, DVGO alpha, front-to-back
// compositing into opacity, expected depth, final transmittance and optional value channels,
// with early termination. One invocation per ray. CPU twin: field::raymarch::raymarch_cpu.
#import dispatch
#import grid
#import ray

// Keep in sync with field::raymarch::MarchParams (64 bytes).
struct MarchParams {
    grid: GridParams,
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
    samples: u32,        // samples taken before termination
    median_depth: f32,   // t where the opacity reaches 0.5 (linear within the sample), 0 if never
}

@group(0) @binding(0) var<uniform> params: MarchParams;
@group(0) @binding(1) var<storage, read> density: array<f32>;
@group(0) @binding(2) var<storage, read> values: array<f32>;   // channels per voxel, interleaved
@group(0) @binding(3) var<storage, read> rays: array<Ray>;
@group(0) @binding(4) var<storage, read_write> results: array<RayResult>;
@group(0) @binding(5) var<storage, read_write> ray_values: array<f32>; // channels per ray

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    if (i >= params.n_rays) {
        return;
    }
    let ray = rays[i];
    let g = params.grid;
    let span = clip_to_box(ray.origin, ray.dir, grid_min(g), grid_max(g));
    let t0 = max(span.x, ray.t_min);
    let t1 = min(span.y, ray.t_max);
    let interval = params.step / g.voxel_size;

    var acc: array<f32, MAX_RAY_CHANNELS>;
    var transmittance = 1.0;
    var opacity = 0.0;
    var depth = 0.0;
    var samples = 0u;
    var median_depth = 0.0;
    var t = t0 + 0.5 * params.step;
    while (t < t1 && samples < params.max_samples) {
        let corners = trilinear_corners(g, ray.origin + t * ray.dir);
        var raw = 0.0;
        for (var k = 0u; k < 8u; k++) {
            raw += corners.weight[k] * density[corners.index[k]];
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
            for (var k = 0u; k < 8u; k++) {
                v += corners.weight[k] * values[corners.index[k] * params.channels + c];
            }
            acc[c] += w * v;
        }
        transmittance *= 1.0 - alpha;
        samples += 1u;
        t += params.step;
        if (transmittance < params.t_stop) {
            break;
        }
    }
    results[i] = RayResult(opacity, depth, transmittance, samples, median_depth);
    for (var c = 0u; c < params.channels; c++) {
        ray_values[i * params.channels + c] = acc[c];
    }
}
