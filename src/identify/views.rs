//! Choosing and loading the new views: farthest-point sampling over the training cameras'
//! positions (they sit on the 45-degree circle), and each view's foreground (a pixel labelled
//! at any mask level) max-pooled to the working resolution.

use glam::Vec3;

use super::chamfer::ObservedView;
use crate::base::camera::{Camera, Intrinsics};
use crate::data::{DataError, Dataset, Frame, Split};

/// Why `count` new views starting from the `first`-th training frame cannot be taken from
/// `data`: more views than it has training frames (they would silently be fewer), or a first
/// past them.
pub fn views_problem(data: &Dataset, count: usize, first: usize) -> Option<String> {
    let train = data.frames_in(Split::Train).count();
    if count > train {
        return Some(format!(
            "{count} new views asked for, the dataset has {train} training frames"
        ));
    }
    (first >= train).then(|| {
        format!("first view {first}: the dataset has {train} training frames (0..{train})")
    })
}

/// `count` training frames of `data` spread by farthest-point sampling over camera positions,
/// starting from the `first`-th training frame (trials use different firsts). Frame indices.
pub fn farthest_point_views(data: &Dataset, count: usize, first: usize) -> Vec<usize> {
    let frames: Vec<&Frame> = data.frames_in(Split::Train).collect();
    if frames.is_empty() || count == 0 {
        return Vec::new();
    }
    let eyes: Vec<Vec3> = frames.iter().map(|f| f.camera.eye()).collect();
    let mut chosen = vec![first % frames.len()];
    let mut nearest: Vec<f32> = eyes.iter().map(|e| e.distance(eyes[chosen[0]])).collect();
    while chosen.len() < count.min(frames.len()) {
        let next = (0..eyes.len())
            .max_by(|&a, &b| nearest[a].total_cmp(&nearest[b]))
            .unwrap_or(0);
        chosen.push(next);
        for (n, e) in nearest.iter_mut().zip(&eyes) {
            *n = n.min(e.distance(eyes[next]));
        }
    }
    chosen.into_iter().map(|i| frames[i].index).collect()
}

/// The camera of `frame` at `size` pixels wide (intrinsics scaled).
fn scaled_camera(camera: &Camera, size: u32) -> Camera {
    let k = camera.intrinsics;
    let s = size as f32 / k.w as f32;
    let h = ((k.h as f32 * s).round() as u32).max(1);
    Camera {
        intrinsics: Intrinsics {
            fl_x: k.fl_x * s,
            fl_y: k.fl_y * s,
            cx: k.cx * s,
            cy: k.cy * s,
            w: size,
            h,
        },
        world_from_camera: camera.world_from_camera,
    }
}

/// Loads `frames` of `data` as views at `size` pixels wide. Refuses a view with no foreground
/// and one whose camera does not see the centre of the run's `workspace`.
pub fn load_views(
    data: &Dataset,
    frames: &[usize],
    size: u32,
    workspace: (Vec3, Vec3),
) -> Result<Vec<ObservedView>, DataError> {
    let json = data.root.join("transforms.json");
    let centre = 0.5 * (workspace.0 + workspace.1);
    let mut out = Vec::new();
    for &index in frames {
        let frame = data
            .frames
            .iter()
            .find(|f| f.index == index)
            .ok_or_else(|| DataError::new(&json, "frames", format!("no frame {index}")))?;
        let images = data.load_images(frame)?;
        let full = frame.camera.intrinsics;
        let camera = scaled_camera(&frame.camera, size.min(full.w));
        let k = camera.intrinsics;
        let (u, v, z) = camera.project(centre);
        if !(z > 0.0 && (0.0..k.w as f32).contains(&u) && (0.0..k.h as f32).contains(&v)) {
            return Err(DataError::new(
                &json,
                format!("frames[{index}].transform_matrix"),
                "this camera does not look at the run's workspace (its centre is outside the image)",
            ));
        }
        let mut foreground = vec![false; (k.w * k.h) as usize];
        let (sx, sy) = (full.w as f32 / k.w as f32, full.h as f32 / k.h as f32);
        for y in 0..full.h as usize {
            for x in 0..full.w as usize {
                let i = y * full.w as usize + x;
                if images.masks.iter().any(|m| m[i] > 0) {
                    let (xs, ys) = ((x as f32 / sx) as usize, (y as f32 / sy) as usize);
                    foreground
                        [ys.min(k.h as usize - 1) * k.w as usize + xs.min(k.w as usize - 1)] = true;
                }
            }
        }
        if !foreground.iter().any(|&f| f) {
            return Err(DataError::new(
                &frame.masks[1],
                format!("frames[{index}].mask_paths"),
                "no pixel is labelled at any mask level: this view shows no object",
            ));
        }
        out.push(ObservedView::new(index, camera, foreground));
    }
    Ok(out)
}
