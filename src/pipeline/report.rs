//! RUN/report.md and its pictures in RUN/report/: before and after (RGB of one eval view),
//! the tree's leaves in colour, the visibility (unseen surface in yellow), the chosen action
//! seen from above, and the updated field's depth; then Tables I and II.

use std::fmt::Write as _;

use glam::Vec3;

use super::eval_stage::EvalReport;
use super::{RunState, StageError};
use crate::artifact;
use crate::base::palette;
use crate::data::{Dataset, DatasetWriter, Split};
use crate::field::GeometryField;
use crate::field::kernels::raymarch::RayMarcher;
use crate::field::render_field::{Palette, render_field};
use crate::gpu::GpuContext;
use crate::visibility::render_visibility;

/// The surface points seen from above (orthographic over the workspace), the target's points
/// in red and an arrow of the displacement.
fn action_picture(state: &RunState, node: Option<usize>, d: Vec3, size: usize) -> Vec<[u8; 3]> {
    let grid = state.field.geometry.grid;
    let (lo, hi) = (grid.min(), grid.max());
    let scale = size as f32 / (hi.x - lo.x).max(hi.y - lo.y);
    let to_px = |p: Vec3| -> (i64, i64) {
        (
            ((p.x - lo.x) * scale) as i64,
            (size as f32 - (p.y - lo.y) * scale) as i64,
        )
    };
    let mut img = vec![[255u8; 3]; size * size];
    let mut put = |(x, y): (i64, i64), c: [u8; 3]| {
        if (0..size as i64).contains(&x) && (0..size as i64).contains(&y) {
            img[y as usize * size + x as usize] = c;
        }
    };
    let target: Vec<bool> = {
        let mut t = vec![false; state.points.positions.len()];
        if let Some(n) = node.filter(|&n| n < state.tree.nodes.len()) {
            for &p in &state.tree.nodes[n].points {
                t[p as usize] = true;
            }
        }
        t
    };
    for (i, &p) in state.points.positions.iter().enumerate() {
        let shade = (120.0 + 400.0 * p.z).min(220.0) as u8;
        put(to_px(p), if target[i] { [220, 30, 30] } else { [shade; 3] });
    }
    let members: Vec<Vec3> = (0..target.len())
        .filter(|&i| target[i])
        .map(|i| state.points.positions[i])
        .collect();
    if !members.is_empty() {
        let c = members.iter().copied().sum::<Vec3>() / members.len() as f32;
        for k in 0..=200 {
            let p = c + d * (k as f32 / 200.0);
            put(to_px(p), [20, 90, 220]);
            put((to_px(p).0 + 1, to_px(p).1), [20, 90, 220]);
        }
        for &p in &members {
            put(to_px(p + d), [240, 150, 150]);
        }
    }
    img
}

fn table1_markdown(r: &EvalReport) -> String {
    let mut views: Vec<usize> = r.table1_means.iter().map(|m| m.views).collect();
    views.dedup();
    let mut methods: Vec<&str> = Vec::new();
    for m in &r.table1_means {
        if !methods.contains(&m.method.as_str()) {
            methods.push(&m.method);
        }
    }
    let mut s = String::from("| method |");
    for metric in ["VSD ↓", "depth L1 (m) ↓", "IoU ↑"] {
        for v in &views {
            let _ = write!(s, " {metric} {v} img |");
        }
    }
    s += " seconds (mean) |\n|---|";
    s += &"---|".repeat(3 * views.len() + 1);
    s += "\n";
    for method in methods {
        let rows: Vec<_> = r
            .table1_means
            .iter()
            .filter(|m| m.method == method)
            .collect();
        let _ = write!(s, "| {method} |");
        for pick in [0, 1, 2] {
            for v in &views {
                match r
                    .table1_spread
                    .iter()
                    .find(|m| m.method == method && m.views == *v)
                {
                    Some(m) => {
                        let x = [m.vsd_bop, m.depth_l1_m, m.mask_iou][pick];
                        let _ = write!(s, " {} |", x.text(4));
                    }
                    None => s += " |",
                }
            }
        }
        let secs = rows.iter().map(|m| m.seconds).sum::<f64>() / rows.len().max(1) as f64;
        let _ = writeln!(s, " {secs:.1} |");
    }
    s
}

/// Table II's identified rows over the trials (each identified from other new views), when
/// there is more than one.
fn table2_spread_markdown(r: &EvalReport) -> String {
    if r.table2_trials.len() < 2 {
        return String::new();
    }
    let mut s = format!(
        "Over {} trials (mean, lowest-highest), each identified from other new views:\n\n| method | precision | recall | mask recall |\n|---|---|---|---|\n",
        r.table2_trials.len()
    );
    for m in &r.table2_spread {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            m.method,
            m.precision.text(3),
            m.recall.text(3),
            m.mask_recall.text(3)
        );
    }
    s + "\n"
}

/// Which connected components INGRID's instances resolved by interaction, which are a guess.
fn components_markdown(r: &EvalReport) -> String {
    let mut s = String::new();
    for c in &r.components {
        let _ = writeln!(
            s,
            "- component of roots {:?}: {} (nodes {:?})",
            c.roots,
            if c.resolved {
                "resolved by interaction"
            } else {
                "not acted on or not resolved: a passive guess, the mid level's nodes"
            },
            c.nodes
        );
    }
    s
}

fn table2_markdown(r: &EvalReport) -> String {
    let mut s = String::from(
        "| method | instances | precision | recall | precision (1:1) | recall (1:1) | mask recall |\n|---|---|---|---|---|---|---|\n",
    );
    for m in &r.table2 {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            m.method,
            m.instances,
            crate::eval::figure(m.precision),
            crate::eval::figure(m.recall),
            crate::eval::figure(m.precision_one_to_one),
            crate::eval::figure(m.recall_one_to_one),
            crate::eval::figure(m.mask_recall)
        );
    }
    s
}

/// Writes RUN/report.md and RUN/report/ (pictures) for `report`; `updated` is INGRID's
/// updated field (the first number of views, trial 0) when it was run.
pub fn write_report(
    ctx: &GpuContext,
    state: &RunState,
    after: &Dataset,
    before: Option<&Dataset>,
    report: &EvalReport,
    updated: Option<&GeometryField>,
) -> Result<std::path::PathBuf, StageError> {
    let run = &state.run;
    let writer = DatasetWriter::replace_own(&run.join("report"))?;
    let marcher = RayMarcher::new(ctx)?;
    let march = state.field.march();
    let pick = |d: &Dataset| {
        d.frames_in(Split::Eval)
            .nth(4)
            .or(d.frames.first())
            .cloned()
    };
    let mut pictures: Vec<(String, String)> = Vec::new();
    if let (Some(b), Some(frame)) = (before, before.and_then(pick)) {
        let k = frame.camera.intrinsics;
        let images = b.load_images(&frame)?;
        writer.write_rgb("before.png", k.w, k.h, &images.rgb)?;
        pictures.push(("before the interaction".into(), "report/before.png".into()));
        let leaves: Vec<&crate::tree::Node> = state.tree.leaves().collect();
        let mut colour = vec![None; state.points.positions.len()];
        for (i, n) in leaves.iter().enumerate() {
            for &p in &n.points {
                colour[p as usize] = Some(palette(i));
            }
        }
        let density = state.field.geometry.density_grid();
        let front =
            crate::eval::rendered_front(ctx, &marcher, &density, &march, &frame, &state.points)?;
        let img: Vec<[u8; 3]> = front
            .iter()
            .map(|&p| match p {
                u32::MAX => [255; 3],
                p => colour[p as usize].unwrap_or([200; 3]),
            })
            .collect();
        writer.write_rgb("leaves.png", k.w, k.h, &img)?;
        pictures.push((
            "the tree's leaves, one colour each".into(),
            "report/leaves.png".into(),
        ));
        let vis = render_visibility(
            ctx,
            &marcher,
            &state.field.geometry,
            &state.visibility,
            &march,
            &frame,
        )?;
        writer.write_rgb("visibility.png", k.w, k.h, &vis)?;
        pictures.push((
            "visibility (yellow: never seen)".into(),
            "report/visibility.png".into(),
        ));
    }
    // the report shows what it can: an unreadable execution.json is a picture without a target
    let execution = super::Run::at(run).execution().ok();
    let moves = execution.as_ref().map(|e| e.moves()).unwrap_or_default();
    let node = moves.first().map(|m| m.node);
    let action = action_picture(
        state,
        node,
        state
            .executed
            .first()
            .map_or(Vec3::ZERO, |e| e.displacement),
        256,
    );
    writer.write_rgb("action.png", 256, 256, &action)?;
    pictures.push((
        "the executed action from above (target in red, its destination in pink)".into(),
        "report/action.png".into(),
    ));
    if let Some(frame) = pick(after) {
        let k = frame.camera.intrinsics;
        let images = after.load_images(&frame)?;
        writer.write_rgb("after.png", k.w, k.h, &images.rgb)?;
        pictures.push(("after the interaction".into(), "report/after.png".into()));
        if let Some(g) = updated {
            // the field before and after the update, and the truth, on one depth scale
            let old = &state.field.geometry;
            let renders = [
                render_field(ctx, &marcher, old, None, &march, &frame)?,
                render_field(ctx, &marcher, g, None, &march, &frame)?,
            ];
            let scale = Palette::of(&renders);
            let [old, new] = renders;
            let mut depths = Vec::new();
            if let Some(truth) = &images.depth {
                // the objects' depth where the truth has object ids, as the fields show them
                let object = |i: usize| images.instance.as_ref().is_none_or(|ids| ids[i] > 0);
                let shown: Vec<bool> = (0..truth.len())
                    .map(|i| truth[i] > 0.0 && object(i))
                    .collect();
                depths.push(("the objects' true", "true_depth.png", truth.clone(), shown));
            }
            for (name, file, r) in [
                ("the field before the update,", "field_depth.png", &old),
                ("INGRID's updated field,", "updated_depth.png", &new),
            ] {
                let shown: Vec<bool> = r.opacity.iter().map(|&o| o > 0.5).collect();
                depths.push((name, file, r.depth_m.clone(), shown));
            }
            let range = match (scale.depth_near_m, scale.depth_far_m) {
                (Some(near), Some(far)) => format!("{near:.3} m (white) to {far:.3} m (black)"),
                _ => "no opaque pixel".into(),
            };
            for (name, file, depth, shown) in depths {
                writer.write_rgb(file, k.w, k.h, &scale.depth_picture(&depth, &shown))?;
                let caption = format!("{name} depth, {range}, same view");
                pictures.push((caption, format!("report/{file}")));
            }
        }
    }
    // an updated run's fit.json is its first fit's; a run without one has no losses to plot
    let history = super::Run::at(run)
        .fit()
        .map(|f| f.report.history)
        .unwrap_or_default();
    for (file, caption, svg) in super::report_plots::report_plots(&history, report) {
        writer.write_bytes(file, svg.as_bytes())?;
        pictures.push((caption.into(), format!("report/{file}")));
    }
    writer.finish()?;
    let mut md = String::from("# INGRID run report\n\n");
    let _ = writeln!(
        md,
        "Run `{}`, after-dataset `{}`, device {}, evaluation took {:.0} s.\n",
        run.display(),
        report.data,
        report.device,
        report.seconds
    );
    // one action per connected component (older files: the one top-level action)
    for m in &moves {
        let ids = m
            .moved_object_ids
            .as_ref()
            .map_or("unknown".into(), |ids| format!("{ids:?}"));
        let _ = writeln!(
            md,
            "Executed action: node {} moved {:.3} m at {:.0} degrees (ground-truth objects {ids}).\n",
            m.node, m.distance_m, m.direction_deg,
        );
    }
    for (caption, path) in &pictures {
        let _ = writeln!(md, "![{caption}]({path})  \n*{caption}*\n");
    }
    let _ = writeln!(
        md,
        "## Table I: geometry on the {} eval views (mean over trials; lowest-highest in brackets)\n\nVSD with tau = {} m, delta = {} m. Unupdated field: VSD {:.4}, depth {:.4} m, IoU {:.3}.\n\n{}",
        report.stale.views,
        report.vsd_tau_m,
        report.vsd_delta_m,
        report.stale.vsd_bop,
        report.stale.depth_l1_m,
        report.stale.mask_iou,
        table1_markdown(report)
    );
    let _ = writeln!(
        md,
        "## Table II: instances (before the interaction)\n\n{}\n{}{}",
        if report.table2.is_empty() {
            "No before-dataset was found (pass `--before`).\n".to_string()
        } else {
            table2_markdown(report)
        },
        table2_spread_markdown(report),
        components_markdown(report)
    );
    let path = run.join(artifact::REPORT);
    crate::atomic::write(&path, md.as_bytes()).map_err(|e| StageError::Run {
        path: path.clone(),
        message: e.to_string(),
    })?;
    Ok(path)
}
