//! The commands before the interaction that print a stage's result: `tree` and `plan`.

use std::path::Path;

use anyhow::Result;
use ingrid::artifact;
use ingrid::data::Dataset;

use super::print_removed;

pub fn tree_command(
    run: &Path,
    data: Option<&Path>,
    settings: &ingrid::pipeline::TreeStageSettings,
    overwrite: bool,
) -> Result<()> {
    // open the dataset first: a bad --data fails before any work or output
    let data = data.map(Dataset::open).transpose()?;
    let start = std::time::Instant::now();
    let stage = ingrid::pipeline::run_tree_stage(run, settings, overwrite)?;
    print_removed(&stage.removed, ingrid::pipeline::Rewrite::Tree);
    if stage.extracted_points {
        eprintln!(
            "extracted {} surface points from the field -> {}",
            stage.points.positions.len(),
            run.join(artifact::POINTS).display()
        );
    }
    for l in &stage.levels {
        eprintln!(
            "{:>6}: {} clusters, {} noise points, HDBSCAN on {} points, {:.2} s{}",
            l.level,
            l.clusters,
            l.noise_points,
            l.sampled_points,
            l.seconds,
            l.note
                .as_ref()
                .map(|n| format!(" ({n})"))
                .unwrap_or_default()
        );
    }
    let tree = &stage.tree;
    print!("{}", tree.to_text());
    println!(
        "{} nodes, {} roots, {} leaves, {} connected components ({:.2} s) -> {}",
        tree.nodes.len(),
        tree.roots.len(),
        tree.leaves().count(),
        tree.components.len(),
        start.elapsed().as_secs_f64(),
        run.join(artifact::TREE).display()
    );
    if let Some(data) = data {
        let eval = ingrid::pipeline::write_tree_eval(run, &data, &stage)?;
        println!(
            "method   instances  precision  recall  mask_recall  (one-to-one: precision recall)"
        );
        for m in &eval.methods {
            println!(
                "{:<8} {:>9}  {:>9}  {:>6}  {:>11}  ({} {})",
                m.method,
                m.instances,
                ingrid::eval::figure(m.precision),
                ingrid::eval::figure(m.recall),
                ingrid::eval::figure(m.mask_recall),
                ingrid::eval::figure(m.precision_one_to_one),
                ingrid::eval::figure(m.recall_one_to_one)
            );
        }
        println!(
            "({} view-object pairs for mask recall) -> {}",
            eval.mask_pairs,
            run.join(artifact::TREE_EVAL).display()
        );
    }
    Ok(())
}

pub fn print_plan(plan: &ingrid::action::ActionPlan) {
    println!(
        "{} actions over {} targets, {} feasible; {} pixels rendered in {:.3} s on {} ({:.0} actions/s; {:.2} s in all)",
        plan.actions,
        plan.leaves.len(),
        plan.feasible_actions,
        plan.work_pixels,
        plan.render_seconds,
        plan.device,
        plan.feasible_actions as f64 / plan.render_seconds.max(1e-9),
        plan.seconds
    );
    if plan.components.is_empty() {
        println!("no feasible action: the tree has no nodes to move");
    }
    for c in &plan.components {
        match (c.node, c.displacement) {
            (Some(node), Some(d)) => println!(
                "component {:?}: move node #{node}{} by {:.0} cm at {:.0} deg (dx {:+.3}, dy {:+.3} m): Q {:.1} (gain {:+.1} over the unmoved scene)",
                c.roots,
                if c.carries.is_empty() {
                    String::new()
                } else {
                    format!(" (carrying {:?})", c.carries)
                },
                100.0 * c.distance_m.unwrap_or(0.0),
                c.direction_deg.unwrap_or(0.0),
                d[0],
                d[1],
                c.q.unwrap_or(0.0),
                c.gain.unwrap_or(0.0)
            ),
            _ => println!(
                "component {:?}: {}",
                c.roots,
                c.reason.as_deref().unwrap_or("no feasible action")
            ),
        }
    }
}
