//! The vocabulary every stage shares, below `data/` and the simulator: cameras and their
//! intrinsics (nerfstudio's OpenGL convention), axis-aligned boxes, the three mask levels, and
//! the instances' colours (the same in the PLYs, the report and the inspector), and the
//! remedies that errors carry for the front ends to word.
//! Nothing here depends on another module of the crate.

pub mod camera;
pub mod level;
pub mod remedy;

pub use camera::{Camera, Intrinsics, RigSettings};
pub use level::{LEVELS, Level};
pub use remedy::{Maker, Remedy, Spelling};

use glam::Vec3;

/// A distinct colour per index (golden-ratio hues).
pub fn palette(i: usize) -> [u8; 3] {
    let h = (i as f32 * 0.618_034).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(|c| (40.0 + 200.0 * c) as u8)
}

/// An axis-aligned box with finite corners and positive extent on every axis (metres).
pub fn is_box(min: Vec3, max: Vec3) -> bool {
    min.is_finite() && max.is_finite() && min.cmplt(max).all()
}
