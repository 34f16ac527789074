//! Pictures the inspector draws on the CPU: dataset frames, label colours, the surface points
//! splatted into a camera, boxes, a heat scale.

use eframe::egui::{self, Color32, ColorImage, Pos2, Stroke, TextureHandle, TextureOptions};
use glam::Vec3;
use ingrid::base::camera::Camera;
use ingrid::base::palette;
use ingrid::data::Dataset;

use super::files::RunFiles;
use super::view::PointColour;

pub fn to_image(size: [usize; 2], rgb: &[u8]) -> ColorImage {
    ColorImage::from_rgb(size, rgb)
}

pub fn labels_image(w: usize, h: usize, labels: &[u16]) -> ColorImage {
    let rgb: Vec<u8> = labels
        .iter()
        .flat_map(|&l| {
            if l == 0 {
                [20, 20, 20]
            } else {
                palette(l as usize)
            }
        })
        .collect();
    to_image([w, h], &rgb)
}

/// Blue to yellow.
pub fn heat(t: f32) -> Color32 {
    let t = t.clamp(0.0, 1.0);
    Color32::from_rgb(
        (40.0 + 215.0 * t) as u8,
        (60.0 + 170.0 * t) as u8,
        (200.0 - 170.0 * t) as u8,
    )
}

pub fn load_frame(
    ctx: &egui::Context,
    d: &Dataset,
    index: usize,
) -> Result<Vec<(String, TextureHandle)>, String> {
    let frame = d
        .frames
        .iter()
        .find(|f| f.index == index)
        .ok_or("no such frame")?;
    let images = d.load_images(frame).map_err(|e| e.to_string())?;
    let k = frame.camera.intrinsics;
    let (w, h) = (k.w as usize, k.h as usize);
    let rgb: Vec<u8> = images.rgb.iter().flatten().copied().collect();
    let normals: Vec<u8> = images
        .normal
        .iter()
        .flat_map(|n| {
            if *n == Vec3::ZERO {
                [0; 3]
            } else {
                ((*n + 1.0) * 127.5).to_array().map(|c| c as u8)
            }
        })
        .collect();
    let mut out = vec![(
        "RGB".to_string(),
        ctx.load_texture(
            format!("rgb{index}"),
            to_image([w, h], &rgb),
            TextureOptions::NEAREST,
        ),
    )];
    for (level, labels) in ["coarse", "mid", "fine"].iter().zip(&images.masks) {
        out.push((
            format!("{level} masks"),
            ctx.load_texture(
                format!("{level}{index}"),
                labels_image(w, h, labels),
                TextureOptions::NEAREST,
            ),
        ));
    }
    out.push((
        "normals".into(),
        ctx.load_texture(
            format!("normals{index}"),
            to_image([w, h], &normals),
            TextureOptions::NEAREST,
        ),
    ));
    Ok(out)
}

/// The surface points splatted into `camera` (nearest point per pixel), coloured by mode;
/// with a selected node, everything else is dimmed.
pub fn points_image(
    files: &RunFiles,
    points: &ingrid::field::points::SurfacePoints,
    camera: &Camera,
    colour: PointColour,
    selected: Option<usize>,
) -> ColorImage {
    let k = camera.intrinsics;
    let n = points.positions.len();
    let mut leaf = vec![None; n];
    let mut level = vec![None; n];
    let mut in_selected = vec![selected.is_none(); n];
    if let Some(tree) = &files.tree {
        for (i, node) in tree.leaves().enumerate() {
            for &p in &node.points {
                leaf[p as usize] = Some(i);
            }
        }
        for node in &tree.nodes {
            let l = ["coarse", "mid", "fine"]
                .iter()
                .position(|x| *x == node.level)
                .unwrap_or(0);
            for &p in &node.points {
                level[p as usize] = Some(level[p as usize].map_or(l, |o: usize| o.max(l)));
            }
        }
        if let Some(s) = selected.filter(|&s| s < tree.nodes.len()) {
            for &p in &tree.nodes[s].points {
                in_selected[p as usize] = true;
            }
        }
    }
    let vis = files.visibility.as_ref();
    let front = ingrid::eval::splat_points(camera, points);
    let rgb: Vec<u8> = front
        .iter()
        .flat_map(|&p| {
            if p == u32::MAX {
                return [255u8; 3];
            }
            let i = p as usize;
            let c = match colour {
                PointColour::Node => leaf[i].map_or([170; 3], palette),
                PointColour::Level => level[i].map_or([170; 3], |l| {
                    [[230, 80, 60], [60, 170, 80], [60, 110, 230]][l]
                }),
                PointColour::Visibility => vis
                    .map(|v| v.values[v.grid.nearest_index(points.positions[i])])
                    .map_or([170; 3], |u| {
                        ingrid::visibility::visibility_color(u.max(0.0), 1.0)
                    }),
            };
            if in_selected[i] {
                c
            } else {
                c.map(|x| 200 + x / 5)
            }
        })
        .collect();
    to_image([k.w as usize, k.h as usize], &rgb)
}

pub fn draw_box(
    painter: &egui::Painter,
    lo: Vec3,
    hi: Vec3,
    to_screen: &dyn Fn(Vec3) -> Option<Pos2>,
    colour: Color32,
) {
    let corner = |i: usize| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    for a in 0..8 {
        for bit in [1, 2, 4] {
            let b = a | bit;
            if b != a
                && let (Some(p), Some(q)) = (to_screen(corner(a)), to_screen(corner(b)))
            {
                painter.line_segment([p, q], Stroke::new(2.0, colour));
            }
        }
    }
}
