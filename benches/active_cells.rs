//! `cargo bench --bench active_cells`: the optimiser's cell lists (shaders/active_cells.wgsl) against its CPU twin on the tabletop
//! grid of a real fit, by wall clock (`ingrid::bench::active_cells`). Rows print as Markdown for
//! BENCHMARKS.md.

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let rows = ingrid::bench::active_cells(&ctx, 5).unwrap_or_else(|e| panic!("{e}"));
    print!("{}", ingrid::bench::BenchRow::table_with_ratio(&rows));
}
