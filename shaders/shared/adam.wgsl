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
