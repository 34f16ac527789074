// Visibility field (paper Eq. 3): every training ray marches the density and, at each sample,
// raises the visibility of the nearest voxel to T, the transmittance before the sample (the
// paper's T * sigma with sigma thresholded: the field is kept on object voxels only, see
// visibility/mod.rs). Max by atomicMax on the float bits (order-preserving for non-negative
// floats). One invocation per ray. Samples in occupancy cells below the skip threshold
// (occupancy.wgsl, from the same density) are jumped over along the ray's lattice: their
// nearest voxels are not object voxels, so only the transmittance they would take (under the
// threshold each) is left out. CPU twin: visibility::visibility_cpu.
#import dispatch
#import grid
#import ray
#import occupancy
#import lattice

// Keep in sync with visibility::VisibilityParams (80 bytes).
struct VisibilityParams {
    grid: GridParams,
    occ: OccupancyParams,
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
@group(0) @binding(4) var<storage, read> occupancy: array<u32>;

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
    var transmittance = 1.0;
    var k = next_occupied(walk, params.occ, g, 0u);
    while (k < walk.count) {
        let p = lattice_point(walk, k);
        let corners = trilinear_corners(g, p);
        var raw = 0.0;
        for (var j = 0u; j < 8u; j++) {
            raw += corners.weight[j] * density[corners.index[j]];
        }
        let sigma = softplus(raw + params.shift);
        atomicMax(&visibility[nearest_voxel(g, p)], bitcast<u32>(transmittance));
        transmittance *= exp(-sigma * interval);
        if (transmittance < params.t_stop) {
            break;
        }
        k = next_occupied(walk, params.occ, g, k + 1u);
    }
}
