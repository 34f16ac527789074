// One training step of the geometry (density + normal grids) for a batch of rays, fused per ray:
// forward march, the per-ray losses, and the backward pass by replaying the march (no per-sample
// storage; see ../shared notes: dL/dsigma_i = delta * g . (T_{i+1} c_i - C_after_i)).
// Gradients go to bind group 1 (shared/grad_atomics.wgsl). CPU twin: field::geometry_step.
//
// Field layout (GeometryField::device_values): field[v] = (raw density, raw normal xyz) of voxel
// v, one 16-byte load per trilinear corner (on lavapipe a quarter of the per-lane loads of four
// scalars). Grads alike, flat: grads[4 v + ch] (shared/grid.wgsl's geometry_element).
//
// Losses per ray (weights arrive already divided by their ray counts):
//   mask:       w_mask * (O - labelled)^2                       (every ray)
//   normal:     w_normal * (1 - cos(N, n_obs)), N = sum w_i (2 sigmoid(k_i) - 1)   (labelled rays with a normal)
//   background: w_background * sum_i sigma_i                   (rays no mask level labels)
//   consistency: w_consistency * (1 - cos(-g / |g|, n_obs)), g = sum w_i grad(sigma)(x_i)
//               (the paper's Eq. 2 as intended; labelled rays with a normal)
//   distortion: w_distortion * (sum_ij w_i w_j |s_i - s_j| + 1/3 sum_i w_i^2 ds), s = (t - t0) / voxel
//               (mip-NeRF 360's; every ray): pulls each ray's weights onto one thin surface, so
//               the masks cannot be met by a thick fog body behind it
// A per-sample quantity c_i composited as C = sum w_i c_i has dC/dsigma_k =
// ds (T_{k+1} c_k - sum_{i>k} w_i c_i); the distortion's dL/dw_i enters the same way.
#import dispatch
#import grid
#import ray
#import grad_atomics
#import occupancy
#import lattice
#import train_batch

// Keep in sync with field::geometry_step::RayLoss (24 bytes).
struct RayLoss {
    mask: f32,
    normal: f32,
    background: f32,
    consistency: f32,
    distortion: f32,
    opacity: f32,
}

@group(0) @binding(0) var<uniform> params: GeometryParams;
@group(0) @binding(1) var<storage, read> field: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> rays: array<TrainRay>;
@group(0) @binding(3) var<storage, read_write> losses: array<RayLoss>;
@group(0) @binding(4) var<storage, read> occupancy: array<u32>;
// The batch's live rays first (live_rays.wgsl), and each ray's first occupied lattice index.
@group(0) @binding(5) var<storage, read> order: array<u32>;
@group(0) @binding(6) var<storage, read> first: array<u32>;

struct Sample {
    raw: f32,
    k: vec3<f32>,
    corners: Corners,
}

// The sample at p. Each corner's normal comes in the same load as its density; on a ray without
// an observed normal it is composited but never matters (its normal loss and gradient are 0).
fn sample_at(p: vec3<f32>) -> Sample {
    var s: Sample;
    s.corners = trilinear_corners(params.grid, p);
    s.raw = 0.0;
    s.k = vec3<f32>(0.0);
    for (var c = 0u; c < 8u; c++) {
        let v = s.corners.index[c];
        let w = s.corners.weight[c];
        let x = field[v];
        s.raw += w * x.x;
        s.k += w * x.yzw;
    }
    return s;
}

// Gradient of the raw density (1/m) from the same 8 corners as `sample_at` and their weight
// gradients `d` (trilinear_weight_gradients at the sample).
fn raw_gradient(d: array<vec3<f32>, 8>, corners: Corners) -> vec3<f32> {
    var grad = vec3<f32>(0.0);
    for (var c = 0u; c < 8u; c++) {
        grad += d[c] * field[corners.index[c]].x;
    }
    return grad;
}

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

fn sigmoid3(x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(sigmoid(x.x), sigmoid(x.y), sigmoid(x.z));
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let invocation = flat_index(gid, groups);
    if (invocation >= params.n_rays) {
        return;
    }
    let i = order[invocation];
    let ray = rays[i];
    let g = params.grid;
    var walk = ray_lattice(g, ray.origin, ray.dir, ray.t_min, ray.t_max, params.step, params.max_samples);
    let t0 = walk.t0;
    let interval = params.step / g.voxel_size;
    let labelled = ray.labelled > 0.5;
    let has_normal = labelled && dot(ray.normal, ray.normal) > 0.5;
    let consistent = has_normal && params.w_consistency > 0.0;

    // Forward over the occupied samples of the ray's lattice (the replay walks the same ones).
    var transmittance = 1.0;
    var opacity = 0.0;
    var normal = vec3<f32>(0.0);
    var sigma_sum = 0.0;
    var density_grad = vec3<f32>(0.0); // g of the consistency term
    // Distortion: running sum_j<i w_j and sum_j<i w_j s_j, half the pair sum, sum w_i^2.
    var dist_w = 0.0;
    var dist_ws = 0.0;
    var dist_pairs = 0.0;
    var dist_sq = 0.0;
    var k = first[i]; // = next_occupied(walk, params.occ, g, 0u)
    while (k < walk.count) {
        let p = lattice_point(walk, k);
        let s = sample_at(p);
        let sigma = softplus(s.raw + params.shift);
        let alpha = 1.0 - exp(-sigma * interval);
        let w = transmittance * alpha;
        opacity += w;
        normal += w * (2.0 * sigmoid3(s.k) - 1.0);
        sigma_sum += sigma;
        let s_i = (lattice_t(walk, k) - t0) / g.voxel_size; // this sample's t, from the entry
        dist_pairs += w * (s_i * dist_w - dist_ws);
        dist_w += w;
        dist_ws += w * s_i;
        dist_sq += w * w;
        if (consistent) {
            let grad_raw = raw_gradient(trilinear_weight_gradients(g, p), s.corners);
            density_grad += w * sigmoid(s.raw + params.shift) * grad_raw;
        }
        transmittance *= 1.0 - alpha;
        if (transmittance < params.t_stop) {
            walk.count = k + 1u; // early termination: the replay ends here too
            break;
        }
        k = next_occupied(walk, params.occ, g, k + 1u);
    }

    // Losses and their gradients with respect to the ray's outputs.
    let err = opacity - ray.labelled;
    let v_opacity = 2.0 * params.w_mask * err;
    var v_normal = vec3<f32>(0.0);
    var normal_loss = 0.0;
    if (has_normal) {
        let len = max(length(normal), 1e-8);
        let cos_n = dot(normal, ray.normal) / len;
        normal_loss = params.w_normal * (1.0 - cos_n);
        v_normal = -params.w_normal * (ray.normal / len - cos_n * normal / (len * len));
    }
    // Consistency: loss = w (1 + g.n / |g|), so v_g = w (n - cos_g g / |g|) / |g|.
    var v_grad = vec3<f32>(0.0);
    var consistency_loss = 0.0;
    if (consistent) {
        let len = max(length(density_grad), 1e-8);
        let cos_g = dot(density_grad, ray.normal) / len;
        consistency_loss = params.w_consistency * (1.0 + cos_g);
        v_grad = params.w_consistency * (ray.normal - cos_g * density_grad / len) / len;
    }
    // Distortion: L = w (2 pairs + sq ds / 3); its dL/dw summed against w, for the suffixes.
    let w_d = params.w_distortion;
    let distortion_loss = w_d * (2.0 * dist_pairs + dist_sq * interval / 3.0);
    let dist_g_total = w_d * (4.0 * dist_pairs + 2.0 * dist_sq * interval / 3.0);
    let v_sigma_background = select(params.w_background, 0.0, labelled);
    losses[i] = RayLoss(
        params.w_mask * err * err,
        normal_loss,
        v_sigma_background * sigma_sum,
        consistency_loss,
        distortion_loss,
        opacity,
    );

    // Backward: replay the same samples, with prefix sums giving what lies behind each one.
    transmittance = 1.0;
    var opacity_before = 0.0;
    var normal_before = vec3<f32>(0.0);
    var grad_before = vec3<f32>(0.0);
    var w_before = 0.0;      // distortion: sum_j<k w_j, sum_j<k w_j s_j, sum_i<=k w_i g_i
    var ws_before = 0.0;
    var g_before = 0.0;
    k = first[i];
    while (k < walk.count) {
        let p = lattice_point(walk, k);
        let s = sample_at(p);
        let sigma = softplus(s.raw + params.shift);
        let alpha = 1.0 - exp(-sigma * interval);
        let w = transmittance * alpha;
        let sg = sigmoid3(s.k);
        let nrm = 2.0 * sg - 1.0;
        opacity_before += w;
        normal_before += w * nrm;
        let t_next = transmittance * (1.0 - alpha);
        var v_sigma = interval * (v_opacity * (t_next - (opacity - opacity_before))
            + params.normal_to_density * dot(v_normal, t_next * nrm - (normal - normal_before)))
            + v_sigma_background;
        if (w_d > 0.0) {
            // dL/dw_k = w_d (2 sum_j w_j |s_k - s_j| + 2/3 w_k ds)
            let s_k = (lattice_t(walk, k) - t0) / g.voxel_size;
            let abs_sum = s_k * (2.0 * w_before - opacity) + dist_ws - 2.0 * ws_before;
            let g_k = w_d * (2.0 * abs_sum + 2.0 * w * interval / 3.0);
            g_before += w * g_k;
            v_sigma += interval * (t_next * g_k - (dist_g_total - g_before));
            w_before += w;
            ws_before += w * s_k;
        }
        let d_sigma = sigmoid(s.raw + params.shift); // softplus'
        // Consistency: c_i = softplus'(raw) grad(raw) composited like the normal; c_i also
        // depends on the corners directly, through softplus'' and the weight gradients.
        var v_raw_direct = 0.0;
        var d_weights: array<vec3<f32>, 8>;
        if (consistent) {
            d_weights = trilinear_weight_gradients(g, p);
            let grad_raw = raw_gradient(d_weights, s.corners);
            let c_i = d_sigma * grad_raw;
            grad_before += w * c_i;
            v_sigma += interval * dot(v_grad, t_next * c_i - (density_grad - grad_before));
            v_raw_direct = w * d_sigma * (1.0 - d_sigma) * dot(v_grad, grad_raw);
        }
        let v_raw = v_sigma * d_sigma + v_raw_direct;
        let v_k = w * v_normal * 2.0 * sg * (1.0 - sg);
        for (var c = 0u; c < 8u; c++) {
            let v = s.corners.index[c];
            let cw = s.corners.weight[c];
            var v_corner = cw * v_raw;
            if (consistent) {
                v_corner += w * d_sigma * dot(v_grad, d_weights[c]);
            }
            grad_add(geometry_element(v, 0u), v_corner);
            if (any(v_k != vec3<f32>(0.0))) {
                grad_add(geometry_element(v, 1u), cw * v_k.x);
                grad_add(geometry_element(v, 2u), cw * v_k.y);
                grad_add(geometry_element(v, 3u), cw * v_k.z);
            }
        }
        transmittance = t_next;
        k = next_occupied(walk, params.occ, g, k + 1u);
    }
}
