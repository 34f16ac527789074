//! `ingrid-inspector DATASET_DIR [RUN_DIR]`: the egui desktop inspector (cargo feature
//! `inspector`). It opens the engine's GPU device and hands it to the window, so renders of the
//! field and the window share one device.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Result, bail};
use clap::Parser;
use eframe::egui;
use ingrid::gpu::GpuContext;

#[path = "inspector/app.rs"]
mod app;
#[path = "inspector/files.rs"]
mod files;
#[path = "inspector/panels.rs"]
mod panels;
#[path = "inspector/pictures.rs"]
mod pictures;
#[path = "inspector/view.rs"]
mod view;
#[path = "inspector/worker.rs"]
mod worker;

#[derive(Parser)]
#[command(
    name = "ingrid-inspector",
    version,
    about = "See every stage of an INGRID run"
)]
struct Args {
    /// A dataset folder (transforms.json).
    dataset: PathBuf,
    /// A run folder; whatever it holds is shown, and it is reloaded when files change.
    run: Option<PathBuf>,
    /// The tab shown first: frames, field, points, action, before, instances, eval.
    #[arg(long, default_value = "frames")]
    tab: String,
    /// Save a screenshot (PNG) once the first pictures are drawn, then quit (tests, README).
    #[arg(long)]
    screenshot: Option<PathBuf>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let Some(tab) = app::Tab::parse(&args.tab) else {
        bail!(
            "--tab {}: expected one of frames, field, points, action, before, instances, eval",
            args.tab
        );
    };
    let ctx = Arc::new(GpuContext::new_installing_driver()?);
    let mut options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1400.0, 900.0])
            .with_title("ingrid inspector"),
        ..Default::default()
    };
    options.wgpu_options.wgpu_setup =
        egui_wgpu::WgpuSetup::Existing(egui_wgpu::WgpuSetupExisting {
            instance: ctx.instance.clone(),
            adapter: ctx.adapter.clone(),
            device: ctx.device.clone(),
            queue: ctx.queue.clone(),
        });
    let launch = app::Launch {
        dataset: args.dataset,
        run: args.run,
        tab,
        screenshot: args.screenshot,
    };
    eframe::run_native(
        "ingrid inspector",
        options,
        Box::new(move |cc| Ok(Box::new(app::Inspector::new(ctx, launch, &cc.egui_ctx)))),
    )
    .map_err(|e| anyhow::anyhow!("the window could not open: {e}"))
}
