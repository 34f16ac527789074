//! The field kernels: each module owns the WGSL file of the same name under `shaders/`, its
//! CPU twin (same inputs, same math) and its GPU / twin test.

pub mod active_cells;
pub mod adam;
pub mod corner_runs;
pub mod feature_step;
pub mod geometry_step;
pub mod lattice;
pub mod live_rays;
pub mod occupancy;
pub mod raymarch;
pub mod splat;
pub mod tv;
