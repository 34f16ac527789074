//! The synthetic tabletop world every stage is tested on: scenes, meshes, cameras, the
//! ground-truth renderer, the SAM-like mask simulator and the dataset generator.

/// Moved to `crate::base::camera`; this path keeps working for existing code.
pub mod camera {
    pub use crate::base::camera::*;
}
pub mod masks;
pub mod mesh;
pub mod oracle;
pub mod render;
pub mod scene;
pub mod synth;

pub use crate::base::{Camera, Intrinsics, RigSettings};
pub use scene::Scene;
