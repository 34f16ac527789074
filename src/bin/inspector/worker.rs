//! GPU work off the UI thread: renders of the field from a camera, and a fit, on the engine's
//! device (shared with the window). The UI sends requests and polls for messages, so it never
//! waits on the GPU.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

use ingrid::artifact;
use ingrid::base::camera::Camera;
use ingrid::data::{Dataset, Frame, Split};
use ingrid::field::io::FieldFile;
use ingrid::field::kernels::raymarch::RayMarcher;
use ingrid::field::render_field::render_frame;
use ingrid::field::train::fit::{FitSettings, StepLosses};
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::gpu::GpuContext;
use ingrid::visibility::{VisibilityField, render_visibility};

/// What the field view shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layer {
    Depth,
    Normals,
    Opacity,
    Coarse,
    Mid,
    Fine,
    Visibility,
}

impl Layer {
    pub const ALL: [Layer; 7] = [
        Layer::Depth,
        Layer::Normals,
        Layer::Opacity,
        Layer::Coarse,
        Layer::Mid,
        Layer::Fine,
        Layer::Visibility,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            Layer::Depth => "depth",
            Layer::Normals => "normal",
            Layer::Opacity => "opacity",
            Layer::Coarse => "coarse",
            Layer::Mid => "mid",
            Layer::Fine => "fine",
            Layer::Visibility => "visibility",
        }
    }
}

pub struct RenderRequest {
    /// Which picture slot the result fills (the field view, before, after).
    pub slot: &'static str,
    pub field: Arc<FieldFile>,
    pub visibility: Option<Arc<VisibilityField>>,
    pub camera: Camera,
    pub layer: Layer,
}

pub enum Request {
    Render(RenderRequest),
    Fit {
        data: Arc<Dataset>,
        out: PathBuf,
        settings: FitSettings,
        /// Replace a fitted run and everything made from it (`fit --overwrite`).
        overwrite: bool,
    },
}

pub enum Message {
    Image {
        slot: &'static str,
        size: [usize; 2],
        rgb: Vec<u8>,
        seconds: f64,
    },
    FitProgress {
        step: u32,
        total: u32,
        losses: StepLosses,
        steps_per_second: f64,
    },
    FitDone(Result<PathBuf, String>),
    Error(String),
}

/// A frame-shaped camera for the ray marcher's picture functions.
fn frame_of(camera: Camera) -> Frame {
    Frame {
        index: 0,
        split: Split::Eval,
        camera,
        rgb: PathBuf::new(),
        normal: PathBuf::new(),
        masks: [PathBuf::new(), PathBuf::new(), PathBuf::new()],
        depth: None,
        instance: None,
    }
}

fn render(ctx: &GpuContext, marcher: &RayMarcher, r: &RenderRequest) -> Result<Vec<u8>, String> {
    let march = r.field.march();
    let frame = frame_of(r.camera);
    let pixels = if r.layer == Layer::Visibility {
        let vis = r
            .visibility
            .as_ref()
            .ok_or("no visibility.safetensors in the run")?;
        render_visibility(ctx, marcher, &r.field.geometry, vis, &march, &frame)
            .map_err(|e| e.to_string())?
    } else {
        let pictures = render_frame(
            ctx,
            marcher,
            &r.field.geometry,
            r.field.features.as_ref(),
            &march,
            &frame,
        )
        .map_err(|e| e.to_string())?;
        pictures
            .images
            .into_iter()
            .find(|(n, _)| *n == r.layer.name())
            .map(|(_, p)| p)
            .ok_or_else(|| format!("the field has no {} layer (no features?)", r.layer.name()))?
    };
    Ok(pixels.into_iter().flatten().collect())
}

/// Trains a field on `data` into the run `out` (field.safetensors and fit.json, as `fit`
/// writes them; a fitted run is refused unless `overwrite`), reporting progress through `send`.
fn run_fit(
    ctx: &GpuContext,
    data: &Dataset,
    out: &std::path::Path,
    settings: FitSettings,
    overwrite: bool,
    send: &dyn Fn(Message),
) -> Result<PathBuf, String> {
    let rays = TrainingRays::from_dataset(data).map_err(|e| e.to_string())?;
    let mut progress = |step, losses: &_, sps| {
        send(Message::FitProgress {
            step,
            total: settings.iters,
            losses: *losses,
            steps_per_second: sps,
        })
    };
    ingrid::pipeline::run_fit_stage(
        ctx,
        data,
        &rays,
        out,
        settings,
        overwrite,
        25,
        &mut progress,
    )
    .map_err(|e| e.to_string())?;
    Ok(out.join(artifact::FIELD))
}

/// Starts the worker thread; requests go in, messages come out (`wake` is called after each,
/// to repaint the UI). A fit runs on a thread of its own.
pub fn spawn(
    ctx: Arc<GpuContext>,
    wake: impl Fn() + Send + Clone + 'static,
) -> (Sender<Request>, Receiver<Message>) {
    let (req_tx, req_rx) = channel::<Request>();
    let (msg_tx, msg_rx) = channel::<Message>();
    std::thread::spawn(move || {
        let marcher = match RayMarcher::new(&ctx) {
            Ok(m) => m,
            Err(e) => {
                let _ = msg_tx.send(Message::Error(e.to_string()));
                return;
            }
        };
        let send = |m: Message| {
            let _ = msg_tx.send(m);
            wake();
        };
        while let Ok(request) = req_rx.recv() {
            match request {
                Request::Render(r) => {
                    // only the latest request per slot matters
                    let start = std::time::Instant::now();
                    let k = r.camera.intrinsics;
                    match render(&ctx, &marcher, &r) {
                        Ok(rgb) => send(Message::Image {
                            slot: r.slot,
                            size: [k.w as usize, k.h as usize],
                            rgb,
                            seconds: start.elapsed().as_secs_f64(),
                        }),
                        Err(e) => send(Message::Error(e)),
                    }
                }
                Request::Fit {
                    data,
                    out,
                    settings,
                    overwrite,
                } => {
                    // its own thread: renders go on while it trains
                    let (ctx, tx, wake) = (ctx.clone(), msg_tx.clone(), wake.clone());
                    std::thread::spawn(move || {
                        let send = |m: Message| {
                            let _ = tx.send(m);
                            wake();
                        };
                        let result = run_fit(&ctx, &data, &out, settings, overwrite, &send);
                        send(Message::FitDone(result));
                    });
                }
            }
        }
    });
    (req_tx, msg_rx)
}
