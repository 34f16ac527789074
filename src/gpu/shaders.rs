//! The embedded WGSL sources (validated by build.rs) and their expansion into shader modules.

use super::{GpuError, constants, wgsl};

mod embedded {
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}

/// Define flags a kernel is built with. Keep in sync with build.rs `DEFINE_SETS`.
pub const NATIVE_F32_ATOMIC: &str = "NATIVE_F32_ATOMIC";
/// A split grid (gpu::split) that fits one binding: one binding, no switch over chunks.
pub const SINGLE_BINDING: &str = "SINGLE_BINDING";
/// For kernels over a voxel's channels whose count is a multiple of 4: the channels are read
/// and written as `vec4`s (the feature step, with `SINGLE_BINDING`; the sparse Adam).
pub const VEC4_CHANNELS: &str = "VEC4_CHANNELS";

/// Names of every kernel under `shaders/` (file stems).
pub fn kernel_names() -> impl Iterator<Item = &'static str> {
    embedded::KERNELS.iter().map(|(name, _)| *name)
}

/// The full WGSL of kernel `name` under `defines`: constants prelude, imports expanded.
pub fn expand(name: &str, defines: &[&str]) -> Result<String, GpuError> {
    let source = embedded::KERNELS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| *s)
        .ok_or_else(|| GpuError::UnknownShader(name.to_string()))?;
    let shared = |module: &str| {
        embedded::SHARED
            .iter()
            .find(|(n, _)| *n == module)
            .map(|(_, s)| *s)
    };
    let body = wgsl::preprocess(name, source, &shared, defines)?;
    Ok(constants::wgsl_prelude() + &body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kernel_expands_under_both_atomic_modes() {
        let names: Vec<_> = kernel_names().collect();
        assert!(
            names.contains(&"raymarch") && names.contains(&"splat"),
            "{names:?}"
        );
        for name in names {
            for defines in [&[][..], &[NATIVE_F32_ATOMIC][..]] {
                let wgsl = expand(name, defines).unwrap();
                assert!(wgsl.contains("const WORKGROUP_SIZE"), "{name}: no prelude");
                assert!(!wgsl.contains("#import"), "{name}: import left unexpanded");
            }
        }
    }

    #[test]
    fn splat_picks_its_atomic_flavour() {
        assert!(
            expand("splat", &[NATIVE_F32_ATOMIC])
                .unwrap()
                .contains("array<atomic<f32>>")
        );
        let portable = expand("splat", &[]).unwrap();
        assert!(
            portable.contains("atomicCompareExchangeWeak")
                && !portable.contains("array<atomic<f32>>")
        );
    }

    #[test]
    fn unknown_kernel_is_an_error() {
        assert!(matches!(
            expand("nope", &[]),
            Err(GpuError::UnknownShader(_))
        ));
    }
}
