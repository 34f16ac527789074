//! The tabs that only read the run's files: an action's Q table, the instances, the tables.

use eframe::egui::{self, Color32, Stroke, Vec2};

use super::app::Inspector;
use super::pictures::heat;

impl Inspector {
    pub(super) fn action_tab(&mut self, ui: &mut egui::Ui) {
        let Some(a) = self.files.actions.clone() else {
            return;
        };
        let leaves = &a.leaves;
        if leaves.is_empty() {
            ui.label("actions.json has no targets");
            return;
        }
        self.leaf = self.leaf.min(leaves.len() - 1);
        ui.horizontal(|ui| {
            ui.label("target:");
            for (k, n) in leaves.iter().enumerate() {
                if ui
                    .selectable_label(self.leaf == k, format!("#{n}"))
                    .clicked()
                {
                    self.leaf = k;
                    self.selected = Some(*n);
                }
            }
        });
        let table = &a.q_table[self.leaf];
        let dirs: Vec<f64> = a.directions_deg.iter().map(|&d| d.into()).collect();
        let dists: Vec<f64> = a.distances_m.iter().map(|&d| d.into()).collect();
        let values: Vec<f64> = table
            .iter()
            .flatten()
            .flatten()
            .map(|&q| q.into())
            .collect();
        let (lo, hi) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &q| {
                (a.min(q), b.max(q))
            });
        let (rect, _) = ui.allocate_exact_size(Vec2::splat(420.0), egui::Sense::hover());
        let painter = ui.painter_at(rect);
        let centre = rect.center();
        let max_r = 200.0;
        let max_d = dists.iter().copied().fold(0.0, f64::max).max(1e-6);
        let step = 360.0 / dirs.len().max(1) as f64;
        for (i, &dir) in dirs.iter().enumerate() {
            for (j, &dist) in dists.iter().enumerate() {
                let q = table[i][j].map(f64::from);
                let colour = match q {
                    Some(q) => heat(((q - lo) / (hi - lo).max(1e-9)) as f32),
                    None => Color32::from_gray(60),
                };
                let r0 = if j == 0 {
                    0.0
                } else {
                    0.5 * (dists[j - 1] + dist)
                } / max_d
                    * max_r;
                let r1 = if j + 1 < dists.len() {
                    0.5 * (dist + dists[j + 1])
                } else {
                    dist
                } / max_d
                    * max_r;
                let (a0, a1) = (
                    (dir - 0.5 * step).to_radians(),
                    (dir + 0.5 * step).to_radians(),
                );
                let at = |r: f64, a: f64| {
                    centre + Vec2::new((r * a.cos()) as f32, -(r * a.sin()) as f32)
                };
                painter.add(egui::Shape::convex_polygon(
                    vec![at(r0, a0), at(r1, a0), at(r1, a1), at(r0, a1)],
                    colour,
                    Stroke::NONE,
                ));
            }
        }
        // the chosen action of this target's component
        for c in a
            .components
            .iter()
            .filter(|c| c.node == Some(leaves[self.leaf]))
        {
            if let (Some(dir), Some(dist)) = (c.direction_deg, c.distance_m) {
                let (dir, dist) = (f64::from(dir), f64::from(dist));
                let r = dist / max_d * max_r;
                let p = centre
                    + Vec2::new(
                        (r * dir.to_radians().cos()) as f32,
                        -(r * dir.to_radians().sin()) as f32,
                    );
                painter.circle_stroke(p, 7.0, Stroke::new(3.0, Color32::WHITE));
                ui.label(format!(
                    "chosen: {dist:.3} m at {dir:.0} deg, Q {:.1}",
                    c.q.unwrap_or(f32::NAN)
                ));
            }
        }
        ui.label(format!("Q from {lo:.1} (blue) to {hi:.1} (yellow); grey: collides or leaves the workspace; angle = direction, radius = distance"));
    }

    pub(super) fn instances_tab(&self, ui: &mut egui::Ui) {
        let Some(i) = &self.files.instances else {
            return;
        };
        ui.label(format!(
            "converged: {}, Chamfer {:.2} px, views {:?}",
            i.converged, i.chamfer_px, i.views
        ));
        egui::Grid::new("instances").striped(true).show(ui, |ui| {
            for h in ["node", "moved", "translation m", "rotation deg", "error px"] {
                ui.strong(h);
            }
            ui.end_row();
            for x in &i.instances {
                ui.label(x.node.to_string());
                ui.label(x.moved.to_string());
                ui.label(format!("{:.3?}", x.translation_m));
                ui.label(format!("{:.1}", x.rotation_deg));
                ui.label(format!("{:.2}", x.error_px));
                ui.end_row();
            }
        });
        ui.separator();
        ui.label("split history");
        for h in &i.history {
            let errors: Vec<String> = h.errors_px.iter().map(|e| format!("{e:.2}")).collect();
            let split = h
                .split
                .map_or(String::new(), |n| format!(" -> split node {n}"));
            ui.label(format!(
                "instances {:?}: errors [{}] px, Chamfer {:.2} px{split}",
                h.instances,
                errors.join(", "),
                h.chamfer_px
            ));
        }
    }

    pub(super) fn eval_tab(&self, ui: &mut egui::Ui) {
        let Some(e) = &self.files.eval else { return };
        ui.strong("Table I (means over trials)");
        egui::Grid::new("table1").striped(true).show(ui, |ui| {
            for h in [
                "method",
                "views",
                "VSD",
                "depth L1 m",
                "mask IoU",
                "seconds",
            ] {
                ui.strong(h);
            }
            ui.end_row();
            for r in &e.table1_means {
                ui.label(&r.method);
                ui.label(r.views.to_string());
                for v in [r.vsd_bop, r.depth_l1_m, r.mask_iou, r.seconds] {
                    ui.label(format!("{v:.4}"));
                }
                ui.end_row();
            }
        });
        ui.separator();
        ui.strong("Table II");
        egui::Grid::new("table2").striped(true).show(ui, |ui| {
            for h in ["method", "precision", "recall", "mask recall"] {
                ui.strong(h);
            }
            ui.end_row();
            for r in &e.table2 {
                ui.label(&r.method);
                for v in [r.precision, r.recall, r.mask_recall] {
                    ui.label(v.map_or("n/a".into(), |v| format!("{v:.3}")));
                }
                ui.end_row();
            }
        });
    }
}
