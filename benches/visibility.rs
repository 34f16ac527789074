//! `cargo bench --bench visibility`: the visibility kernel (max over training rays of T at each
//! voxel) against its CPU twin on a tabletop grid, by wall clock. Rows print as Markdown for
//! BENCHMARKS.md.

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
    let rows = ingrid::bench::visibility(&ctx, 128, 8, 3).unwrap_or_else(|e| panic!("{e}"));
    for row in &rows {
        println!("{}", row.markdown());
    }
    println!(
        "GPU / CPU-twin speed ratio: {:.2}",
        rows[0].per_second / rows[1].per_second
    );
}
