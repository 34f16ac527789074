//! The training pixels of a dataset as rays (normals rotated to the world frame once, at load),
//! their mask labels for the contrastive pairs, and space carving from the masks.

use glam::{Mat3, Vec3};

use super::fit::FitError;
use crate::data::{DataError, Dataset, Frame, Split};
use crate::field::grid::GridParams;
use crate::field::kernels::feature_step::FeaturePair;
use crate::field::kernels::geometry_step::TrainRay;
use crate::gpu::constants::LEVELS;
use crate::rng::Rng;

/// All training pixels as rays, normals rotated to the world frame once.
pub struct TrainingRays {
    /// Frame after frame, each row-major.
    pub rays: Vec<TrainRay>,
    pub labelled: usize,
    /// Indices into `rays` of the labelled ones.
    pub labelled_rays: Vec<u32>,
    /// The camera of each training frame, in the order of `rays`.
    pub cameras: Vec<crate::base::Camera>,
    /// Per frame: its first ray, and its labelled pixels per level grouped by label.
    pub frames: Vec<FrameLabels>,
}

/// The labelled pixels of one training frame at each level, grouped by label, for sampling
/// contrastive pairs.
pub struct FrameLabels {
    pub first_ray: usize,
    /// Per level: pixel indices sorted by label, and (label, start, end) spans into them.
    pub levels: [LabelIndex; LEVELS as usize],
}

#[derive(Default)]
pub struct LabelIndex {
    pub pixels: Vec<u32>,
    pub labels: Vec<u16>,
    pub spans: Vec<(u16, u32, u32)>,
}

impl LabelIndex {
    fn new(labels: &[u16]) -> Self {
        let mut pixels: Vec<u32> = (0..labels.len() as u32)
            .filter(|&i| labels[i as usize] > 0)
            .collect();
        pixels.sort_by_key(|&i| labels[i as usize]);
        let sorted: Vec<u16> = pixels.iter().map(|&i| labels[i as usize]).collect();
        let mut spans = Vec::new();
        let mut start = 0;
        for k in 1..=sorted.len() {
            if k == sorted.len() || sorted[k] != sorted[start] {
                spans.push((sorted[start], start as u32, k as u32));
                start = k;
            }
        }
        Self {
            pixels,
            labels: sorted,
            spans,
        }
    }
}

/// World rays through every pixel of `frame` (origin, unit direction, planar-depth factor).
pub fn frame_rays(frame: &Frame) -> Vec<(Vec3, Vec3, f32)> {
    let k = frame.camera.intrinsics;
    let mut out = Vec::with_capacity((k.w * k.h) as usize);
    for y in 0..k.h {
        for x in 0..k.w {
            let d_cam = frame.camera.camera_dir(x as f32 + 0.5, y as f32 + 0.5);
            let (o, d) = frame.camera.pixel_ray(x, y);
            out.push((o, d, 1.0 / d_cam.length()));
        }
    }
    out
}

impl TrainingRays {
    pub fn from_dataset(data: &Dataset) -> Result<Self, FitError> {
        use rayon::prelude::*;
        let frames: Vec<&Frame> = data.frames_in(Split::Train).collect();
        let json = data.root.join("transforms.json");
        if frames.is_empty() {
            return Err(
                DataError::new(&json, "frames[].split", "no frame has split \"train\"").into(),
            );
        }
        let per_frame: Vec<(Vec<TrainRay>, [LabelIndex; LEVELS as usize])> = frames
            .par_iter()
            .map(|frame| {
                let images = data.load_images(frame)?;
                let world_from_camera = Mat3::from_mat4(frame.camera.world_from_camera);
                let rays = frame_rays(frame);
                let index = images.masks.each_ref().map(|m| LabelIndex::new(m));
                let rays = rays
                    .iter()
                    .enumerate()
                    .map(|(i, (o, d, _))| {
                        let labelled = images.masks.iter().any(|m| m[i] > 0);
                        let n = images.normal[i];
                        let normal = if n == Vec3::ZERO {
                            Vec3::ZERO
                        } else {
                            (world_from_camera * n).normalize()
                        };
                        TrainRay {
                            origin: o.to_array(),
                            t_min: 0.0,
                            dir: d.to_array(),
                            t_max: f32::MAX,
                            normal: normal.to_array(),
                            labelled: labelled as u32 as f32,
                        }
                    })
                    .collect();
                Ok((rays, index))
            })
            .collect::<Result<_, DataError>>()?;
        let mut rays = Vec::new();
        let mut labels = Vec::new();
        for (frame_rays, levels) in per_frame {
            labels.push(FrameLabels {
                first_ray: rays.len(),
                levels,
            });
            rays.extend(frame_rays);
        }
        let labelled_rays: Vec<u32> = (0..rays.len() as u32)
            .filter(|&i| rays[i as usize].labelled > 0.5)
            .collect();
        let labelled = labelled_rays.len();
        if labelled == 0 {
            return Err(DataError::new(
                &json,
                "frames[].mask_paths",
                "no training pixel is labelled at any mask level: nothing to fit",
            )
            .into());
        }
        let cameras = frames.iter().map(|f| f.camera).collect();
        Ok(Self {
            rays,
            labelled,
            labelled_rays,
            cameras,
            frames: labels,
        })
    }

    /// A training batch of `n` rays: `labelled_fraction` of them drawn from the labelled rays,
    /// the rest from all rays. The batch holds the rays with an observed normal first, then the
    /// others, each in pixel order (frame, row, column): neighbouring invocations then march
    /// neighbouring rays of similar length, so a SIMD group does not wait on one long ray among
    /// short ones, and mostly rays that need the normal grid or rays that do not. The losses are
    /// sums, so order changes nothing else.
    pub fn sample_batch(
        &self,
        rng: &mut Rng,
        n: usize,
        labelled_fraction: f32,
        out: &mut Vec<TrainRay>,
    ) {
        let from_labelled = (n as f32 * labelled_fraction.clamp(0.0, 1.0)).round() as usize;
        let labelled = &self.labelled_rays;
        let mut picks: Vec<u32> = Vec::with_capacity(n);
        for k in 0..n {
            picks.push(match k < from_labelled {
                true => labelled[rng.below(labelled.len() as u32) as usize],
                false => rng.below(self.rays.len() as u32),
            });
        }
        picks.sort_unstable();
        out.clear();
        let rays = picks.iter().map(|&i| self.rays[i as usize]);
        out.extend(rays.clone().filter(TrainRay::has_normal));
        out.extend(rays.filter(|r| !r.has_normal()));
    }

    /// `per_level` pairs for each level, each level's pairs from one random training view
    /// (INGRID: 256 pairs from one view per level). Half the pairs take their second pixel from
    /// the first one's mask (positives), half from any labelled pixel (mostly negatives).
    pub fn sample_pairs(&self, rng: &mut Rng, per_level: usize, out: &mut Vec<FeaturePair>) {
        out.clear();
        for level in 0..LEVELS as usize {
            let Some(frame) = (0..8)
                .map(|_| &self.frames[rng.below(self.frames.len() as u32) as usize])
                .find(|f| !f.levels[level].pixels.is_empty())
            else {
                continue; // this level labels (almost) nothing: no pairs this step
            };
            let index = &frame.levels[level];
            let n = index.pixels.len() as u32;
            for k in 0..per_level {
                let a = rng.below(n) as usize;
                let b = if k % 2 == 0 {
                    let span = index.spans.partition_point(|s| s.0 < index.labels[a]);
                    let (_, start, end) = index.spans[span];
                    (start + rng.below(end - start)) as usize
                } else {
                    rng.below(n) as usize
                };
                let ray = |i: usize| self.rays[frame.first_ray + index.pixels[i] as usize];
                let (ra, rb) = (ray(a), ray(b));
                out.push(FeaturePair {
                    origin_a: ra.origin,
                    level: level as u32,
                    dir_a: ra.dir,
                    positive: (index.labels[a] == index.labels[b]) as u32,
                    origin_b: rb.origin,
                    _pad0: 0,
                    dir_b: rb.dir,
                    _pad1: 0,
                });
            }
        }
    }

    /// Space carving from the masks: a voxel is empty when at least `min_fraction` of the
    /// training views that see it (it projects inside the image) see background there, since
    /// a background pixel's ray crosses nothing down to the table. Robust to masks that drop a
    /// region in a few views; voxels hidden behind objects are never carved. The kept region is
    /// then grown by one voxel, so pixel-sized silhouette errors do not eat the surface.
    pub fn carve(&self, grid: &GridParams, min_fraction: f32) -> Vec<bool> {
        carved(grid, &self.votes(grid), min_fraction)
    }

    /// The views' visual hull: the voxels at least one view sees that carving keeps. Voxels
    /// no view sees are outside it: nothing in these views can tell what fills them.
    pub fn hull(&self, grid: &GridParams, min_fraction: f32) -> Vec<bool> {
        let votes = self.votes(grid);
        let carved = carved(grid, &votes, min_fraction);
        votes
            .iter()
            .zip(&carved)
            .map(|(&(seen, _), &empty)| seen > 0 && !empty)
            .collect()
    }

    /// Per voxel: how many views see it (it projects inside the image) and how many of them
    /// see background there.
    fn votes(&self, grid: &GridParams) -> Vec<(u32, u32)> {
        use rayon::prelude::*;
        let views: Vec<(glam::Mat4, crate::base::Intrinsics, usize)> = self
            .cameras
            .iter()
            .scan(0, |start, c| {
                let first = *start;
                *start += (c.intrinsics.w * c.intrinsics.h) as usize;
                Some((c.world_from_camera.inverse(), c.intrinsics, first))
            })
            .collect();
        (0..grid.voxel_count())
            .into_par_iter()
            .map(|v| {
                let p = grid.centre(v);
                let (mut seen, mut background) = (0u32, 0u32);
                for (camera_from_world, k, first) in &views {
                    let q = camera_from_world.transform_point3(p);
                    if q.z >= 0.0 {
                        continue;
                    }
                    let (u, w) = (k.cx + k.fl_x * q.x / -q.z, k.cy - k.fl_y * q.y / -q.z);
                    if u < 0.0 || w < 0.0 || u >= k.w as f32 || w >= k.h as f32 {
                        continue;
                    }
                    seen += 1;
                    let pixel = first + (w as usize) * k.w as usize + u as usize;
                    background += (self.rays[pixel].labelled < 0.5) as u32;
                }
                (seen, background)
            })
            .collect()
    }
}

/// Carving from per-voxel `(seen, background)` votes (`TrainingRays::carve`).
fn carved(grid: &GridParams, votes: &[(u32, u32)], min_fraction: f32) -> Vec<bool> {
    let empty: Vec<bool> = votes
        .iter()
        .map(|&(seen, background)| seen > 0 && background as f32 >= min_fraction * seen as f32)
        .collect();
    let [nx, ny, nz] = grid.dims.map(|d| d as i64);
    let kept_near = |v: usize| {
        let (x, y, z) = (v as i64 % nx, (v as i64 / nx) % ny, v as i64 / (nx * ny));
        (-1..=1).any(|dz: i64| {
            (-1..=1).any(|dy: i64| {
                (-1..=1).any(|dx: i64| {
                    let (a, b, c) = (x + dx, y + dy, z + dz);
                    (0..nx).contains(&a)
                        && (0..ny).contains(&b)
                        && (0..nz).contains(&c)
                        && !empty[(a + nx * (b + ny * c)) as usize]
                })
            })
        })
    };
    (0..empty.len())
        .map(|v| empty[v] && !kept_near(v))
        .collect()
}
