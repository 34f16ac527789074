//! `cargo bench --bench raymarch`: ray marcher samples/s on the GPU and its CPU twin, and the
//! ground-truth renderer's rays/s. Rows print as Markdown for BENCHMARKS.md.

use std::path::Path;

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    let rows = ingrid::bench::raymarch(&ctx, 256, 4, 5).unwrap_or_else(|e| panic!("{e}"));
    print!("{}", ingrid::bench::BenchRow::table_with_ratio(&rows));
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes");
    for scene in ["stacked_cups", "ycb_clutter"] {
        let row = ingrid::bench::render(&scenes.join(format!("{scene}.json")), 256, 10, 3)
            .unwrap_or_else(|e| panic!("{e}"));
        println!("{}", row.markdown());
    }
}
