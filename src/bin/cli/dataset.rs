//! The dataset commands: `check-data` (validate and summarise) and `preview` (a contact sheet
//! of one frame).

use ingrid::data::Dataset;
use std::path::PathBuf;

use anyhow::{Context, Result};

#[derive(clap::Args)]
pub struct CheckDataArgs {
    /// The dataset folder (holding transforms.json).
    #[arg(required_unless_present = "data")]
    pub dir: Option<PathBuf>,
    /// The dataset folder, spelled as the other commands spell it (instead of DIR).
    #[arg(long, conflicts_with = "dir")]
    pub data: Option<PathBuf>,
}

pub fn check_data(args: CheckDataArgs) -> Result<()> {
    let CheckDataArgs { dir, data } = args;
    let dir = crate::dataset_dir(dir, data)?;
    let summary = ingrid::pipeline::check_dataset(&dir)?;
    if super::output::json() {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!("{}: ok", dir.display());
    println!(
        "  frames: {} train, {} eval, {} x {} px",
        summary.frames_train, summary.frames_eval, summary.width, summary.height
    );
    println!(
        "  workspace: {:?} .. {:?} m",
        summary.workspace_min, summary.workspace_max
    );
    for l in &summary.levels {
        println!(
            "  {:<6} labels per view {}..{} (mean {:.1}), {:.1}% of pixels labelled",
            l.level,
            l.labels_min,
            l.labels_max,
            l.labels_mean,
            100.0 * l.labelled_fraction
        );
    }
    println!(
        "  depth in {} frames, instances in {} frames, {} ground-truth objects",
        summary.frames_with_depth, summary.frames_with_instances, summary.gt_objects
    );
    for w in &summary.warnings {
        println!("  warning: {w}");
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct PreviewArgs {
    /// The dataset folder (holding transforms.json).
    #[arg(required_unless_present = "data")]
    pub dir: Option<PathBuf>,
    /// The dataset folder, spelled as the other commands spell it (instead of DIR).
    #[arg(long, conflicts_with = "dir")]
    pub data: Option<PathBuf>,
    /// Frame index in transforms.json.
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// The PNG to write.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn preview(args: PreviewArgs) -> Result<()> {
    let PreviewArgs {
        dir,
        data,
        frame,
        out,
    } = args;
    let dir = crate::dataset_dir(dir, data)?;
    let data = Dataset::open(&dir)?;
    let f = data.frames.get(frame).with_context(|| {
        format!(
            "--frame {frame}: the dataset has {} frames",
            data.frames.len()
        )
    })?;
    ingrid::data::preview::write_contact_sheet(&data, f, &out)?;
    let result = serde_json::json!({ "out": out, "frame": frame });
    super::output::result(&result, || println!("wrote {}", out.display()))
}
