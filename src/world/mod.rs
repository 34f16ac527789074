//! The synthetic tabletop world every stage is tested on: scenes, meshes, cameras, the
//! ground-truth renderer, the SAM-like mask simulator and the dataset generator.

pub mod camera;
pub mod masks;
pub mod mesh;
pub mod oracle;
pub mod render;
pub mod scene;
pub mod synth;

pub use camera::{Camera, Intrinsics, RigSettings};
pub use scene::Scene;
