// One training step of the geometry (density + normal grids) for a batch of rays, fused per ray:
// forward march, the per-ray losses, and the backward pass by replaying the march (no per-sample
// storage; see ../shared notes: dL/dsigma_i = delta * g . (T_{i+1} c_i - C_after_i)).
// Gradients go to bind group 1 (shared/grad_atomics.wgsl). CPU twin: field::geometry_step.
//
// Field layout (keep in sync with field::geometry_step::GeometryField): V = voxel count;
// field[0..V) raw density, field[V + 3 v + j] raw normal channel j of voxel v. Grads alike.
//
// Losses per ray (weights arrive already divided by their ray counts):
//   mask:       w_mask * (O - labelled)^2                       (every ray)
//   normal:     w_normal * (1 - cos(N, n_obs)), N = sum w_i (2 sigmoid(k_i) - 1)   (labelled rays with a normal)
//   background: w_background * sum_i sigma_i                   (rays no mask level labels)
#import dispatch
#import grid
#import ray
#import grad_atomics
#import occupancy

// Keep in sync with field::geometry_step::GeometryParams (80 bytes).
struct GeometryParams {
    grid: GridParams,
    occ: OccupancyParams,
    n_rays: u32,
    step: f32,
    shift: f32,
    t_stop: f32,
    max_samples: u32,
    w_mask: f32,
    w_normal: f32,
    w_background: f32,
}

// Keep in sync with field::geometry_step::TrainRay (48 bytes).
struct TrainRay {
    origin: vec3<f32>,
    t_min: f32,
    dir: vec3<f32>,
    t_max: f32,
    normal: vec3<f32>,   // observed normal in the world frame, unit; zero = unknown
    labelled: f32,       // 1 where some mask level labels the pixel, 0 = background
}

// Keep in sync with field::geometry_step::RayLoss (16 bytes).
struct RayLoss {
    mask: f32,
    normal: f32,
    background: f32,
    opacity: f32,
}

@group(0) @binding(0) var<uniform> params: GeometryParams;
@group(0) @binding(1) var<storage, read> field: array<f32>;
@group(0) @binding(2) var<storage, read> rays: array<TrainRay>;
@group(0) @binding(3) var<storage, read_write> losses: array<RayLoss>;
@group(0) @binding(4) var<storage, read> occupancy: array<u32>;

fn occupied(p: vec3<f32>) -> bool {
    return occupancy[occupancy_cell(params.occ, params.grid, p)] != 0u;
}

struct Sample {
    raw: f32,
    k: vec3<f32>,
    corners: Corners,
}

fn voxel_total() -> u32 {
    let d = params.grid.dims;
    return d.x * d.y * d.z;
}

fn sample_at(p: vec3<f32>) -> Sample {
    let nv = voxel_total();
    var s: Sample;
    s.corners = trilinear_corners(params.grid, p);
    s.raw = 0.0;
    s.k = vec3<f32>(0.0);
    for (var c = 0u; c < 8u; c++) {
        let v = s.corners.index[c];
        let w = s.corners.weight[c];
        s.raw += w * field[v];
        s.k += w * vec3<f32>(field[nv + 3u * v], field[nv + 3u * v + 1u], field[nv + 3u * v + 2u]);
    }
    return s;
}

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

fn sigmoid3(x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(sigmoid(x.x), sigmoid(x.y), sigmoid(x.z));
}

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

    // Forward. Samples in empty occupancy cells are skipped (here and in the replay).
    var transmittance = 1.0;
    var opacity = 0.0;
    var normal = vec3<f32>(0.0);
    var sigma_sum = 0.0;
    var n = 0u;
    var t = t0 + 0.5 * params.step;
    while (t < t1 && n < params.max_samples) {
        let p = ray.origin + t * ray.dir;
        n += 1u;
        t += params.step;
        if (!occupied(p)) {
            continue;
        }
        let s = sample_at(p);
        let sigma = softplus(s.raw + params.shift);
        let alpha = 1.0 - exp(-sigma * interval);
        let w = transmittance * alpha;
        opacity += w;
        normal += w * (2.0 * sigmoid3(s.k) - 1.0);
        sigma_sum += sigma;
        transmittance *= 1.0 - alpha;
        if (transmittance < params.t_stop) {
            break;
        }
    }

    // Losses and their gradients with respect to the ray's outputs.
    let labelled = ray.labelled > 0.5;
    let err = opacity - ray.labelled;
    let v_opacity = 2.0 * params.w_mask * err;
    var v_normal = vec3<f32>(0.0);
    var normal_loss = 0.0;
    if (labelled && dot(ray.normal, ray.normal) > 0.5) {
        let len = max(length(normal), 1e-8);
        let cos_n = dot(normal, ray.normal) / len;
        normal_loss = params.w_normal * (1.0 - cos_n);
        v_normal = -params.w_normal * (ray.normal / len - cos_n * normal / (len * len));
    }
    let v_sigma_background = select(params.w_background, 0.0, labelled);
    losses[i] = RayLoss(params.w_mask * err * err, normal_loss, v_sigma_background * sigma_sum, opacity);

    // Backward: replay the same samples, with prefix sums giving what lies behind each one.
    let nv = voxel_total();
    transmittance = 1.0;
    var opacity_before = 0.0;
    var normal_before = vec3<f32>(0.0);
    t = t0 + 0.5 * params.step;
    for (var j = 0u; j < n; j++) {
        let p = ray.origin + t * ray.dir;
        t += params.step;
        if (!occupied(p)) {
            continue;
        }
        let s = sample_at(p);
        let sigma = softplus(s.raw + params.shift);
        let alpha = 1.0 - exp(-sigma * interval);
        let w = transmittance * alpha;
        let sg = sigmoid3(s.k);
        let nrm = 2.0 * sg - 1.0;
        opacity_before += w;
        normal_before += w * nrm;
        let t_next = transmittance * (1.0 - alpha);
        let v_sigma = interval * (v_opacity * (t_next - (opacity - opacity_before))
            + dot(v_normal, t_next * nrm - (normal - normal_before))) + v_sigma_background;
        let v_raw = v_sigma * sigmoid(s.raw + params.shift);
        let v_k = w * v_normal * 2.0 * sg * (1.0 - sg);
        for (var c = 0u; c < 8u; c++) {
            let v = s.corners.index[c];
            let cw = s.corners.weight[c];
            grad_add(v, cw * v_raw);
            if (any(v_k != vec3<f32>(0.0))) {
                grad_add(nv + 3u * v, cw * v_k.x);
                grad_add(nv + 3u * v + 1u, cw * v_k.y);
                grad_add(nv + 3u * v + 2u, cw * v_k.z);
            }
        }
        transmittance = t_next;
    }
}
