//! `render-field`: a run's field rendered from a dataset's cameras into a folder of pictures
//! (colour-coded normals, opacity, depth in millimetres, PCA of the features; docs/run-folder.md,
//! "Pictures"), written atomically. The folder may not be or hold the run or the dataset.

use std::path::{Path, PathBuf};

use super::StageError;
use crate::data::{Dataset, DatasetWriter, Split};
use crate::field::raymarch::{MarchSettings, RayMarcher};
use crate::field::render_field::render_frame;
use crate::gpu::GpuContext;

/// Renders `frames` of `data` (default: the first training and the first eval frame) from
/// the field of `run` into `out`; returns the folder written and the frames rendered.
pub fn run_render_field_stage(
    ctx: &GpuContext,
    run: &Path,
    data: &Dataset,
    out: &Path,
    frames: &[usize],
    overwrite: bool,
) -> Result<(PathBuf, Vec<usize>), StageError> {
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
    let march = MarchSettings {
        shift: file.shift,
        ..MarchSettings::for_voxel(file.geometry.grid.voxel_size)
    };
    let writer = DatasetWriter::create(out, overwrite)?;
    for &i in &frames {
        let pictures = render_frame(
            ctx,
            &marcher,
            &file.geometry,
            file.features.as_ref(),
            &march,
            &data.frames[i],
        )?;
        for (name, pixels) in &pictures.images {
            writer.write_rgb(
                &format!("frame_{i:04}_{name}.png"),
                pictures.width,
                pictures.height,
                pixels,
            )?;
        }
        writer.write_u16(
            &format!("frame_{i:04}_depth_mm.png"),
            pictures.width,
            pictures.height,
            &pictures.depth_mm,
        )?;
    }
    Ok((writer.finish()?, frames))
}
