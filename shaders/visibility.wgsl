// Visibility field (paper Eq. 3): every training ray marches the density and, at each sample,
// raises the visibility of the nearest voxel to T, the transmittance before the sample (the
// paper's T * sigma with sigma thresholded: the field is kept on object voxels only, see
// visibility/mod.rs). Max by atomicMax on the float bits (order-preserving for non-negative
// floats). One invocation per ray. CPU twin: visibility::visibility_cpu.
#import dispatch
#import grid
#import ray

// Keep in sync with visibility::VisibilityParams (64 bytes).
struct VisibilityParams {
    grid: GridParams,
    n_rays: u32,
    step: f32,           // metres between samples
    shift: f32,          // added to raw density before softplus
    t_stop: f32,         // stop once transmittance falls below this
    max_samples: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: VisibilityParams;
@group(0) @binding(1) var<storage, read> density: array<f32>;
@group(0) @binding(2) var<storage, read> rays: array<Ray>;
@group(0) @binding(3) var<storage, read_write> visibility: array<atomic<u32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    if (i >= params.n_rays) {
        return;
    }
    let ray = rays[i];
    let g = params.grid;
    let span = clip_to_box(ray.origin, ray.dir, grid_min(g), grid_max(g));
    let t1 = min(span.y, ray.t_max);
    let interval = params.step / g.voxel_size;
    var transmittance = 1.0;
    var samples = 0u;
    var t = max(span.x, ray.t_min) + 0.5 * params.step;
    while (t < t1 && samples < params.max_samples) {
        let p = ray.origin + t * ray.dir;
        let corners = trilinear_corners(g, p);
        var raw = 0.0;
        for (var k = 0u; k < 8u; k++) {
            raw += corners.weight[k] * density[corners.index[k]];
        }
        let sigma = softplus(raw + params.shift);
        atomicMax(&visibility[nearest_voxel(g, p)], bitcast<u32>(transmittance));
        transmittance *= exp(-sigma * interval);
        samples += 1u;
        t += params.step;
        if (transmittance < params.t_stop) {
            break;
        }
    }
}
