//! `cargo bench --bench tree`: clustering and tree time against point count (10k, 100k, 1M
//! oracle surface points of ycb_clutter). Rows print as Markdown for BENCHMARKS.md.

use std::path::Path;

fn main() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/ycb_clutter.json");
    println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
    let rows = ingrid::bench::tree(&scene, &[10_000, 100_000, 1_000_000])
        .unwrap_or_else(|e| panic!("{e}"));
    for row in &rows {
        println!("{}", row.markdown());
    }
}
