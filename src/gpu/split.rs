//! A grid too large for one storage binding, split across `MAX_SPLIT_BINDINGS` buffers.
//!
//! The logical array of f32 is cut into chunks of `chunk_len` elements, each a whole number of
//! `block`s (one voxel's channels), so a voxel never straddles two bindings. Element `i` lives in
//! chunk `i / chunk_len` at `i % chunk_len`; WGSL side: shaders/shared/split.wgsl. Unused
//! bindings get distinct 16-byte dummies, since a pipeline's every binding must be bound.

use super::constants::MAX_SPLIT_BINDINGS;
use super::{GpuContext, GpuError, buffers};

/// How a logical array is split: `used` chunks of `chunk_len` elements (the last may be short).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitLayout {
    pub len: usize,
    pub chunk_len: usize,
    pub used: usize,
}

impl SplitLayout {
    /// The fewest chunks of whole `block`s whose bytes fit in `max_bytes` each.
    pub fn new(what: &str, len: usize, block: usize, max_bytes: u64) -> Result<Self, GpuError> {
        let blocks = len.div_ceil(block.max(1)).max(1);
        let blocks_per_chunk_max = (max_bytes / (4 * block.max(1) as u64)) as usize;
        let used = blocks.div_ceil(blocks_per_chunk_max.max(1));
        if blocks_per_chunk_max == 0 || used > MAX_SPLIT_BINDINGS as usize {
            return Err(GpuError::BindingTooLarge {
                what: format!("{what} (split across at most {MAX_SPLIT_BINDINGS} bindings)"),
                needed: len as u64 * 4,
                limit: max_bytes * MAX_SPLIT_BINDINGS as u64,
            });
        }
        Ok(Self {
            len,
            chunk_len: blocks.div_ceil(used) * block.max(1),
            used,
        })
    }

    /// The largest storage binding the device takes (also within its largest buffer).
    pub fn device_limit(ctx: &GpuContext) -> u64 {
        let limits = ctx.device.limits();
        limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size)
    }

    /// Element range of chunk `c`.
    pub fn range(&self, c: usize) -> std::ops::Range<usize> {
        let start = (c * self.chunk_len).min(self.len);
        start..((c + 1) * self.chunk_len).min(self.len)
    }
}

/// The buffers of one split array.
pub struct SplitBuffer {
    pub layout: SplitLayout,
    /// Exactly `MAX_SPLIT_BINDINGS` buffers, the unused ones dummies.
    pub chunks: Vec<wgpu::Buffer>,
}

impl SplitBuffer {
    pub fn upload(
        ctx: &GpuContext,
        label: &str,
        layout: SplitLayout,
        data: &[f32],
    ) -> Result<Self, GpuError> {
        Self::build(layout, |c| {
            buffers::upload(ctx, label, &data[layout.range(c)])
        })
    }

    pub fn zeroed(ctx: &GpuContext, label: &str, layout: SplitLayout) -> Result<Self, GpuError> {
        Self::build(layout, |c| {
            buffers::zeroed(ctx, label, layout.range(c).len() as u64 * 4)
        })
    }

    fn build(
        layout: SplitLayout,
        mut make: impl FnMut(usize) -> Result<wgpu::Buffer, GpuError>,
    ) -> Result<Self, GpuError> {
        // Chunks past `used` have empty ranges: `buffers` turns those into 16-byte dummies.
        let chunks = (0..MAX_SPLIT_BINDINGS as usize)
            .map(&mut make)
            .collect::<Result<_, _>>()?;
        Ok(Self { layout, chunks })
    }

    /// Overwrites the contents with `data` (the whole, unsplit array), chunk by chunk.
    pub fn write(&self, ctx: &GpuContext, data: &[f32]) {
        for (c, chunk) in self.chunks.iter().enumerate().take(self.layout.used) {
            let part = &data[self.layout.range(c)];
            ctx.queue.write_buffer(chunk, 0, bytemuck::cast_slice(part));
        }
    }

    pub fn bindings(&self) -> Vec<&wgpu::Buffer> {
        self.chunks.iter().collect()
    }

    pub fn read_back(&self, ctx: &GpuContext) -> Result<Vec<f32>, GpuError> {
        let mut out = Vec::with_capacity(self.layout.len);
        for (c, chunk) in self.chunks.iter().enumerate().take(self.layout.used) {
            out.extend(buffers::read_back::<f32>(
                ctx,
                chunk,
                self.layout.range(c).len(),
            )?);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_hold_whole_blocks_and_cover_the_array() {
        // 10 blocks of 6 floats, 100 bytes per binding: 4 blocks per chunk at most -> 3 chunks.
        let l = SplitLayout::new("grid", 60, 6, 100).unwrap();
        assert_eq!((l.used, l.chunk_len % 6), (3, 0));
        assert!(l.chunk_len * 4 <= 100);
        let covered: usize = (0..4).map(|c| l.range(c).len()).sum();
        assert_eq!(covered, 60);
        assert!(l.range(3).is_empty());
        // One binding when it fits.
        assert_eq!(SplitLayout::new("grid", 60, 6, 1 << 20).unwrap().used, 1);
        // More than MAX_SPLIT_BINDINGS chunks: a clear error.
        let err = SplitLayout::new("feature grid", 6000, 6, 100)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("feature grid") && err.contains("bindings"),
            "{err}"
        );
    }
}
