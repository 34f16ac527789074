//! INGRID on wgpu: interactive geometry and instance identification for occluded tabletop scenes.
//!
//! The data flow, stage by stage, is in ARCHITECTURE.md.

pub mod bench;
pub mod data;
pub mod field;
pub mod gpu;
pub mod rng;
pub mod world;
