//! `cargo bench --bench robot`: Panda IK solves/s and RRT-Connect planning time per query.

fn main() {
    println!("| benchmark | device | work | median | throughput |\n|---|---|---|---|---|");
    for row in ingrid::bench::robot(9) {
        println!("{}", row.markdown());
    }
}
