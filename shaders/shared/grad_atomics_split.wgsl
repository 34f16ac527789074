// Gradient accumulation into a gradient split across MAX_SPLIT_BINDINGS (= 4) buffers: bind
// group 1, bindings 0..3 (gpu::split::SplitBuffer; keep in sync). `split_grad_add(chunk, j, v)`
// adds v to element j of binding `chunk`; the caller locates the element once per voxel.
// Native atomic<f32> where the device has SHADER_FLOAT32_ATOMIC, else compare-exchange on the
// f32 bits, as shared/grad_atomics.wgsl. Under SINGLE_BINDING the gradient is binding 0 alone
// and `chunk` is always 0.

#ifdef SINGLE_BINDING
#ifdef NATIVE_F32_ATOMIC
@group(1) @binding(0) var<storage, read_write> grads0: array<atomic<f32>>;

fn split_grad_add(chunk: u32, j: u32, v: f32) {
    atomicAdd(&grads0[j], v);
}
#else
@group(1) @binding(0) var<storage, read_write> grads0: array<atomic<u32>>;

fn split_grad_add(chunk: u32, j: u32, v: f32) {
    var old = 0u; // a wrong guess only costs one failed exchange
    loop {
        let r = atomicCompareExchangeWeak(&grads0[j], old, bitcast<u32>(bitcast<f32>(old) + v));
        if (r.exchanged) {
            break;
        }
        old = r.old_value;
    }
}
#endif
#else
#ifdef NATIVE_F32_ATOMIC
@group(1) @binding(0) var<storage, read_write> grads0: array<atomic<f32>>;
@group(1) @binding(1) var<storage, read_write> grads1: array<atomic<f32>>;
@group(1) @binding(2) var<storage, read_write> grads2: array<atomic<f32>>;
@group(1) @binding(3) var<storage, read_write> grads3: array<atomic<f32>>;

fn split_grad_add(chunk: u32, j: u32, v: f32) {
    switch (chunk) {
        case 0u: { atomicAdd(&grads0[j], v); }
        case 1u: { atomicAdd(&grads1[j], v); }
        case 2u: { atomicAdd(&grads2[j], v); }
        default: { atomicAdd(&grads3[j], v); }
    }
}
#else
@group(1) @binding(0) var<storage, read_write> grads0: array<atomic<u32>>;
@group(1) @binding(1) var<storage, read_write> grads1: array<atomic<u32>>;
@group(1) @binding(2) var<storage, read_write> grads2: array<atomic<u32>>;
@group(1) @binding(3) var<storage, read_write> grads3: array<atomic<u32>>;

// One compare-exchange on chunk c: (old value, 1 if exchanged).
fn split_cas(c: u32, j: u32, old: u32, new_bits: u32) -> vec2<u32> {
    switch (c) {
        case 0u: {
            let r = atomicCompareExchangeWeak(&grads0[j], old, new_bits);
            return vec2<u32>(r.old_value, u32(r.exchanged));
        }
        case 1u: {
            let r = atomicCompareExchangeWeak(&grads1[j], old, new_bits);
            return vec2<u32>(r.old_value, u32(r.exchanged));
        }
        case 2u: {
            let r = atomicCompareExchangeWeak(&grads2[j], old, new_bits);
            return vec2<u32>(r.old_value, u32(r.exchanged));
        }
        default: {
            let r = atomicCompareExchangeWeak(&grads3[j], old, new_bits);
            return vec2<u32>(r.old_value, u32(r.exchanged));
        }
    }
}

fn split_grad_add(c: u32, j: u32, v: f32) {
    var old = 0u; // a wrong guess only costs one failed exchange
    loop {
        let r = split_cas(c, j, old, bitcast<u32>(bitcast<f32>(old) + v));
        if (r.y == 1u) {
            break;
        }
        old = r.x;
    }
}
#endif
#endif
