// A batch of training rays and the geometry step's parameters, shared by the step
// (geometry_step.wgsl) and the passes that order its batch (live_rays.wgsl,
// live_rays_order.wgsl), which bind the same buffers. Twins:
// field::geometry_step::{GeometryParams, TrainRay}. Keep in sync.
#import grid
#import occupancy

// Keep in sync with field::geometry_step::GeometryParams (96 bytes).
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
    w_consistency: f32,
    w_distortion: f32,
    normal_to_density: f32, // 1: the normal loss moves density too; 0: only the normal grid
    _pad0: u32,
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

// The order's bucket of a ray with `samples` occupied lattice positions (0: a dead ray): the
// most samples first, every ray with RAY_BUCKETS - 1 or more in bucket 0, dead rays last.
// Twin: field::live_rays::ray_bucket.
fn ray_bucket(samples: u32) -> u32 {
    return RAY_BUCKETS - 1u - min(samples, RAY_BUCKETS - 1u);
}
