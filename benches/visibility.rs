//! `cargo bench --bench visibility`: the visibility kernel (max over training rays of T at each
//! voxel) against its CPU twin on a tabletop grid, by wall clock. Rows print as Markdown for
//! BENCHMARKS.md.

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let rows = ingrid::bench::visibility(&ctx, 128, 8, 3).unwrap_or_else(|e| panic!("{e}"));
    print!("{}", ingrid::bench::BenchRow::table_with_ratio(&rows));
}
