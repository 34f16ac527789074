//! Pictures of the visibility field from dataset cameras: the density rendered with the
//! visibility composited along each ray, grey where well seen, yellow where unseen
//! (U -> 0), black where the ray hits nothing.

use super::{NOT_OBJECT, VisibilityField};
use crate::data::Frame;
use crate::field::FieldError;
use crate::field::GeometryField;
use crate::field::grid::DenseGrid;
use crate::field::kernels::raymarch::{MarchSettings, RayMarcher};
use crate::field::ray::GpuRay;
use crate::field::train::training_rays::frame_rays;
use crate::gpu::GpuContext;

/// Visibility per voxel for compositing: off-object voxels take the highest visibility of
/// their 6 object neighbours (1 when none), so that a surface sample interpolating between
/// object and empty voxels is not darkened by the empty ones.
fn compositing_grid(vis: &VisibilityField) -> DenseGrid {
    let g = &vis.grid;
    let [nx, ny, nz] = g.dims.map(|d| d as i64);
    let mut data = vis.values.clone();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let v = g.index(x as u32, y as u32, z as u32);
                if vis.values[v] != NOT_OBJECT {
                    continue;
                }
                let mut best: Option<f32> = None;
                for (dx, dy, dz) in [
                    (-1, 0, 0),
                    (1, 0, 0),
                    (0, -1, 0),
                    (0, 1, 0),
                    (0, 0, -1),
                    (0, 0, 1),
                ] {
                    let (a, b, c) = (x + dx, y + dy, z + dz);
                    if (0..nx).contains(&a) && (0..ny).contains(&b) && (0..nz).contains(&c) {
                        let u = vis.values[g.index(a as u32, b as u32, c as u32)];
                        if u >= 0.0 {
                            best = Some(best.map_or(u, |m: f32| m.max(u)));
                        }
                    }
                }
                data[v] = best.unwrap_or(1.0);
            }
        }
    }
    DenseGrid {
        params: *g,
        channels: 1,
        data,
    }
}

/// Colour of visibility `u` in [0, 1]: yellow (unseen) to grey (seen), shaded by `shade`.
pub fn visibility_color(u: f32, shade: f32) -> [u8; 3] {
    let u = u.clamp(0.0, 1.0);
    let unseen = [255.0, 210.0, 0.0];
    let seen = [150.0, 150.0, 150.0];
    std::array::from_fn(|c| ((unseen[c] * (1.0 - u) + seen[c] * u) * shade) as u8)
}

/// One frame's visibility picture, row-major RGB.
pub fn render_visibility(
    ctx: &GpuContext,
    marcher: &RayMarcher,
    field: &GeometryField,
    vis: &VisibilityField,
    march: &MarchSettings,
    frame: &Frame,
) -> Result<Vec<[u8; 3]>, FieldError> {
    let pixels = frame_rays(frame);
    let rays: Vec<GpuRay> = pixels.iter().map(|(o, d, _)| GpuRay::new(*o, *d)).collect();
    let values = compositing_grid(vis);
    let out = marcher.march(ctx, &field.density_grid(), Some(&values), &rays, march)?;
    Ok(out
        .results
        .iter()
        .zip(&out.values)
        .map(|(r, &u)| {
            if r.opacity > 0.5 {
                visibility_color(u / r.opacity, 0.6 + 0.4 * r.opacity.min(1.0))
            } else {
                [0, 0, 0]
            }
        })
        .collect())
}
