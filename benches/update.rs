//! `cargo bench --bench update`: identification (CPU) from 2 and 16 synthetic views. Rows print
//! as Markdown for BENCHMARKS.md. The whole update, split by stage, is timed by `ingrid-gpu
//! update` on real runs (BENCHMARKS.md); finetuning's steps are the fit step's (`ingrid-gpu
//! bench --fit-data`).

fn main() {
    println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
    let rows = ingrid::bench::update(5).unwrap_or_else(|e| panic!("{e}"));
    for row in &rows {
        println!("{}", row.markdown());
    }
}
