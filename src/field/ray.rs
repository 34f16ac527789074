//! Rays as the GPU sees them, the slab test and the density activation.
//! CPU twin of shaders/shared/ray.wgsl.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// Keep in sync with `Ray` in shaders/shared/ray.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuRay {
    pub origin: [f32; 3],
    pub t_min: f32,
    /// Unit length, so t is a distance in metres.
    pub dir: [f32; 3],
    pub t_max: f32,
}
const _: () = assert!(std::mem::size_of::<GpuRay>() == 32);

impl GpuRay {
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Self {
            origin: origin.to_array(),
            t_min: 0.0,
            dir: dir.normalize().to_array(),
            t_max: f32::MAX,
        }
    }
}

/// Entry and exit distances through the box `[lo, hi]`; entry >= exit is a miss.
pub fn clip_to_box(origin: Vec3, dir: Vec3, lo: Vec3, hi: Vec3) -> (f32, f32) {
    let inv = Vec3::ONE / dir;
    let t0 = (lo - origin) * inv;
    let t1 = (hi - origin) * inv;
    let near = t0.min(t1);
    let far = t0.max(t1);
    (near.x.max(near.y).max(near.z), far.x.min(far.y).min(far.z))
}

/// DVGO's post-activation density: softplus(x). Same formula as the WGSL (no ln_1p), so both
/// sides round alike.
pub fn softplus(x: f32) -> f32 {
    if x > 20.0 { x } else { (1.0 + x.exp()).ln() }
}

/// The raw value whose softplus is `y` (> 0): ln(e^y - 1), in a form that keeps its digits for
/// the tiny densities of carved space. `y` is clamped to the smallest positive normal float.
pub fn softplus_inverse(y: f32) -> f32 {
    let y = y.max(f32::MIN_POSITIVE);
    if y > 20.0 {
        y
    } else {
        y + (-(-y).exp_m1()).ln()
    }
}
