// One contrastive training step of the three feature fields, fused per ray pair: both rays are
// marched through the (fixed) density, their features composited (F = sum w_i f(x_i)), the
// pair loss taken, and its gradient splatted back by replaying both marches. Features do not
// change the density (as Contrastive Lift and GARField). CPU twin: field::feature_step.
//
// Each ray's density is marched once over its occupied samples (shared/lattice.wgsl) to find
// its band: the samples from the first to the last of weight >= MIN_FEATURE_WEIGHT, and the
// transmittance where it starts. Compositing and splatting walk only the band, so the feature
// work touches the few samples that carry weight, and every sample outside it has weight
// below the threshold and adds nothing by construction (the same sums as a full march).
// Inside the band a voxel's weight is summed over the consecutive samples it is a corner of
// (`Pending`), and its features read or its gradient added once per such run.
//
// Feature layout (keep in sync with field::feature_step::FeatureField): voxel v, level l,
// channel c at element (v * LEVELS + l) * dim + c of an array split across MAX_SPLIT_BINDINGS
// bindings of `chunk_len` elements (gpu::split). Grads alike (bind group 1).
//
// Pair loss (GARField's): positive pairs weight * |F_a - F_b|, negative pairs
// weight * max(0, margin - |F_a - F_b|); weight arrives divided by the number of pairs.
#import dispatch
#import grid
#import ray
#import grad_atomics_split
#import occupancy
#import lattice
#import corner_runs

// Keep in sync with field::feature_step::FeatureParams (96 bytes).
struct FeatureParams {
    grid: GridParams,
    occ: OccupancyParams,
    n_pairs: u32,
    dim: u32,           // = FEATURE_DIM
    step: f32,
    shift: f32,
    t_stop: f32,
    max_samples: u32,
    margin: f32,
    weight: f32,
    chunk_len: u32,      // feature (and gradient) elements per binding
    density_stride: u32, // floats from one voxel's density to the next (1, or 4: the training field)
    _pad1: u32,
    _pad2: u32,
}

// Keep in sync with field::feature_step::FeaturePair (64 bytes).
struct FeaturePair {
    origin_a: vec3<f32>,
    level: u32,
    dir_a: vec3<f32>,
    positive: u32,       // 1: both pixels carry the same mask label in their view
    origin_b: vec3<f32>,
    _pad0: u32,
    dir_b: vec3<f32>,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: FeatureParams;
@group(0) @binding(1) var<storage, read> density: array<f32>;   // density[density_stride * v]
#ifdef VEC4_CHANNELS
// One binding and FEATURE_DIM a multiple of 4: one load per 4 channels.
@group(0) @binding(2) var<storage, read> features0: array<vec4<f32>>;
#else
@group(0) @binding(2) var<storage, read> features0: array<f32>;
#endif
@group(0) @binding(3) var<storage, read> pairs: array<FeaturePair>;
@group(0) @binding(4) var<storage, read> occupancy: array<u32>;
@group(0) @binding(5) var<storage, read_write> losses: array<f32>;
// 1 for every voxel that received a gradient this step (read and reset by adam_blocks.wgsl);
// TOUCHED_FROZEN for a voxel finetuning keeps (never listed, so never changed).
@group(0) @binding(6) var<storage, read_write> touched: array<atomic<u32>>;
// The touched voxels in the order they were first touched, and (length, workgroups x, y, z) of
// the feature Adam's indirect dispatch over them; the args are cleared before each step.
@group(0) @binding(7) var<storage, read_write> touched_list: array<u32>;
@group(0) @binding(8) var<storage, read_write> touched_args: array<atomic<u32>, 4>;

// Channels per level, set when the pipeline is built (field::feature_step::FeatureStep), so
// that the channel loops unroll and a Feature stays in registers. Equals params.dim.
override FEATURE_DIM: u32;

alias Feature = array<f32, MAX_FEATURE_DIM>;

fn feature_index(v: u32, level: u32, c: u32) -> u32 {
    return (v * LEVELS + level) * FEATURE_DIM + c;
}

#ifdef SINGLE_BINDING
// (binding, index in it) of channel 0 of voxel v at `level`.
fn feature_slot(v: u32, level: u32) -> vec2<u32> {
    return vec2<u32>(0u, feature_index(v, level, 0u));
}

#ifndef VEC4_CHANNELS
fn feature_load(slot: vec2<u32>, c: u32) -> f32 {
    return features0[slot.y + c];
}
#endif

#else
@group(0) @binding(9) var<storage, read> features1: array<f32>;
@group(0) @binding(10) var<storage, read> features2: array<f32>;
@group(0) @binding(11) var<storage, read> features3: array<f32>;

// (binding, index in it) of channel 0 of voxel v at `level`: one division per corner, not
// per channel, since a voxel never straddles two bindings.
fn feature_slot(v: u32, level: u32) -> vec2<u32> {
    let i = feature_index(v, level, 0u);
    let chunk = i / params.chunk_len;
    return vec2<u32>(chunk, i - chunk * params.chunk_len);
}

fn feature_load(slot: vec2<u32>, c: u32) -> f32 {
    let j = slot.y + c;
    switch (slot.x) {
        case 0u: { return features0[j]; }
        case 1u: { return features1[j]; }
        case 2u: { return features2[j]; }
        default: { return features3[j]; }
    }
}
#endif

// Flags voxel v and lists it the first time this step. False for a voxel finetuning keeps
// (it keeps its flag): nothing reads its gradient, so the splat skips its atomics.
fn touch(v: u32) -> bool {
    let was = atomicMax(&touched[v], 1u);
    if (was != 0u) {
        return was != TOUCHED_FROZEN;
    }
    let n = atomicAdd(&touched_args[0], 1u) + 1u;
    touched_list[n - 1u] = v;
    // every size is monotone in n, so the largest n (the final length) sets it
    let groups = (n + WORKGROUP_SIZE - 1u) / WORKGROUP_SIZE;
    atomicMax(&touched_args[1], min(groups, MAX_WORKGROUPS_PER_DIM));
    atomicMax(&touched_args[2], (groups + MAX_WORKGROUPS_PER_DIM - 1u) / MAX_WORKGROUPS_PER_DIM);
    atomicMax(&touched_args[3], 1u);
    return true;
}

// The samples of one ray that carry feature weight: lattice indices [first, end) of its walk
// and the transmittance in front of `first`.
struct Band {
    walk: Lattice,
    first: u32,
    transmittance: f32,
}

fn density_alpha(corners: Corners, interval: f32) -> f32 {
    var raw = 0.0;
    for (var k = 0u; k < 8u; k++) {
        raw += corners.weight[k] * density[corners.index[k] * params.density_stride];
    }
    return 1.0 - exp(-softplus(raw + params.shift) * interval);
}

// Marches the density alone and returns the ray's band (empty: first == walk.count).
fn band_of(origin: vec3<f32>, dir: vec3<f32>) -> Band {
    let g = params.grid;
    let o = params.occ;
    let interval = params.step / g.voxel_size;
    let far = 3.0e38;
    var walk = ray_lattice(g, origin, dir, 0.0, far, params.step, params.max_samples);
    var band = Band(walk, walk.count, 1.0);
    var end = 0u;
    var transmittance = 1.0;
    var k = next_occupied(walk, o, g, 0u);
    while (k < walk.count) {
        let alpha = density_alpha(trilinear_corners(g, lattice_point(walk, k)), interval);
        if (transmittance * alpha >= MIN_FEATURE_WEIGHT) {
            if (band.first == walk.count) {
                band.first = k;
                band.transmittance = transmittance;
            }
            end = k + 1u;
        }
        transmittance *= 1.0 - alpha;
        if (transmittance < params.t_stop) {
            break;
        }
        k = next_occupied(walk, o, g, k + 1u);
    }
    band.walk.count = select(end, walk.count, band.first == walk.count);
    return band;
}

// The corner runs of a band walk (shared/corner_runs.wgsl): the corners of the last weighted
// sample, each with its weight summed over its run; a voxel's features are loaded (or its
// gradient added) once per run, sum_k cw_k f_v = (sum_k cw_k) f_v.
struct Pending {
    index_lo: vec4<u32>,
    index_hi: vec4<u32>,
    weight_lo: vec4<f32>,
    weight_hi: vec4<f32>,
}

// The summed weight of voxel v if it is pending, else 0 (a voxel is pending at most once).
fn pending_weight(p: Pending, v: u32) -> f32 {
    let zero = vec4<f32>(0.0);
    let lo = select(zero, p.weight_lo, p.index_lo == vec4<u32>(v));
    let hi = select(zero, p.weight_hi, p.index_hi == vec4<u32>(v));
    return dot(lo + hi, vec4<f32>(1.0));
}

// Applies one voxel's summed weight: adds its features to `out`, or splats `grad` into it.
fn apply(v: u32, weight: f32, level: u32, splat: bool, grad: Feature, out: ptr<function, Feature>) {
    let slot = feature_slot(v, level);
    if (splat) {
        if (touch(v)) {
            for (var c = 0u; c < FEATURE_DIM; c++) {
                split_grad_add(slot.x, slot.y + c, weight * grad[c]);
            }
        }
        return;
    }
#ifdef VEC4_CHANNELS
    for (var q = 0u; q < FEATURE_DIM / 4u; q++) {
        let f = features0[(slot.y >> 2u) + q];
        (*out)[4u * q] += weight * f.x;
        (*out)[4u * q + 1u] += weight * f.y;
        (*out)[4u * q + 2u] += weight * f.z;
        (*out)[4u * q + 3u] += weight * f.w;
    }
#else
    for (var c = 0u; c < FEATURE_DIM; c++) {
        (*out)[c] += weight * feature_load(slot, c);
    }
#endif
}

// `apply` for the lanes of one half of the pending corners where `on` holds.
fn apply_half(index: vec4<u32>, weight: vec4<f32>, on: vec4<bool>, level: u32, splat: bool,
              grad: Feature, out: ptr<function, Feature>) {
    if (on.x) {
        apply(index.x, weight.x, level, splat, grad, out);
    }
    if (on.y) {
        apply(index.y, weight.y, level, splat, grad, out);
    }
    if (on.z) {
        apply(index.z, weight.z, level, splat, grad, out);
    }
    if (on.w) {
        apply(index.w, weight.w, level, splat, grad, out);
    }
}

// Walks one ray's band; composites its features when `splat` is false, else splats `grad`.
fn march(b: Band, level: u32, splat: bool, grad: Feature) -> Feature {
    let g = params.grid;
    let interval = params.step / g.voxel_size;
    var out: Feature;
    let none = vec4<u32>(NO_VOXEL);
    var pending = Pending(none, none, vec4<f32>(0.0), vec4<f32>(0.0));
    var transmittance = b.transmittance;
    var k = b.first;
    while (k < b.walk.count) {
        let c = trilinear_corners(g, lattice_point(b.walk, k));
        let alpha = density_alpha(c, interval);
        let w = transmittance * alpha;
        transmittance *= 1.0 - alpha;
        if (w >= MIN_FEATURE_WEIGHT) {
            // carry each pending corner that is a corner here too; apply the others
            let p = pending;
            let lo = corners_lo(c);
            let hi = corners_hi(c);
            let carry_lo = vec4<f32>(pending_weight(p, lo.x), pending_weight(p, lo.y),
                pending_weight(p, lo.z), pending_weight(p, lo.w));
            let carry_hi = vec4<f32>(pending_weight(p, hi.x), pending_weight(p, hi.y),
                pending_weight(p, hi.z), pending_weight(p, hi.w));
            let w_lo = vec4<f32>(c.weight[0], c.weight[1], c.weight[2], c.weight[3]) * w;
            let w_hi = vec4<f32>(c.weight[4], c.weight[5], c.weight[6], c.weight[7]) * w;
            pending = Pending(lo, hi, w_lo + carry_lo, w_hi + carry_hi);
            let done_lo = !corners_among(p.index_lo, c) & (p.index_lo != none);
            let done_hi = !corners_among(p.index_hi, c) & (p.index_hi != none);
            apply_half(p.index_lo, p.weight_lo, done_lo, level, splat, grad, &out);
            apply_half(p.index_hi, p.weight_hi, done_hi, level, splat, grad, &out);
        }
        k = next_occupied(b.walk, params.occ, g, k + 1u);
    }
    apply_half(pending.index_lo, pending.weight_lo, pending.index_lo != none, level, splat, grad, &out);
    apply_half(pending.index_hi, pending.weight_hi, pending.index_hi != none, level, splat, grad, &out);
    return out;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    if (i >= params.n_pairs) {
        return;
    }
    let pair = pairs[i];
    let band_a = band_of(pair.origin_a, pair.dir_a);
    let band_b = band_of(pair.origin_b, pair.dir_b);
    var none: Feature;
    let fa = march(band_a, pair.level, false, none);
    let fb = march(band_b, pair.level, false, none);
    var dist2 = 0.0;
    for (var c = 0u; c < FEATURE_DIM; c++) {
        dist2 += (fa[c] - fb[c]) * (fa[c] - fb[c]);
    }
    let dist = sqrt(dist2);
    var loss = 0.0;
    var scale = 0.0;     // dL/dF_a = scale * (F_a - F_b)
    if (pair.positive == 1u) {
        loss = params.weight * dist;
        scale = params.weight / max(dist, 1e-12);
    } else if (dist < params.margin) {
        loss = params.weight * (params.margin - dist);
        scale = -params.weight / max(dist, 1e-12);
    }
    losses[i] = loss;
    if (scale == 0.0 || dist == 0.0) {
        return;
    }
    var ga: Feature;
    var gb: Feature;
    for (var c = 0u; c < FEATURE_DIM; c++) {
        ga[c] = scale * (fa[c] - fb[c]);
        gb[c] = -ga[c];
    }
    march(band_a, pair.level, true, ga);
    march(band_b, pair.level, true, gb);
}
