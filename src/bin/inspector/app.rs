//! The inspector's window: a side panel (frames, tree, instances, fit) and tabs for every
//! stage of a run; missing artifacts grey their tab out; files are reloaded when they change.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender};
use std::time::{Duration, Instant};

use eframe::egui::{self, Color32, Pos2, Stroke, TextureHandle, TextureOptions, Vec2};
use glam::Vec3;
use ingrid::base::camera::{Camera, Intrinsics};
use ingrid::data::Split;
use ingrid::field::train::fit::FitSettings;
use ingrid::gpu::GpuContext;

use super::files::RunFiles;
use super::pictures::{draw_box, load_frame, points_image, to_image};
pub use super::view::{CameraChoice, PointColour, Tab};
use super::worker::{Layer, Message, RenderRequest, Request};

/// Options from the command line.
pub struct Launch {
    pub dataset: PathBuf,
    pub run: Option<PathBuf>,
    pub tab: Tab,
    /// Save a screenshot here once everything requested has been drawn, then quit.
    pub screenshot: Option<PathBuf>,
}

pub struct Inspector {
    pub(super) launch: Launch,
    pub(super) files: RunFiles,
    pub(super) ctx: Arc<GpuContext>,
    pub(super) requests: Sender<Request>,
    pub(super) messages: Receiver<Message>,
    pub(super) tab: Tab,
    pub(super) frame: usize,
    pub(super) frame_textures: HashMap<usize, Vec<(String, TextureHandle)>>,
    pub(super) camera: CameraChoice,
    pub(super) layer: Layer,
    pub(super) pictures: HashMap<&'static str, (TextureHandle, f64)>,
    /// Slots whose picture is out of date and must be requested again.
    pub(super) stale: Vec<&'static str>,
    pub(super) waiting: usize,
    pub(super) colour: PointColour,
    pub(super) selected: Option<usize>,
    pub(super) leaf: usize,
    pub(super) fit_iters: u32,
    pub(super) fit_overwrite: bool,
    pub(super) fit_status: Option<String>,
    pub(super) status: String,
    pub(super) last_check: Instant,
    pub(super) frames_drawn: u32,
    pub(super) screenshot_sent: bool,
}

impl Inspector {
    pub fn new(ctx: Arc<GpuContext>, launch: Launch, egui_ctx: &egui::Context) -> Self {
        let wake = {
            let c = egui_ctx.clone();
            move || c.request_repaint()
        };
        let (requests, messages) = super::worker::spawn(ctx.clone(), wake);
        let files = RunFiles::load(&launch.dataset, launch.run.as_deref());
        let tab = launch.tab;
        let mut me = Self {
            launch,
            files,
            ctx,
            requests,
            messages,
            tab,
            frame: 0,
            frame_textures: HashMap::new(),
            camera: CameraChoice::Orbit {
                azimuth: 30.0,
                elevation: 45.0,
                radius: 0.6,
            },
            layer: Layer::Depth,
            pictures: HashMap::new(),
            stale: vec!["field", "before", "after"],
            waiting: 0,
            colour: PointColour::Node,
            selected: None,
            leaf: 0,
            fit_iters: FitSettings::default().iters,
            fit_overwrite: false,
            fit_status: None,
            status: String::new(),
            last_check: Instant::now(),
            frames_drawn: 0,
            screenshot_sent: false,
        };
        if let Some(d) = &me.files.dataset
            && let Some(f) = d.frames_in(Split::Eval).next()
        {
            me.camera = CameraChoice::Frame(f.index);
            me.frame = f.index;
        }
        me
    }

    fn available(&self, tab: Tab) -> bool {
        let f = &self.files;
        match tab {
            Tab::Frames => f.dataset.is_some(),
            Tab::Field => f.field.is_some(),
            Tab::Points => f.points.is_some(),
            Tab::Action => f.actions.is_some(),
            Tab::BeforeAfter => f.field.is_some() && f.updated.is_some(),
            Tab::Instances => f.instances.is_some(),
            Tab::Eval => f.eval.is_some(),
        }
    }

    fn current_camera(&self) -> Option<Camera> {
        let d = self.files.dataset.as_ref()?;
        match self.camera {
            CameraChoice::Frame(i) => d.frames.iter().find(|f| f.index == i).map(|f| f.camera),
            CameraChoice::Orbit {
                azimuth,
                elevation,
                radius,
            } => {
                let target = 0.5 * (d.workspace_min + d.workspace_max);
                let (a, e) = (azimuth.to_radians(), elevation.to_radians());
                let eye =
                    target + radius * Vec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
                Some(Camera::look_at(
                    Intrinsics::from_fov(256, 256, 50.0),
                    eye,
                    target,
                ))
            }
        }
    }

    fn request(&mut self, slot: &'static str) {
        let (Some(camera), field) = (
            self.current_camera(),
            match slot {
                "after" => self.files.updated.clone(),
                _ => self.files.field.clone(),
            },
        ) else {
            return;
        };
        let Some(field) = field else { return };
        let visibility = self.files.visibility.clone();
        if self
            .requests
            .send(Request::Render(RenderRequest {
                slot,
                field,
                visibility,
                camera,
                layer: self.layer,
            }))
            .is_ok()
        {
            self.waiting += 1;
        }
    }

    fn poll(&mut self, ctx: &egui::Context) {
        while let Ok(m) = self.messages.try_recv() {
            match m {
                Message::Image {
                    slot,
                    size,
                    rgb,
                    seconds,
                } => {
                    self.waiting = self.waiting.saturating_sub(1);
                    let t = ctx.load_texture(slot, to_image(size, &rgb), TextureOptions::LINEAR);
                    self.pictures.insert(slot, (t, seconds));
                }
                Message::FitProgress {
                    step,
                    total,
                    losses,
                    steps_per_second,
                } => {
                    self.fit_status = Some(format!(
                        "fit {step}/{total} ({steps_per_second:.1} steps/s): mask {:.4}, normal {:.4}, contrastive {:.4}",
                        losses.mask, losses.normal, losses.contrastive
                    ));
                }
                Message::FitDone(r) => {
                    self.fit_status = Some(match r {
                        Ok(p) => format!("fit done -> {}", p.display()),
                        Err(e) => format!("fit failed: {e}"),
                    });
                }
                Message::Error(e) => {
                    self.waiting = self.waiting.saturating_sub(1);
                    self.status = e;
                }
            }
        }
        // reload when the run's files change (a fit or a CLI stage writing them)
        if self.last_check.elapsed() > Duration::from_secs(1) {
            self.last_check = Instant::now();
            if self.files.changed() {
                self.files = RunFiles::load(&self.launch.dataset, self.launch.run.as_deref());
                self.stale = vec!["field", "before", "after"];
            }
        }
        for slot in std::mem::take(&mut self.stale) {
            self.request(slot);
        }
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("ingrid inspector");
        ui.label(format!("data: {}", self.launch.dataset.display()));
        if let Some(r) = &self.launch.run {
            ui.label(format!("run: {}", r.display()));
        }
        ui.label(format!("device: {}", self.ctx.summary.name));
        for p in &self.files.problems {
            ui.colored_label(Color32::LIGHT_RED, p);
        }
        ui.separator();
        ui.collapsing("frames", |ui| {
            let Some(d) = self.files.dataset.clone() else {
                ui.weak("no dataset");
                return;
            };
            egui::ScrollArea::vertical()
                .max_height(160.0)
                .id_salt("frames")
                .show(ui, |ui| {
                    for f in &d.frames {
                        let label = format!("{:04} {:?}", f.index, f.split);
                        if ui.selectable_label(self.frame == f.index, label).clicked() {
                            self.frame = f.index;
                            self.camera = CameraChoice::Frame(f.index);
                            self.stale = vec!["field", "before", "after"];
                        }
                    }
                });
        });
        ui.collapsing("instance tree", |ui| match &self.files.tree {
            None => {
                ui.weak("no tree.json");
            }
            Some(tree) => {
                let roots = tree.roots.clone();
                let tree = tree.clone();
                egui::ScrollArea::vertical()
                    .max_height(220.0)
                    .id_salt("tree")
                    .show(ui, |ui| {
                        for r in roots {
                            self.tree_node(ui, &tree, r);
                        }
                    });
            }
        });
        ui.collapsing("fit from here", |ui| {
            ui.add(egui::Slider::new(&mut self.fit_iters, 50..=6000).text("steps"));
            ui.checkbox(&mut self.fit_overwrite, "replace a fitted run")
                .on_hover_text(
                    "as `fit --overwrite`: the run's field and everything made from it \
                     (points, tree, visibility, plan, execution, update) are removed once the \
                     new field is trained",
                );
            let can = self.files.dataset.is_some() && self.launch.run.is_some();
            if ui
                .add_enabled(can, egui::Button::new("start fit"))
                .clicked()
                && let (Some(d), Some(run)) = (self.files.dataset.clone(), self.launch.run.clone())
            {
                let settings = FitSettings {
                    iters: self.fit_iters,
                    ..FitSettings::default()
                };
                let _ = self.requests.send(Request::Fit {
                    data: d,
                    out: run,
                    settings,
                    overwrite: self.fit_overwrite,
                });
                self.fit_status = Some("fit starting".into());
            }
            if let Some(s) = &self.fit_status {
                ui.label(s);
            }
        });
        if !self.status.is_empty() {
            ui.separator();
            ui.colored_label(Color32::YELLOW, &self.status);
        }
    }

    fn tree_node(&mut self, ui: &mut egui::Ui, tree: &ingrid::tree::Tree, id: usize) {
        let n = &tree.nodes[id];
        let text = format!("#{} {} ({} points)", n.id, n.level, n.point_count);
        if n.children.is_empty() {
            if ui
                .selectable_label(self.selected == Some(id), text)
                .clicked()
            {
                self.selected = Some(id);
            }
            return;
        }
        let r = egui::CollapsingHeader::new(text)
            .id_salt(("node", id))
            .default_open(true)
            .show(ui, |ui| {
                for &c in &n.children {
                    self.tree_node(ui, tree, c);
                }
            });
        if r.header_response.clicked() {
            self.selected = Some(id);
        }
    }

    fn frames_tab(&mut self, ui: &mut egui::Ui) {
        let Some(d) = self.files.dataset.clone() else {
            return;
        };
        let index = self.frame;
        if let std::collections::hash_map::Entry::Vacant(slot) = self.frame_textures.entry(index) {
            match load_frame(ui.ctx(), &d, index) {
                Ok(t) => {
                    slot.insert(t);
                }
                Err(e) => {
                    ui.colored_label(Color32::LIGHT_RED, e);
                    return;
                }
            }
        }
        ui.horizontal_wrapped(|ui| {
            for (name, t) in &self.frame_textures[&index] {
                ui.vertical(|ui| {
                    ui.label(name);
                    ui.image((t.id(), Vec2::splat(256.0)));
                });
            }
        });
    }

    fn camera_controls(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let mut changed = false;
            let orbit = matches!(self.camera, CameraChoice::Orbit { .. });
            if ui.selectable_label(orbit, "orbit").clicked() && !orbit {
                self.camera = CameraChoice::Orbit {
                    azimuth: 30.0,
                    elevation: 45.0,
                    radius: 0.6,
                };
                changed = true;
            }
            if ui
                .selectable_label(!orbit, format!("frame {}", self.frame))
                .clicked()
            {
                self.camera = CameraChoice::Frame(self.frame);
                changed = true;
            }
            if let CameraChoice::Orbit {
                azimuth,
                elevation,
                radius,
            } = &mut self.camera
            {
                changed |= ui
                    .add(egui::Slider::new(azimuth, -180.0..=180.0).text("azimuth"))
                    .changed();
                changed |= ui
                    .add(egui::Slider::new(elevation, 5.0..=89.0).text("elevation"))
                    .changed();
                changed |= ui
                    .add(egui::Slider::new(radius, 0.3..=1.5).text("radius m"))
                    .changed();
            }
            egui::ComboBox::from_label("layer")
                .selected_text(self.layer.name())
                .show_ui(ui, |ui| {
                    for l in Layer::ALL {
                        changed |= ui.selectable_value(&mut self.layer, l, l.name()).changed();
                    }
                });
            if changed {
                self.stale = vec!["field", "before", "after"];
            }
        });
    }

    fn picture(&self, ui: &mut egui::Ui, slot: &str) -> Option<egui::Rect> {
        match self.pictures.get(slot) {
            Some((t, secs)) => {
                let r = ui.image((t.id(), Vec2::splat(384.0))).rect;
                ui.weak(format!("rendered on the GPU in {:.2} s", secs));
                Some(r)
            }
            None => {
                ui.weak("rendering ...");
                None
            }
        }
    }

    fn points_tab(&mut self, ui: &mut egui::Ui) {
        self.camera_controls(ui);
        ui.horizontal(|ui| {
            for (c, name) in [
                (PointColour::Node, "by tree leaf"),
                (PointColour::Level, "by level"),
                (PointColour::Visibility, "by visibility"),
            ] {
                ui.selectable_value(&mut self.colour, c, name);
            }
        });
        let (Some(points), Some(camera)) = (self.files.points.clone(), self.current_camera())
        else {
            return;
        };
        let image = points_image(&self.files, &points, &camera, self.colour, self.selected);
        let t = ui
            .ctx()
            .load_texture("points", image, TextureOptions::NEAREST);
        let rect = ui.image((t.id(), Vec2::splat(512.0))).rect;
        let scale = 512.0 / camera.intrinsics.w as f32;
        let to_screen = |p: Vec3| -> Option<Pos2> {
            let (u, v, z) = camera.project(p);
            (z > 0.0).then(|| rect.min + Vec2::new(u, v) * scale)
        };
        let painter = ui.painter_at(rect);
        if let (Some(id), Some(tree)) = (self.selected, &self.files.tree) {
            let (lo, hi) = tree.nodes[id].bbox();
            draw_box(&painter, lo, hi, &to_screen, Color32::YELLOW);
            ui.label(format!(
                "node {id}: box {:.3?} .. {:.3?} m",
                lo.to_array(),
                hi.to_array()
            ));
        }
        // the chosen action of each component, as an arrow from the target's centroid
        if let (Some(a), Some(tree)) = (&self.files.actions, &self.files.tree) {
            for c in &a.components {
                let (Some(node), Some(d)) = (c.node, c.displacement) else {
                    continue;
                };
                let Some(n) = tree.nodes.get(node) else {
                    continue;
                };
                let from = Vec3::from(n.centroid);
                let to = from + Vec3::new(d[0], d[1], 0.0);
                if let (Some(p), Some(q)) = (to_screen(from), to_screen(to)) {
                    painter.arrow(p, q - p, Stroke::new(3.0, Color32::from_rgb(40, 120, 255)));
                }
            }
        }
    }

    fn before_after_tab(&mut self, ui: &mut egui::Ui) {
        self.camera_controls(ui);
        ui.horizontal(|ui| {
            ui.vertical(|ui| {
                ui.label("before (field.safetensors)");
                self.picture(ui, "before");
            });
            ui.vertical(|ui| {
                ui.label("after (update/field.safetensors)");
                self.picture(ui, "after");
            });
        });
    }

    fn maybe_screenshot(&mut self, ctx: &egui::Context) {
        let Some(path) = self.launch.screenshot.clone() else {
            return;
        };
        self.frames_drawn += 1;
        let ready = self.waiting == 0 && self.frames_drawn > 5;
        if ready && !self.screenshot_sent {
            self.screenshot_sent = true;
            let c = ctx.clone();
            ctx.send_viewport_cmd(egui::ViewportCommand::Screenshot(
                egui::ScreenshotCallback::new(move |image| {
                    let [w, h] = image.size;
                    let rgba: Vec<u8> = image.pixels.iter().flat_map(|p| p.to_array()).collect();
                    if let Err(e) = image::save_buffer(
                        &path,
                        &rgba,
                        w as u32,
                        h as u32,
                        image::ColorType::Rgba8,
                    ) {
                        eprintln!("error: {}: {e}", path.display());
                    }
                    c.send_viewport_cmd(egui::ViewportCommand::Close);
                }),
            ));
        }
        ctx.request_repaint();
    }
}

impl eframe::App for Inspector {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.poll(&ctx);
        egui::Panel::left("side")
            .default_size(300.0)
            .show(ui, |ui| self.side_panel(ui));
        egui::CentralPanel::default_margins().show(ui, |ui| {
            ui.horizontal(|ui| {
                for t in Tab::ALL {
                    let on = self.available(t);
                    if ui
                        .add_enabled(on, egui::Button::selectable(self.tab == t, t.name()))
                        .clicked()
                    {
                        self.tab = t;
                        self.stale = vec!["field", "before", "after"];
                    }
                }
            });
            ui.separator();
            if !self.available(self.tab) {
                ui.weak(format!(
                    "nothing to show for {} yet: the run has no such file",
                    self.tab.name()
                ));
                return;
            }
            egui::ScrollArea::both().show(ui, |ui| match self.tab {
                Tab::Frames => self.frames_tab(ui),
                Tab::Field => {
                    self.camera_controls(ui);
                    self.picture(ui, "field");
                }
                Tab::Points => self.points_tab(ui),
                Tab::Action => self.action_tab(ui),
                Tab::BeforeAfter => self.before_after_tab(ui),
                Tab::Instances => self.instances_tab(ui),
                Tab::Eval => self.eval_tab(ui),
            });
        });
        self.maybe_screenshot(&ctx);
    }
}
