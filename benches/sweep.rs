//! `cargo bench --bench sweep`: the action sweep on oracle scenes (GPU and CPU twin),
//! actions/s and wall time. Rows print as Markdown for BENCHMARKS.md.

use std::path::Path;

fn main() {
    let ctx = ingrid::gpu::GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
    println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes");
    for scene in ["stacked_cups", "mug_behind_box", "ycb_clutter"] {
        let rows = ingrid::bench::sweep(&ctx, &scenes.join(format!("{scene}.json")), 3)
            .unwrap_or_else(|e| panic!("{e}"));
        for row in &rows {
            println!("{}", row.markdown());
        }
        println!(
            "GPU / CPU-twin speed ratio: {:.2}",
            rows[0].per_second / rows[1].per_second
        );
    }
}
