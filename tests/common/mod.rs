#![allow(dead_code)]
//! Shared test helpers.

pub mod cells;
pub mod fits;
pub mod grids;
pub mod train_rays;

use std::path::PathBuf;
use std::process::{Command, Output};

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

/// Runs `ingrid-gpu` with `args`.
pub fn ingrid(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ingrid-gpu"))
        .args(args)
        .output()
        .expect("run ingrid-gpu")
}

/// Runs `ingrid-gpu` and fails the test, with its output, unless it succeeds.
pub fn ingrid_ok(args: &[&str]) -> Output {
    let out = ingrid(args);
    assert!(
        out.status.success(),
        "ingrid-gpu {args:?} failed:\n{}",
        text(&out)
    );
    out
}

/// Standard output and standard error together.
pub fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}
