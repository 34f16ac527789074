// The Adam update of one parameter and the hyperparameters of one step, shared by adam.wgsl
// and adam_blocks.wgsl. Rust twin: field::adam::{AdamStep, adam_update}. Keep in sync.

// Keep in sync with field::adam::AdamStep (32 bytes).
struct AdamStep {
    lr: f32,
    beta1: f32,
    beta2: f32,
    eps: f32,
    bias1: f32,          // 1 - beta1^t
    bias2: f32,          // 1 - beta2^t
    _pad0: f32,
    _pad1: f32,
}

// Returns (new first moment, new second moment, amount to subtract from the parameter).
fn adam_update(g: f32, m1: f32, m2: f32, s: AdamStep) -> vec3<f32> {
    let m = s.beta1 * m1 + (1.0 - s.beta1) * g;
    let v = s.beta2 * m2 + (1.0 - s.beta2) * g * g;
    return vec3<f32>(m, v, s.lr * (m / s.bias1) / (sqrt(v / s.bias2) + s.eps));
}

// The same update of one geometry voxel's four parameters at once: `d` steps the density (x),
// `n` the three normal channels; per channel the same operations as `adam_update`. Returns the
// new moments and the amounts to subtract.
struct AdamUpdate4 {
    m1: vec4<f32>,
    m2: vec4<f32>,
    step: vec4<f32>,
}

fn adam_update4(g: vec4<f32>, m1: vec4<f32>, m2: vec4<f32>, d: AdamStep, n: AdamStep) -> AdamUpdate4 {
    let lr = vec4<f32>(d.lr, n.lr, n.lr, n.lr);
    let beta1 = vec4<f32>(d.beta1, n.beta1, n.beta1, n.beta1);
    let beta2 = vec4<f32>(d.beta2, n.beta2, n.beta2, n.beta2);
    let eps = vec4<f32>(d.eps, n.eps, n.eps, n.eps);
    let bias1 = vec4<f32>(d.bias1, n.bias1, n.bias1, n.bias1);
    let bias2 = vec4<f32>(d.bias2, n.bias2, n.bias2, n.bias2);
    let m = beta1 * m1 + (1.0 - beta1) * g;
    let v = beta2 * m2 + (1.0 - beta2) * g * g;
    return AdamUpdate4(m, v, lr * (m / bias1) / (sqrt(v / bias2) + eps));
}
