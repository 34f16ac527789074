// Gradient accumulation: bind group 1, binding 0 is the gradient buffer of every backward kernel,
// added to with `grad_add`. Native atomic<f32> where the device has SHADER_FLOAT32_ATOMIC;
// otherwise a compare-exchange loop on the f32 bits held in atomic<u32> (exact, slower under
// contention). Rust side: gpu::kernel::Kernel (group 1 is bound by the caller).

#ifdef NATIVE_F32_ATOMIC
@group(1) @binding(0) var<storage, read_write> grads: array<atomic<f32>>;

fn grad_add(i: u32, v: f32) {
    atomicAdd(&grads[i], v);
}
#else
@group(1) @binding(0) var<storage, read_write> grads: array<atomic<u32>>;

fn grad_add(i: u32, v: f32) {
    var old = atomicLoad(&grads[i]);
    loop {
        let swap = atomicCompareExchangeWeak(&grads[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if (swap.exchanged) {
            break;
        }
        old = swap.old_value;
    }
}
#endif
