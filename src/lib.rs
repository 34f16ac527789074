//! INGRID on wgpu: interactive geometry and instance identification for occluded tabletop scenes.
//!
//! The modules in pipeline order (ARCHITECTURE.md has the data flow and the layout), each
//! group separated so that rustfmt keeps the order.

// The device, the kernel toolchain and the GPU / twin harness.
pub mod gpu;

// Shared helpers: `--set` overrides, seeded noise, disjoint sets, reading inputs and writing
// outputs atomically.
pub mod atomic;
pub mod input;
pub mod rng;
pub mod settings;
pub mod union_find;

// The run folder's file names (the stages' artifacts, docs/run-folder.md).
pub mod artifact;

// The shared vocabulary below every stage: cameras, boxes, mask levels.
pub mod base;

// The simulator: scenes, meshes, the ground-truth renderer and the mask simulator.
#[cfg(feature = "sim")]
pub mod world;

// Datasets: the folder format, reading, validation and writing.
pub mod data;

// 1. The fields: kernels, the training step and loop, surface points, meshes.
pub mod field;

// 2. Clustering per level and the instance candidate tree.
pub mod cluster;

pub mod tree;

// 3. The visibility field.
pub mod visibility;

// 4. The action sweep and the choice per component.
pub mod action;

// 5. The robot: grasps, planning, pick and place, the simulated world update.
pub mod robot;

// 6. Instance identification from new views, and its outputs (instances, labelled points,
// meshes).
pub mod identify;

// 7. The geometry update: cut and paste, selective finetuning.
pub mod finetune;

// 8. The paper's metrics.
pub mod eval;

// Every stage from and to a run folder, and one interaction as a function.
pub mod pipeline;

// Throughput benchmarks shared by `cargo bench` and `ingrid-gpu bench`.
#[cfg(feature = "sim")]
pub mod bench;
