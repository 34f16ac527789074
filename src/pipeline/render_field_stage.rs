//! `render-field`: a run's field rendered from a dataset's cameras into a folder of pictures
//! (colour-coded normals, opacity, depth in millimetres, PCA of the features; docs/run-folder.md,
//! "Pictures"), written atomically. The folder may not be or hold the run or the dataset.

use std::path::{Path, PathBuf};

use super::StageError;
use crate::data::{Dataset, DatasetWriter, Split};
use crate::field::kernels::raymarch::RayMarcher;
use crate::field::render_field::{Palette, render_field};
use crate::gpu::GpuContext;

/// Renders `frames` of `data` (default: the first training and the first eval frame) from
/// the field of `run` into `out`, all on one palette; returns the folder written, the frames
/// rendered and their palette.
pub fn run_render_field_stage(
    ctx: &GpuContext,
    run: &Path,
    data: &Dataset,
    out: &Path,
    frames: &[usize],
    overwrite: bool,
) -> Result<(PathBuf, Vec<usize>, Palette), StageError> {
    crate::data::write::check_not_an_input(out, &[("--run", run), ("--data", &data.root)])?;
    let file = super::load_run_field(run)?;
    let frames: Vec<usize> = if frames.is_empty() {
        [Split::Train, Split::Eval]
            .iter()
            .filter_map(|s| data.frames_in(*s).next().map(|f| f.index))
            .collect()
    } else {
        frames.to_vec()
    };
    if let Some(i) = frames.iter().find(|&&i| i >= data.frames.len()) {
        return Err(StageError::Settings(format!(
            "--frames {i}: the dataset has {} frames",
            data.frames.len()
        )));
    }
    let marcher = RayMarcher::new(ctx)?;
    let march = file.march();
    let writer = DatasetWriter::create(out, overwrite)?;
    let renders = frames
        .iter()
        .map(|&i| {
            let f = &data.frames[i];
            render_field(
                ctx,
                &marcher,
                &file.geometry,
                file.features.as_ref(),
                &march,
                f,
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    // one depth scale and one PCA basis per level for all the frames
    let palette = Palette::of(&renders);
    for (&i, render) in frames.iter().zip(&renders) {
        let pictures = palette.pictures(render);
        let (w, h) = (pictures.width, pictures.height);
        for (name, pixels) in &pictures.images {
            writer.write_rgb(&format!("frame_{i:04}_{name}.png"), w, h, pixels)?;
        }
        writer.write_u16(
            &format!("frame_{i:04}_depth_mm.png"),
            w,
            h,
            &pictures.depth_mm,
        )?;
    }
    let scales = serde_json::to_string_pretty(&palette)
        .map_err(|e| StageError::Settings(format!("the pictures' scales as JSON: {e}")))?;
    writer.write_bytes(SCALES, scales.as_bytes())?;
    Ok((writer.finish()?, frames, palette))
}

/// The scales of the pictures of a render-field folder: `depth_near_m` (white) and
/// `depth_far_m` (black), and per feature level the PCA basis (`mean`, `axes`, and the `range`
/// of each projection mapped to 0..255).
pub const SCALES: &str = "scales.json";
