//! Voxel fields: their types, the kernels that render and train them (`kernels/`, each owning
//! the WGSL file of the same name under `shaders/` and its CPU twin), the training loop
//! (`train/`) and the products of a fitted field.

// The fields as every stage holds them, and the grid and ray geometry they share.
pub mod fields;
pub mod grid;
pub mod ray;

// The kernels: each owns shaders/NAME.wgsl and its CPU twin.
pub mod kernels;

// The training loop: settings, training rays, the geometry and feature fits.
pub mod train;

// What a fitted field gives: its file, surface points, meshes, renders.
pub mod io;
pub mod isosurface;
pub mod points;
pub mod render_field;

pub use fields::{FeatureField, GeometryField};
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
