//! `cargo bench --bench adam`: the geometry Adam over the active cells (shaders/adam.wgsl; the feature Adam, adam_blocks.wgsl, is timed in a fit by `fit_step`) against its CPU twin on the tabletop
//! grid of a real fit, by wall clock (`ingrid::bench::adam`). Rows print as Markdown for
//! BENCHMARKS.md.

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let rows = ingrid::bench::adam(&ctx, 5).unwrap_or_else(|e| panic!("{e}"));
    print!("{}", ingrid::bench::BenchRow::table_with_ratio(&rows));
}
