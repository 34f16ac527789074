//! Constants shared by Rust and WGSL, defined once here.
//!
//! `wgsl_prelude()` turns them into WGSL `const` declarations that the shader preprocessor puts in
//! front of every kernel, so a shader never repeats a number that Rust also uses.
//! This file is also compiled into `build.rs` (shader validation): keep it dependency-free.

/// Invocations per workgroup of every 1D kernel (rays, points, voxels).
pub const WORKGROUP_SIZE: u32 = 64;
/// Workgroups per dispatch dimension guaranteed by WebGPU; larger 1D dispatches fold into 2D.
pub const MAX_WORKGROUPS_PER_DIM: u32 = 65_535;
/// Channels the ray marcher can composite from its value grid in one pass.
pub const MAX_RAY_CHANNELS: u32 = 16;
/// Feature channels per level the feature step supports.
pub const MAX_FEATURE_DIM: u32 = 16;
/// Mask levels (coarse, mid, fine), each with its own feature field.
pub const LEVELS: u32 = 3;
/// Storage bindings a grid too large for one binding is split across (gpu::split). The WGSL
/// side spells out this many bindings (shaders/shared/grad_atomics_split.wgsl, feature_step.wgsl):
/// keep in sync.
pub const MAX_SPLIT_BINDINGS: u32 = 4;
/// Samples whose compositing weight is below this add nothing to the rendered features and
/// receive no feature gradient (DVGO skips weights below 1e-4 alike).
pub const MIN_FEATURE_WEIGHT: f32 = 1e-4;
/// A jump over an empty occupancy cell skips the last sample before the cell's exit only when
/// that sample lies this many lattice steps inside (far above f32 rounding), so rounding can
/// never skip a sample of the next cell.
pub const LATTICE_MARGIN: f32 = 1e-3;
/// A voxel's flag in the feature step's `touched` array: 0 untouched this step, 1 touched (listed
/// for the sparse Adam, which resets it), FROZEN never listed, so finetuning leaves it as it is.
pub const TOUCHED_FROZEN: u32 = 2;
/// Bits of an occupancy cell in the geometry optimiser's trainable-cell mask (selective
/// finetuning): the cell holds a trainable voxel (total variation and Adam visit it), or a
/// trainable voxel lies in it or in one of its 26 neighbours (a sample in it can send a
/// trainable voxel gradient: its trilinear corners reach one voxel past the cell).
pub const CELL_HOLDS_TRAINABLE: u32 = 1;
pub const CELL_NEAR_TRAINABLE: u32 = 2;
/// Buckets of the geometry step's batch order (shaders/live_rays.wgsl): live rays by their
/// occupied lattice positions, most first (bucket 0 holds every ray with RAY_BUCKETS - 1 or
/// more), dead rays in the last bucket.
pub const RAY_BUCKETS: u32 = 256;

/// The WGSL declarations of the constants above.
pub fn wgsl_prelude() -> String {
    format!(
        "const WORKGROUP_SIZE: u32 = {WORKGROUP_SIZE}u;\n\
         const MAX_WORKGROUPS_PER_DIM: u32 = {MAX_WORKGROUPS_PER_DIM}u;\n\
         const MAX_RAY_CHANNELS: u32 = {MAX_RAY_CHANNELS}u;\n\
         const MAX_FEATURE_DIM: u32 = {MAX_FEATURE_DIM}u;\n\
         const LEVELS: u32 = {LEVELS}u;\n\
         const MAX_SPLIT_BINDINGS: u32 = {MAX_SPLIT_BINDINGS}u;\n\
         const MIN_FEATURE_WEIGHT: f32 = {MIN_FEATURE_WEIGHT:e};\n\
         const LATTICE_MARGIN: f32 = {LATTICE_MARGIN:e};\n\
         const TOUCHED_FROZEN: u32 = {TOUCHED_FROZEN}u;\n\
         const CELL_HOLDS_TRAINABLE: u32 = {CELL_HOLDS_TRAINABLE}u;\n\
         const CELL_NEAR_TRAINABLE: u32 = {CELL_NEAR_TRAINABLE}u;\n\
         const RAY_BUCKETS: u32 = {RAY_BUCKETS}u;\n"
    )
}
