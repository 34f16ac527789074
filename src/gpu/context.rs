//! Headless device creation. The adapter comes from the environment (`WGPU_BACKEND`,
//! `WGPU_ADAPTER_NAME`) or is the high-performance one; the adapter's own limits are requested,
//! because the defaults cap storage bindings far below what devices offer.

use serde::Serialize;

use super::GpuError;

/// How kernels accumulate floats atomically.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FloatAtomics {
    /// `atomic<f32>` with `atomicAdd` (Vulkan, Metal with SHADER_FLOAT32_ATOMIC).
    Native,
    /// A compare-exchange loop on `atomic<u32>` holding the f32 bits (DX12, GL, WebGPU).
    CompareExchange,
}

/// What `ingrid-gpu info` reports about the device.
#[derive(Debug, Clone, Serialize)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub vendor: u32,
    pub device: u32,
    pub float_atomics: FloatAtomics,
    pub timestamp_queries: bool,
    pub features: Vec<String>,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_storage_buffers_per_shader_stage: u32,
    pub max_compute_invocations_per_workgroup: u32,
    pub max_compute_workgroup_storage_size: u32,
    pub max_compute_workgroups_per_dimension: u32,
    pub min_subgroup_size: u32,
    pub max_subgroup_size: u32,
}

/// One adapter the compiled backends found (`ingrid-gpu info` lists them all; the one in use
/// is picked by `WGPU_ADAPTER_NAME`, else the high-performance one).
#[derive(Debug, Clone, Serialize)]
pub struct AdapterListing {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
}

/// The device every stage runs on.
pub struct GpuContext {
    /// Kept so that a window (the inspector) can share this device: its surfaces must come
    /// from the same instance.
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub summary: AdapterSummary,
    /// Kernels built through `kernel::Kernel` use this unless told otherwise.
    pub float_atomics: FloatAtomics,
    /// Fill every new buffer with a NaN pattern so that an output a kernel forgot to write shows.
    pub poison_buffers: bool,
}

/// Features used when the adapter has them; none is required.
const WANTED_FEATURES: wgpu::Features = wgpu::Features::SHADER_FLOAT32_ATOMIC
    .union(wgpu::Features::TIMESTAMP_QUERY)
    .union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS)
    .union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_PASSES)
    .union(wgpu::Features::SUBGROUP)
    .union(wgpu::Features::SHADER_F16);

impl GpuContext {
    /// Opens the device, blocking.
    pub fn new() -> Result<Self, GpuError> {
        pollster::block_on(Self::new_async())
    }

    /// `new`, and where no adapter is found on a machine that may get one, Mesa's lavapipe
    /// installed first (`setup::install_lavapipe`, saying so) and the device opened again:
    /// what the command line and the tests open.
    pub fn new_installing_driver() -> Result<Self, GpuError> {
        match Self::new() {
            Err(GpuError::NoAdapter { detail }) if super::setup::may_install() => {
                match super::setup::install_lavapipe() {
                    Ok(()) => Self::new(),
                    Err(why) => Err(GpuError::NoAdapter {
                        detail: format!("{detail}; installing lavapipe failed: {why}"),
                    }),
                }
            }
            other => other,
        }
    }

    /// Opens the device for tests: buffers are poisoned.
    pub fn new_for_tests() -> Result<Self, GpuError> {
        let mut ctx = Self::new_installing_driver()?;
        ctx.poison_buffers = true;
        Ok(ctx)
    }

    pub async fn new_async() -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env());
        let adapter = pick_adapter(&instance).await?;
        let info = adapter.get_info();
        let features = adapter.features() & WANTED_FEATURES;
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("ingrid"),
                required_features: features,
                required_limits: limits.clone(),
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                ..Default::default()
            })
            .await
            .map_err(|error| GpuError::Device {
                adapter: info.name.clone(),
                error,
            })?;
        let float_atomics = if features.contains(wgpu::Features::SHADER_FLOAT32_ATOMIC) {
            FloatAtomics::Native
        } else {
            FloatAtomics::CompareExchange
        };
        let summary = AdapterSummary {
            name: info.name.clone(),
            backend: info.backend.to_string(),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
            vendor: info.vendor,
            device: info.device,
            float_atomics,
            timestamp_queries: features.contains(wgpu::Features::TIMESTAMP_QUERY),
            features: features
                .iter_names()
                .map(|(name, _)| name.to_string())
                .collect(),
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size as u64,
            max_buffer_size: limits.max_buffer_size,
            max_storage_buffers_per_shader_stage: limits.max_storage_buffers_per_shader_stage,
            max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
            max_compute_workgroup_storage_size: limits.max_compute_workgroup_storage_size,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            min_subgroup_size: info.subgroup_min_size,
            max_subgroup_size: info.subgroup_max_size,
        };
        Ok(Self {
            instance,
            adapter,
            device,
            queue,
            summary,
            float_atomics,
            poison_buffers: false,
        })
    }

    pub fn has_feature(&self, feature: wgpu::Features) -> bool {
        self.device.features().contains(feature)
    }

    /// Every adapter of every compiled backend (`WGPU_BACKEND` narrows them).
    pub fn adapters(&self) -> Vec<AdapterListing> {
        let all = pollster::block_on(self.instance.enumerate_adapters(wgpu::Backends::all()));
        all.iter()
            .map(|a| {
                let info = a.get_info();
                AdapterListing {
                    name: info.name,
                    backend: info.backend.to_string(),
                    device_type: format!("{:?}", info.device_type),
                    driver: format!("{} {}", info.driver, info.driver_info),
                }
            })
            .collect()
    }

    /// Blocks until all submitted work is done.
    pub fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuError::Readback {
                what: "device poll".into(),
                message: e.to_string(),
            })
    }
}

/// `WGPU_ADAPTER_NAME` (a case-insensitive substring) picks among all adapters of the enabled
/// backends (`WGPU_BACKEND`); otherwise the high-performance adapter. Never panics.
async fn pick_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter, GpuError> {
    let adapters = instance.enumerate_adapters(wgpu::Backends::all()).await;
    if let Ok(wanted) = std::env::var("WGPU_ADAPTER_NAME") {
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        return adapters
            .into_iter()
            .find(|a| {
                a.get_info()
                    .name
                    .to_lowercase()
                    .contains(&wanted.to_lowercase())
            })
            .ok_or_else(|| GpuError::NoAdapter {
                detail: format!(
                    " whose name contains WGPU_ADAPTER_NAME=`{wanted}` (found: {names:?})"
                ),
            });
    }
    instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        })
        .await
        .map_err(|e| GpuError::NoAdapter {
            detail: format!(" ({e})"),
        })
}
