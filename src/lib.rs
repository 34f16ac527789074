//! INGRID on wgpu: interactive geometry and instance identification for occluded tabletop scenes.
//!
//! The data flow, stage by stage, is in ARCHITECTURE.md.

pub mod action;
pub mod artifact;
pub mod atomic;
pub mod bench;
pub mod cluster;
pub mod data;
pub mod eval;
pub mod field;
pub mod finetune;
pub mod gpu;
pub mod identify;
pub mod input;
pub mod pipeline;
pub mod rng;
pub mod robot;
pub mod settings;
pub mod tree;
pub mod union_find;
pub mod visibility;
pub mod world;
