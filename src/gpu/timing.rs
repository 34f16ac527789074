//! Timestamp queries around compute passes, for benchmarks (never for test assertions).

use super::{GpuContext, GpuError, buffers};

/// Up to `capacity` timed passes; each pass writes a begin and an end timestamp.
pub struct GpuTimer {
    query_set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    capacity: u32,
    used: u32,
    period_ns: f64,
}

impl GpuTimer {
    /// None when the device has no timestamp queries (time on the CPU instead).
    pub fn new(ctx: &GpuContext, capacity: u32) -> Option<Self> {
        if !ctx.has_feature(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let query_set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("timer"),
            ty: wgpu::QueryType::Timestamp,
            count: capacity * 2,
        });
        let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timer resolve"),
            size: capacity as u64 * 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Some(Self {
            query_set,
            resolve,
            capacity,
            used: 0,
            period_ns: ctx.queue.get_timestamp_period() as f64,
        })
    }

    /// Timestamp writes for the next pass; None once full.
    pub fn next_pass(&mut self) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        if self.used == self.capacity {
            return None;
        }
        let i = self.used;
        self.used += 1;
        Some(wgpu::ComputePassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: Some(2 * i),
            end_of_pass_write_index: Some(2 * i + 1),
        })
    }

    /// One timing slot spread over `passes` consecutive passes: the first writes the start, the
    /// last the end (a kernel run once per binding of a split grid is timed as one).
    pub fn spread(
        slot: Option<wgpu::ComputePassTimestampWrites<'_>>,
        pass: usize,
        passes: usize,
    ) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        let slot = slot?;
        Some(wgpu::ComputePassTimestampWrites {
            query_set: slot.query_set,
            beginning_of_pass_write_index: slot.beginning_of_pass_write_index.filter(|_| pass == 0),
            end_of_pass_write_index: slot.end_of_pass_write_index.filter(|_| pass + 1 == passes),
        })
        .filter(|w| {
            w.beginning_of_pass_write_index.is_some() || w.end_of_pass_write_index.is_some()
        })
    }

    /// Records the copy of all timestamps written so far; call before `encoder.finish()`.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        if self.used > 0 {
            encoder.resolve_query_set(&self.query_set, 0..2 * self.used, &self.resolve, 0);
        }
    }

    /// Seconds spent in each timed pass, after the work was submitted.
    pub fn read_seconds(&self, ctx: &GpuContext) -> Result<Vec<f64>, GpuError> {
        let ticks: Vec<u64> = buffers::read_back(ctx, &self.resolve, 2 * self.used as usize)?;
        Ok(ticks
            .chunks_exact(2)
            .map(|t| t[1].saturating_sub(t[0]) as f64 * self.period_ns * 1e-9)
            .collect())
    }
}
