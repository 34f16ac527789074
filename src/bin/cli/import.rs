//! `import`: a nerfstudio capture with SAM masks and normal images into a dataset
//! (docs/real-data.md).

use std::path::PathBuf;

use anyhow::{Result, bail};
use glam::Vec3;
use ingrid::data::import::table::Plane;
use ingrid::data::import::{ImportSettings, NormalFrame, import};

#[derive(clap::Args)]
pub struct ImportArgs {
    /// The nerfstudio capture folder: transforms.json (`ns-process-data`'s, any of PINHOLE,
    /// SIMPLE_PINHOLE, OPENCV, OPENCV_FISHEYE) and its images.
    #[arg(long)]
    pub capture: PathBuf,
    /// SAM's automatic masks: one folder per image, named after its file stem, holding
    /// metadata.csv and ID.png per mask (segment-anything's scripts/amg.py output).
    #[arg(long)]
    pub sam: PathBuf,
    /// Normal images, one STEM.png per image, encoded (n + 1) / 2 in the camera frame.
    #[arg(long)]
    pub normals: PathBuf,
    /// The camera axes of the normal images.
    #[arg(long, value_enum, default_value_t = NormalFrame::Opengl)]
    pub normal_frame: NormalFrame,
    /// The dataset folder to write (atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Metres per capture unit (COLMAP's poses have no scale: measure one distance).
    #[arg(long, conflicts_with = "metric")]
    pub scale: Option<f32>,
    /// The capture is in metres already (ARKit, Record3D, Polycam, a robot's poses).
    #[arg(long)]
    pub metric: bool,
    /// The table plane A,B,C,D (A x + B y + C z = D, capture coordinates) instead of the
    /// plane found in the capture's sparse points (`ply_file_path`).
    #[arg(long, value_delimiter = ',', num_args = 4)]
    pub table_plane: Option<Vec<f32>>,
    /// Inlier distance of the table plane fit, metres.
    #[arg(long, default_value_t = 0.01)]
    pub plane_tolerance: f32,
    /// Workspace X,Y,Z edges in metres, centred under where the cameras look, from the table
    /// up.
    #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = [0.5, 0.6, 0.3])]
    pub workspace_size: Vec<f32>,
    /// A SAM mask over this fraction of the image is the table, left unlabelled.
    #[arg(long, default_value_t = 0.25)]
    pub table_area: f32,
    /// Every Nth frame becomes an eval frame (0: none; a frame's own `split` wins).
    #[arg(long, default_value_t = 0)]
    pub eval_every: usize,
    /// Replace --out when ingrid wrote it.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn run(args: ImportArgs) -> Result<()> {
    let scale = match (args.scale, args.metric) {
        (Some(s), _) => s,
        (None, true) => 1.0,
        (None, false) => bail!(
            "the capture's scale is unknown: pass --scale (metres per capture unit; e.g. a \
             0.30 m edge that measures 1.2 units in the capture viewer gives 0.25) or --metric"
        ),
    };
    let table_plane = match args.table_plane.as_deref() {
        Some(&[a, b, c, d]) => Some(Plane::from_coefficients([a, b, c, d]).ok_or_else(|| {
            anyhow::anyhow!("--table-plane A,B,C,D needs a non-zero normal (A, B, C)")
        })?),
        Some(_) => bail!("--table-plane takes four numbers A,B,C,D"),
        None => None,
    };
    let settings = ImportSettings {
        capture: args.capture,
        sam: args.sam,
        normals: args.normals,
        normal_frame: args.normal_frame,
        scale,
        table_plane,
        plane_tolerance_m: args.plane_tolerance,
        workspace_size: Vec3::from_slice(&args.workspace_size),
        table_area: args.table_area,
        eval_every: args.eval_every,
    };
    let start = std::time::Instant::now();
    // frames finish on several threads; the bar is made at the first and shared
    let bar = std::sync::Mutex::new(None::<super::progress::Progress>);
    let progress = |done: usize, total: usize| {
        let Ok(mut bar) = bar.lock() else { return };
        bar.get_or_insert_with(|| {
            super::progress::Progress::new("import", total as u64, "frames", 10)
        })
        .set(done as u64, "", || {
            format!("imported {done}/{total} frames")
        });
    };
    let summary = import(&settings, &args.out, args.overwrite, &progress)?;
    drop(bar.into_inner()); // the bar is cleared before the result is printed
    let secs = start.elapsed().as_secs_f64();
    super::output::result(&summary, || {
        println!(
            "wrote {} ({} frames from a {} capture, focal zoom {:.3}, {:.1} SAM masks per \
             frame) in {secs:.1} s",
            summary.out.display(),
            summary.frames,
            summary.camera_model,
            summary.focal_scale,
            summary.masks_per_frame
        );
        if let Some(f) = summary.table_inliers {
            println!(
                "table plane: {:.0}% of the sparse points within {} m",
                100.0 * f,
                settings.plane_tolerance_m
            );
        }
        let out = summary.out.display();
        println!(
            "next: ingrid-gpu check-data {out}; ingrid-gpu preview --data {out} --out sheet.png"
        );
    })
}
