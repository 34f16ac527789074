//! A dataset exported in a real capture's layouts (`data::import::export`) and imported back
//! (`data::import::import`), then both fitted the same way and their figures printed: the
//! round trip of docs/real-data.md at full size.
//!
//! `cargo run --release --example capture_round_trip -- DATA WORK [ITERS]`

use std::path::PathBuf;

use anyhow::{Context, Result};
use ingrid::data::Dataset;
use ingrid::data::import::export::{CaptureFrameOf, export_capture};
use ingrid::data::import::{ImportSettings, NormalFrame, import};
use ingrid::field::train::fit::{self, FitSettings};
use ingrid::field::train::training_rays::TrainingRays;
use ingrid::gpu::GpuContext;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [data, work, rest @ ..] = args.as_slice() else {
        anyhow::bail!("usage: capture_round_trip DATA WORK [ITERS]");
    };
    let iters: u32 = rest.first().map_or(Ok(1000), |s| s.parse())?;
    let (data, work) = (PathBuf::from(data), PathBuf::from(work));
    let direct = Dataset::open(&data)?;
    let frame = CaptureFrameOf::example();
    export_capture(&direct, &work, &frame)?;
    let settings = ImportSettings {
        capture: work.join("capture"),
        sam: work.join("sam"),
        normals: work.join("normals"),
        normal_frame: NormalFrame::Opengl,
        scale: 1.0 / frame.units_per_metre,
        table_plane: None,
        plane_tolerance_m: 0.01,
        workspace_size: direct.workspace_max - direct.workspace_min,
        table_area: 0.25,
        eval_every: 0,
    };
    let start = std::time::Instant::now();
    let summary = import(&settings, &work.join("imported"), false, &|_, _| {})?;
    println!(
        "import: {:.1} s, {summary:?}",
        start.elapsed().as_secs_f64()
    );
    let imported = Dataset::open(&summary.out)?;
    let ctx = GpuContext::new_installing_driver()?;
    let fit_settings = FitSettings {
        iters,
        ..FitSettings::default()
    };
    for (name, data) in [("direct", &direct), ("imported", &imported)] {
        let rays = TrainingRays::from_dataset(data)?;
        let (field, features, report) =
            fit::fit(&ctx, data, &rays, fit_settings, 100, &mut |_, _, _| {})?;
        let geometry = ingrid::eval::fit_figures(&ctx, data, &field, &fit_settings.march())?;
        let accuracy = match &features {
            Some(f) => {
                ingrid::eval::evaluate_features(&ctx, data, &field, f, &fit_settings.march())?
                    .iter()
                    .map(|l| l.nn_accuracy.map_or("null".into(), |a| format!("{a:.3}")))
                    .collect::<Vec<_>>()
                    .join(" / ")
            }
            None => "-".into(),
        };
        println!(
            "{name}: {:.1} s, mask IoU {:.4}, depth L1 {:.2} mm, features {accuracy}",
            report.seconds,
            geometry.mask_iou.context("no eval frame")?,
            1000.0 * geometry.depth_l1_m.context("no depth")?,
        );
    }
    Ok(())
}
