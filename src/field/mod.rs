//! Voxel fields and the kernels that render and train them.
//! Each kernel module owns the WGSL file of the same name under `shaders/` and its CPU twin.

pub mod active_cells;
pub mod adam;
pub mod feature_fit;
pub mod feature_step;
pub mod fit;
pub mod fit_settings;
pub mod geometry_step;
pub mod grid;
pub mod io;
pub mod isosurface;
pub mod lattice;
pub mod live_rays;
pub mod occupancy;
pub mod points;
pub mod ray;
pub mod raymarch;
pub mod render_field;
pub mod splat;
pub mod training_rays;
pub mod tv;

pub use grid::{DenseGrid, GridParams};
pub use ray::GpuRay;

use crate::gpu::GpuError;

#[derive(Debug, thiserror::Error)]
pub enum FieldError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("{what} has {got} channels; at most {max} are supported")]
    Channels {
        what: &'static str,
        got: usize,
        max: usize,
    },
    #[error("{0} do not share one grid geometry")]
    GridMismatch(&'static str),
    #[error("too many {0} for one dispatch (more than 2^32)")]
    TooMany(&'static str),
    #[error("a batch of {rays} rays; this geometry step's buffers hold at most {max}")]
    BatchTooLarge { rays: usize, max: usize },
    #[error("the device wrote an inconsistent result: {0}")]
    Inconsistent(String),
    #[error(
        "the grid has {cells:?} occupancy cells along x, y, z; at most {max} per axis are \
         supported ({voxels} voxels of this size): choose a larger voxel size or a smaller workspace"
    )]
    TooManyCells {
        cells: [u32; 3],
        max: u32,
        voxels: u32,
    },
}
