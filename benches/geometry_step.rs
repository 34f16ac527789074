//! `cargo bench --bench geometry_step`: the fused geometry step (shaders/geometry_step.wgsl) against its CPU twin on the tabletop
//! grid of a real fit, by wall clock (`ingrid::bench::geometry_step`). Rows print as Markdown for
//! BENCHMARKS.md.

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let rows = ingrid::bench::geometry_step(&ctx, 5).unwrap_or_else(|e| panic!("{e}"));
    print!("{}", ingrid::bench::BenchRow::table_with_ratio(&rows));
}
