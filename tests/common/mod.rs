#![allow(dead_code)]
//! Shared test helpers.

use std::path::PathBuf;

use ingrid::gpu::GpuContext;

/// The test GPU (lavapipe in CI). GPU tests never skip: without a driver they fail and say
/// how to install one.
pub fn gpu() -> GpuContext {
    match GpuContext::new_for_tests() {
        Ok(ctx) => ctx,
        Err(e) => panic!("GPU tests need a Vulkan driver: {e}"),
    }
}

pub fn scene_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets/scenes")
        .join(format!("{name}.json"))
}
