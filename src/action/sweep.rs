//! Scoring actions: every (action, scoring view) becomes a work item over the screen
//! rectangle where the moved leaf is, before or after the move; outside it the image is the
//! unmoved scene's, so Q(a) = sum over views of [base total + sum over the rectangle of
//! (moved - base)], exactly, at a fraction of the pixels. Owns `shaders/sweep.wgsl`;
//! `sweep_cpu` is its twin.

use glam::{Mat4, Vec3};
use rayon::prelude::*;

use super::scene::{Cell, NO_LEAF, SweepScene};
use crate::base::Camera;
use crate::field::FieldError;
use crate::field::grid::GridParams;
use crate::field::ray::clip_to_box;
use crate::gpu::kernel::Kernel;
use crate::gpu::{GpuContext, buffers};

/// Keep in sync with `SweepParams` in shaders/sweep.wgsl (64 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SweepParams {
    grid: GridParams,
    n_items: u32,
    n_pixels: u32,
    step: f32,
    t_stop: f32,
    view_w: u32,
    view_h: u32,
    mode: u32,
    /// u32 words per leaf in the group bitset.
    words: u32,
}
const _: () = assert!(std::mem::size_of::<SweepParams>() == 64);

/// A scoring camera. Keep in sync with `View` in shaders/sweep.wgsl (80 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuView {
    pub world_from_camera: [[f32; 4]; 4],
    pub fl_x: f32,
    pub fl_y: f32,
    pub cx: f32,
    pub cy: f32,
}
const _: () = assert!(std::mem::size_of::<GpuView>() == 80);

impl GpuView {
    pub fn new(c: &Camera) -> Self {
        let k = c.intrinsics;
        Self {
            world_from_camera: c.world_from_camera.to_cols_array_2d(),
            fl_x: k.fl_x,
            fl_y: k.fl_y,
            cx: k.cx,
            cy: k.cy,
        }
    }
}

/// Keep in sync with `Item` in shaders/sweep.wgsl (80 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct WorkItem {
    pub offset: u32,
    pub view: u32,
    pub leaf: u32,
    pub x0: u32,
    pub y0: u32,
    pub w: u32,
    pub h: u32,
    /// Pixels of this rectangle are another item's: they count 0 here.
    pub skip_x0: u32,
    pub skip_y0: u32,
    pub skip_w: u32,
    pub skip_h: u32,
    pub _pad0: u32,
    /// Rays are marched inside this box only (all density, moved or not, lies in it).
    pub lo: [f32; 3],
    pub dx: f32,
    pub hi: [f32; 3],
    pub dy: f32,
}
const _: () = assert!(std::mem::size_of::<WorkItem>() == 80);

impl Default for WorkItem {
    fn default() -> Self {
        Self {
            offset: 0,
            view: 0,
            leaf: NO_LEAF,
            x0: 0,
            y0: 0,
            w: 0,
            h: 0,
            skip_x0: 0,
            skip_y0: 0,
            skip_w: 0,
            skip_h: 0,
            _pad0: 0,
            lo: [-1e9; 3],
            dx: 0.0,
            hi: [1e9; 3],
            dy: 0.0,
        }
    }
}

/// How the sweep renders: sample step and early termination.
#[derive(Debug, Clone, Copy)]
pub struct SweepRender {
    pub step: f32,
    pub t_stop: f32,
    pub view_w: u32,
    pub view_h: u32,
}

/// Screen rectangle (x0, y0, w, h) covering the projections of `boxes`, clipped to the image;
/// the whole image when a corner lies behind the camera; None when empty.
pub fn screen_rect(camera: &Camera, boxes: &[(Vec3, Vec3)]) -> Option<(u32, u32, u32, u32)> {
    let k = camera.intrinsics;
    let (mut lo, mut hi) = (
        glam::Vec2::splat(f32::INFINITY),
        glam::Vec2::splat(f32::NEG_INFINITY),
    );
    for &(a, b) in boxes {
        for c in 0..8 {
            let p = Vec3::new(
                if c & 1 == 0 { a.x } else { b.x },
                if c & 2 == 0 { a.y } else { b.y },
                if c & 4 == 0 { a.z } else { b.z },
            );
            let (u, v, z) = camera.project(p);
            if z <= 1e-4 {
                return Some((0, 0, k.w, k.h));
            }
            lo = lo.min(glam::Vec2::new(u, v));
            hi = hi.max(glam::Vec2::new(u, v));
        }
    }
    let x0 = lo.x.floor().max(0.0) as u32;
    let y0 = lo.y.floor().max(0.0) as u32;
    let x1 = (hi.x.ceil().max(0.0) as u32).min(k.w);
    let y1 = (hi.y.ceil().max(0.0) as u32).min(k.h);
    (x1 > x0 && y1 > y0).then(|| (x0, y0, x1 - x0, y1 - y0))
}

/// Gives each item its `offset` (running sum of w * h); the total work pixels.
pub fn assign_offsets(items: &mut [WorkItem]) -> u32 {
    let mut offset = 0u32;
    for item in items.iter_mut() {
        item.offset = offset;
        offset += item.w * item.h;
    }
    offset
}

/// Items covering every pixel of every view with no leaf: the base images.
pub fn base_items(views: usize, w: u32, h: u32) -> Vec<WorkItem> {
    let mut items: Vec<WorkItem> = (0..views as u32)
        .map(|view| WorkItem {
            view,
            leaf: NO_LEAF,
            w,
            h,
            ..Default::default()
        })
        .collect();
    assign_offsets(&mut items);
    items
}

fn inside(g: &GridParams, p: Vec3) -> bool {
    let q = (p - g.min()) / g.voxel_size + 0.5;
    let dims = Vec3::new(g.dims[0] as f32, g.dims[1] as f32, g.dims[2] as f32);
    q.cmpge(Vec3::ZERO).all() && q.cmplt(dims).all()
}

/// The value of one work pixel: same operations, in the same order, as the kernel.
/// Whether leaf `k`'s move carries the voxels of `owner` (`SweepScene::group_bits` layout).
fn moves(bits: &[u32], words: usize, k: u32, owner: u32) -> bool {
    owner != NO_LEAF
        && k != NO_LEAF
        && (owner as usize) < 32 * words
        && bits[k as usize * words + owner as usize / 32] >> (owner % 32) & 1 == 1
}

#[allow(clippy::too_many_arguments)]
fn pixel_value(
    grid: &GridParams,
    cells: &[Cell],
    bits: &[u32],
    words: usize,
    view: &GpuView,
    item: &WorkItem,
    local: u32,
    r: &SweepRender,
) -> (f32, u32, u32, bool) {
    let px = item.x0 + local % item.w;
    let py = item.y0 + local / item.w;
    let skip = px >= item.skip_x0
        && px < item.skip_x0 + item.skip_w
        && py >= item.skip_y0
        && py < item.skip_y0 + item.skip_h;
    if skip {
        return (0.0, px, py, true);
    }
    let d_cam = Vec3::new(
        (px as f32 + 0.5 - view.cx) / view.fl_x,
        -(py as f32 + 0.5 - view.cy) / view.fl_y,
        -1.0,
    );
    let m = Mat4::from_cols_array_2d(&view.world_from_camera);
    let origin = m.w_axis.truncate();
    let dir = m.transform_vector3(d_cam).normalize();
    let lo = grid.min().max(Vec3::from(item.lo));
    let hi = grid.max().min(Vec3::from(item.hi));
    // samples on the grid's lattice along the ray, whatever the clip box (see the kernel)
    let t_grid = clip_to_box(origin, dir, grid.min(), grid.max()).0.max(0.0);
    let (near, far) = clip_to_box(origin, dir, lo, hi);
    let shift = Vec3::new(item.dx, item.dy, 0.0);
    let (mut transmittance, mut value) = (1.0f32, 0.0f32);
    let mut k = ((near.max(0.0) - t_grid) / r.step).floor().max(0.0);
    loop {
        let t = t_grid + (k + 0.5) * r.step;
        if t >= far {
            break;
        }
        let x = origin + t * dir;
        let c = &cells[grid.nearest_index(x)];
        let move_a = moves(bits, words, item.leaf, c.owner_a);
        let move_b = moves(bits, words, item.leaf, c.owner_b);
        let mut sigma_s = c.sigma_rest;
        let mut unseen_s = c.sigma_rest * (1.0 - c.u_rest);
        if !move_a {
            sigma_s += c.sigma_a;
            unseen_s += c.sigma_a * (1.0 - c.u_a);
        }
        if !move_b {
            sigma_s += c.sigma_b;
            unseen_s += c.sigma_b * (1.0 - c.u_b);
        }
        let (mut sigma_m, mut unseen_m) = (0.0f32, 0.0f32);
        let y = x - shift;
        if item.leaf != NO_LEAF && inside(grid, y) {
            let m = &cells[grid.nearest_index(y)];
            if moves(bits, words, item.leaf, m.owner_a) {
                sigma_m += m.sigma_a;
                unseen_m += m.sigma_a * (1.0 - m.u_a);
            }
            if moves(bits, words, item.leaf, m.owner_b) {
                sigma_m += m.sigma_b;
                unseen_m += m.sigma_b * (1.0 - m.u_b);
            }
        }
        let sigma = sigma_s + sigma_m;
        if sigma > 0.0 {
            let alpha = 1.0 - (-sigma * r.step).exp();
            value += transmittance * alpha * ((unseen_s + unseen_m) / sigma);
            transmittance *= 1.0 - alpha;
        }
        k += 1.0;
        if transmittance < r.t_stop {
            break;
        }
    }
    (value, px, py, false)
}

/// CPU twin: the value of every work pixel of `items` (mode 0 with `base` None, else the
/// difference to `base`, views x h x w).
pub fn sweep_cpu(
    scene: &SweepScene,
    views: &[GpuView],
    items: &[WorkItem],
    base: Option<&[f32]>,
    r: &SweepRender,
) -> Vec<f32> {
    let (bits, words) = (scene.group_bits(), scene.words());
    let bits = &bits;
    items
        .par_iter()
        .flat_map_iter(|item| {
            (0..item.w * item.h).map(move |local| {
                let view = &views[item.view as usize];
                let (v, px, py, skipped) =
                    pixel_value(&scene.grid, &scene.cells, bits, words, view, item, local, r);
                match base {
                    _ if skipped => 0.0,
                    None => v,
                    Some(b) => v - b[((item.view * r.view_h + py) * r.view_w + px) as usize],
                }
            })
        })
        .collect()
}

/// The GPU kernel with the scene's cells and the views uploaded once.
pub struct SweepKernel {
    kernel: Kernel,
}

/// Work pixels per dispatch: bounded output buffers (16 MiB).
pub const PIXELS_PER_DISPATCH: usize = 1 << 22;

impl SweepKernel {
    pub fn new(ctx: &GpuContext) -> Result<Self, FieldError> {
        Ok(Self {
            kernel: Kernel::new(ctx, "sweep")?,
        })
    }

    /// Values of every work pixel of `items` (offsets assigned), as `sweep_cpu`.
    pub fn run(
        &self,
        ctx: &GpuContext,
        scene: &SweepScene,
        views: &[GpuView],
        items: &[WorkItem],
        base: Option<&[f32]>,
        r: &SweepRender,
    ) -> Result<Vec<f32>, FieldError> {
        let cells = buffers::upload(ctx, "cells", &scene.cells)?;
        let groups = buffers::upload(ctx, "groups", &scene.group_bits())?;
        let views_buf = buffers::upload(ctx, "views", views)?;
        let base_buf = buffers::upload(ctx, "base", base.unwrap_or(&[0.0]))?;
        let mut out = Vec::new();
        // dispatch in batches of whole items
        let mut start = 0;
        while start < items.len() {
            let mut end = start;
            let mut pixels = 0usize;
            while end < items.len()
                && (end == start
                    || pixels + (items[end].w * items[end].h) as usize <= PIXELS_PER_DISPATCH)
            {
                pixels += (items[end].w * items[end].h) as usize;
                end += 1;
            }
            let mut batch = items[start..end].to_vec();
            assign_offsets(&mut batch);
            let params = SweepParams {
                grid: scene.grid,
                n_items: batch.len() as u32,
                n_pixels: pixels as u32,
                step: r.step,
                t_stop: r.t_stop,
                view_w: r.view_w,
                view_h: r.view_h,
                mode: base.is_some() as u32,
                words: scene.words() as u32,
            };
            let params = buffers::uniform(ctx, "sweep params", &params);
            let items_buf = buffers::upload(ctx, "items", &batch)?;
            let out_buf = buffers::output(ctx, "sweep values", pixels.max(1) as u64 * 4)?;
            let group = self.kernel.bind(
                ctx,
                0,
                &[
                    &params, &cells, &views_buf, &items_buf, &base_buf, &out_buf, &groups,
                ],
            );
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            self.kernel
                .dispatch_1d(&mut encoder, &[&group], pixels as u32, None);
            ctx.queue.submit([encoder.finish()]);
            out.extend(buffers::read_back::<f32>(ctx, &out_buf, pixels)?);
            start = end;
        }
        Ok(out)
    }
}
