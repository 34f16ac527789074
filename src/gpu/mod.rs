//! The GPU side: a headless wgpu device, the shader registry, buffers, the kernel harness that
//! checks each WGSL kernel against its CPU twin, and timestamp queries for benchmarks.

pub mod buffers;
pub mod constants;
pub mod context;
pub mod harness;
pub mod kernel;
pub mod setup;
pub mod shaders;
pub mod split;
pub mod timing;
pub mod wgsl;

pub use context::{AdapterSummary, FloatAtomics, GpuContext};

/// Everything that can go wrong on the GPU side.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found{detail}.\n  Install a Vulkan driver: on Debian/Ubuntu `apt-get install -y \
         mesa-vulkan-drivers libvulkan1` gives Mesa's lavapipe (software Vulkan, runs anywhere).\n  \
         WGPU_BACKEND and WGPU_ADAPTER_NAME pick among several adapters"
    )]
    NoAdapter { detail: String },
    // `error`, not `source`: the message holds it, and `{:#}` would print it twice
    #[error("the GPU device could not be created on adapter `{adapter}`: {error}")]
    Device {
        adapter: String,
        error: wgpu::RequestDeviceError,
    },
    #[error("shader `{0}` is not one of the embedded WGSL kernels")]
    UnknownShader(String),
    #[error("shader preprocessing failed: {0}")]
    Preprocess(#[from] wgsl::PreprocessError),
    #[error("{what} needs the device feature {feature}, which `{adapter}` lacks")]
    MissingFeature {
        what: String,
        feature: &'static str,
        adapter: String,
    },
    #[error("{what}: {needed} bytes exceed the device's storage binding limit of {limit} bytes")]
    BindingTooLarge {
        what: String,
        needed: u64,
        limit: u64,
    },
    #[error("GPU validation error in {what}: {message}")]
    Validation { what: String, message: String },
    #[error("reading back `{what}` from the GPU failed: {message}")]
    Readback { what: String, message: String },
}
