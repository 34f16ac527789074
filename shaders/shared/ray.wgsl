// Rays and the slab test. CPU twin: src/field/ray.rs. Keep in sync.

// Keep in sync with field::ray::GpuRay (32 bytes).
struct Ray {
    origin: vec3<f32>,
    t_min: f32,
    dir: vec3<f32>,      // unit length: t is distance in metres
    t_max: f32,
}

// Entry and exit distance of the ray through the box [lo, hi]; entry >= exit means a miss.
fn clip_to_box(origin: vec3<f32>, dir: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> vec2<f32> {
    let inv = 1.0 / dir;
    let t0 = (lo - origin) * inv;
    let t1 = (hi - origin) * inv;
    let near = min(t0, t1);
    let far = max(t0, t1);
    return vec2<f32>(max(max(near.x, near.y), near.z), min(min(far.x, far.y), far.z));
}

// DVGO's post-activation density: softplus(raw + shift). Same formula in Rust (no log1p).
fn softplus(x: f32) -> f32 {
    if (x > 20.0) {
        return x;
    }
    return log(1.0 + exp(x));
}
