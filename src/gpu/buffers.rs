//! Storage buffers: creation (poisoned in tests), upload and blocking readback.

use wgpu::util::DeviceExt;

use super::{GpuContext, GpuError};

/// The poison word: a quiet NaN with a recognisable payload. A kernel that leaves an output
/// unwritten shows it as this exact bit pattern.
pub const POISON: u32 = 0x7FC0_DEAD;

pub fn storage_usage() -> wgpu::BufferUsages {
    wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST
}

/// A read-only storage buffer holding `data`; checks the device's binding limit.
pub fn upload<T: bytemuck::Pod>(
    ctx: &GpuContext,
    label: &str,
    data: &[T],
) -> Result<wgpu::Buffer, GpuError> {
    let bytes: &[u8] = bytemuck::cast_slice(data);
    check_binding(ctx, label, bytes.len() as u64)?;
    // wgpu refuses zero-sized bindings: an empty input becomes one zeroed element.
    let contents: &[u8] = if bytes.is_empty() { &[0; 16] } else { bytes };
    Ok(ctx
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: storage_usage(),
        }))
}

/// A uniform buffer holding one `T`.
pub fn uniform<T: bytemuck::Pod>(ctx: &GpuContext, label: &str, value: &T) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::bytes_of(value),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        })
}

/// An output storage buffer of `bytes` (at least 16); poisoned when the context asks for it,
/// zeroed otherwise.
pub fn output(ctx: &GpuContext, label: &str, bytes: u64) -> Result<wgpu::Buffer, GpuError> {
    check_binding(ctx, label, bytes)?;
    let size = bytes.max(16).next_multiple_of(4);
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: storage_usage(),
        mapped_at_creation: false,
    });
    if ctx.poison_buffers {
        let words = vec![POISON; (size / 4) as usize];
        ctx.queue
            .write_buffer(&buffer, 0, bytemuck::cast_slice(&words));
    }
    Ok(buffer)
}

/// An accumulation buffer that must start at zero (atomics add into it), never poisoned.
pub fn zeroed(ctx: &GpuContext, label: &str, bytes: u64) -> Result<wgpu::Buffer, GpuError> {
    check_binding(ctx, label, bytes)?;
    Ok(ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(16).next_multiple_of(4),
        usage: storage_usage(),
        mapped_at_creation: false,
    }))
}

fn check_binding(ctx: &GpuContext, label: &str, bytes: u64) -> Result<(), GpuError> {
    let limit = ctx.device.limits().max_storage_buffer_binding_size;
    if bytes > limit {
        return Err(GpuError::BindingTooLarge {
            what: label.to_string(),
            needed: bytes,
            limit,
        });
    }
    Ok(())
}

/// Copies `len` elements of `buffer` back to the CPU, blocking.
pub fn read_back<T: bytemuck::Pod>(
    ctx: &GpuContext,
    buffer: &wgpu::Buffer,
    len: usize,
) -> Result<Vec<T>, GpuError> {
    let bytes = (len * std::mem::size_of::<T>()) as u64;
    if bytes == 0 {
        return Ok(Vec::new());
    }
    let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, bytes);
    ctx.queue.submit([encoder.finish()]);
    let slice = staging.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.wait()?;
    let what = format!("{bytes} bytes");
    let fail = |message: String| GpuError::Readback {
        what: what.clone(),
        message,
    };
    rx.recv()
        .map_err(|e| fail(e.to_string()))?
        .map_err(|e| fail(e.to_string()))?;
    let view = slice.get_mapped_range().map_err(|e| fail(e.to_string()))?;
    let out = bytemuck::cast_slice::<u8, T>(&view).to_vec();
    drop(view);
    staging.unmap();
    Ok(out)
}

/// True where a word still holds the poison pattern.
pub fn is_poison(bits: u32) -> bool {
    bits == POISON
}
