//! The vocabulary every stage shares, below `data/` and the simulator: cameras and their
//! intrinsics (nerfstudio's OpenGL convention), axis-aligned boxes, and the three mask levels.
//! Nothing here depends on another module of the crate.

pub mod camera;
pub mod level;

pub use camera::{Camera, Intrinsics, RigSettings};
pub use level::{LEVELS, Level};

use glam::Vec3;

/// An axis-aligned box with finite corners and positive extent on every axis (metres).
pub fn is_box(min: Vec3, max: Vec3) -> bool {
    min.is_finite() && max.is_finite() && min.cmplt(max).all()
}
