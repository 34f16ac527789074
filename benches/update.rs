//! `cargo bench --bench update`: identification (CPU) from 2 and 16 synthetic views, and the
//! finetuning freeze kernel (GPU and CPU twin). Rows print as Markdown for BENCHMARKS.md. The
//! whole update, split by stage, is timed by `ingrid-gpu update` on real runs (BENCHMARKS.md).

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
    let rows = ingrid::bench::update(&ctx, 1 << 20, 5).unwrap_or_else(|e| panic!("{e}"));
    for row in &rows {
        println!("{}", row.markdown());
    }
    let n = rows.len();
    println!(
        "freeze GPU / CPU-twin speed ratio: {:.2}",
        rows[n - 2].per_second / rows[n - 1].per_second
    );
}
