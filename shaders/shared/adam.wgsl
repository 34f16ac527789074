// The Adam update of one parameter, shared by adam.wgsl and adam_blocks.wgsl.
// Rust twin: field::adam::adam_update. Keep in sync.

// Returns (new first moment, new second moment, amount to subtract from the parameter).
fn adam_update(g: f32, m1: f32, m2: f32, lr: f32, beta1: f32, beta2: f32, eps: f32, bias1: f32, bias2: f32) -> vec3<f32> {
    let m = beta1 * m1 + (1.0 - beta1) * g;
    let v = beta2 * m2 + (1.0 - beta2) * g * g;
    return vec3<f32>(m, v, lr * (m / bias1) / (sqrt(v / bias2) + eps));
}
