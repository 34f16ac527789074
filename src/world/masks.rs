//! The SAM-like mask simulator: three label images per view (fine = parts, mid = objects with
//! touching look-alikes merged, coarse = groups of touching or stacked objects), each with
//! view-dependent noise from a seeded RNG: wobbly boundaries, occasional merges and splits,
//! small regions dropped, and labels renumbered per view (never consistent across views).

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::render::{Renderer, ViewRender};
use super::scene::Scene;
use crate::rng::Rng;
use crate::union_find::UnionFind;

pub use crate::base::LEVELS;

/// Noise of the simulated masks; `level` 0 gives exact masks, 1 strong SAM-like noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MaskNoise {
    pub level: f32,
}

impl MaskNoise {
    fn jitter_px(&self) -> f32 {
        3.0 * self.level
    }
    fn merge_chance(&self) -> f32 {
        0.2 * self.level
    }
    fn split_chance(&self) -> f32 {
        0.2 * self.level
    }
    /// Regions smaller than this fraction of the image are dropped.
    fn min_area_fraction(&self) -> f32 {
        0.0015 * self.level
    }
}

/// Which objects share a mask at the mid and coarse levels (object id -> group id).
#[derive(Debug, Clone, Default)]
pub struct Groupings {
    pub mid: HashMap<u16, u16>,
    pub coarse: HashMap<u16, u16>,
}

impl Groupings {
    pub fn of(scene: &Scene) -> Self {
        let n = scene.objects.len();
        let touching = scene.touching_pairs();
        let mut mid = UnionFind::new(n);
        let mut coarse = UnionFind::new(n);
        for &(i, j) in &touching {
            coarse.union(i, j);
            let (a, b) = (
                &scene.objects[i].spec.look_alike,
                &scene.objects[j].spec.look_alike,
            );
            if a.is_some() && a == b {
                mid.union(i, j);
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (&scene.objects[i].spec.group, &scene.objects[j].spec.group);
                if a.is_some() && a == b {
                    coarse.union(i, j);
                }
            }
        }
        let id = |i: usize| scene.objects[i].spec.id;
        Self {
            mid: (0..n).map(|i| (id(i), id(mid.find(i)))).collect(),
            coarse: (0..n).map(|i| (id(i), id(coarse.find(i)))).collect(),
        }
    }
}

/// The three label images of one view, in `LEVELS` order (coarse, mid, fine).
pub fn simulate_masks(
    view: &ViewRender,
    renderer: &Renderer,
    groups: &Groupings,
    noise: MaskNoise,
    seed: u64,
    view_index: u64,
) -> [Vec<u16>; 3] {
    let keys = |level: usize| -> Vec<u32> {
        view.object
            .iter()
            .zip(&view.part)
            .map(|(&object, &part)| match (object, level) {
                (0, _) => 0,
                (o, 0) => groups.coarse.get(&o).copied().unwrap_or(o) as u32,
                (o, 1) => groups.mid.get(&o).copied().unwrap_or(o) as u32,
                _ => {
                    debug_assert_eq!(renderer.part_owner(part), Some(object));
                    part as u32
                }
            })
            .collect()
    };
    std::array::from_fn(|level| {
        let mut rng = Rng::fork(seed, view_index * 3 + level as u64);
        noisy_labels(
            &keys(level),
            view.width as usize,
            view.height as usize,
            noise,
            &mut rng,
        )
    })
}

fn noisy_labels(keys: &[u32], w: usize, h: usize, noise: MaskNoise, rng: &mut Rng) -> Vec<u16> {
    let jittered = jitter(keys, w, h, noise.jitter_px(), rng);
    let (mut comp, mut count) = components(&jittered, w, h);
    let min_area = (noise.min_area_fraction() * (w * h) as f32) as usize;
    drop_small(&mut comp, count, min_area);
    if rng.chance(noise.merge_chance()) {
        merge_adjacent(&mut comp, w, h, rng);
    }
    if rng.chance(noise.split_chance()) {
        split_one(&mut comp, w, &mut count, rng);
    }
    renumber(&comp, count, rng)
}

/// label'(p) = label(p + d(p)) with d a smooth random field of amplitude `amp` pixels
/// (bilinear value noise on a 12-pixel lattice).
fn jitter(keys: &[u32], w: usize, h: usize, amp: f32, rng: &mut Rng) -> Vec<u32> {
    if amp <= 0.0 {
        return keys.to_vec();
    }
    const CELL: usize = 12;
    let (gw, gh) = (w / CELL + 2, h / CELL + 2);
    let lattice: Vec<(f32, f32)> = (0..gw * gh)
        .map(|_| (rng.range(-amp, amp), rng.range(-amp, amp)))
        .collect();
    let mut out = vec![0; keys.len()];
    for y in 0..h {
        for x in 0..w {
            let (fx, fy) = (x as f32 / CELL as f32, y as f32 / CELL as f32);
            let (ix, iy) = (fx as usize, fy as usize);
            let (tx, ty) = (fx - ix as f32, fy - iy as f32);
            let at = |i: usize, j: usize| lattice[(iy + j) * gw + ix + i];
            let lerp = |a: (f32, f32), b: (f32, f32), t: f32| {
                (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)
            };
            let d = lerp(
                lerp(at(0, 0), at(1, 0), tx),
                lerp(at(0, 1), at(1, 1), tx),
                ty,
            );
            let sx = (x as f32 + d.0).round().clamp(0.0, (w - 1) as f32) as usize;
            let sy = (y as f32 + d.1).round().clamp(0.0, (h - 1) as f32) as usize;
            out[y * w + x] = keys[sy * w + sx];
        }
    }
    out
}

/// 4-connected components of equal non-zero keys: ids 1..=count, 0 stays 0.
fn components(keys: &[u32], w: usize, h: usize) -> (Vec<u32>, u32) {
    let mut comp = vec![0u32; keys.len()];
    let mut count = 0;
    let mut stack = Vec::new();
    for start in 0..keys.len() {
        if keys[start] == 0 || comp[start] != 0 {
            continue;
        }
        count += 1;
        comp[start] = count;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if keys[j] == keys[i] && comp[j] == 0 {
                    comp[j] = count;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1)
            }
            if x + 1 < w {
                visit(i + 1)
            }
            if y > 0 {
                visit(i - w)
            }
            if y + 1 < h {
                visit(i + w)
            }
        }
    }
    (comp, count)
}

fn areas(comp: &[u32], count: u32) -> Vec<usize> {
    let mut area = vec![0; count as usize + 1];
    for &c in comp {
        area[c as usize] += 1;
    }
    area
}

fn drop_small(comp: &mut [u32], count: u32, min_area: usize) {
    let area = areas(comp, count);
    for c in comp.iter_mut() {
        if area[*c as usize] < min_area {
            *c = 0;
        }
    }
}

/// Merges one random pair of regions that share a boundary (SAM joining two objects).
fn merge_adjacent(comp: &mut [u32], w: usize, h: usize, rng: &mut Rng) {
    let mut pairs = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let a = comp[y * w + x];
            for b in [
                (x + 1 < w).then(|| comp[y * w + x + 1]),
                (y + 1 < h).then(|| comp[(y + 1) * w + x]),
            ]
            .into_iter()
            .flatten()
            {
                if a != 0 && b != 0 && a != b {
                    pairs.push((a.min(b), a.max(b)));
                }
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    if pairs.is_empty() {
        return;
    }
    let (keep, gone) = pairs[rng.below(pairs.len() as u32) as usize];
    for c in comp.iter_mut().filter(|c| **c == gone) {
        *c = keep;
    }
}

/// Splits one random large region along a random line through its centroid.
fn split_one(comp: &mut [u32], w: usize, count: &mut u32, rng: &mut Rng) {
    let area = areas(comp, *count);
    let big: Vec<u32> = (1..=*count)
        .filter(|&c| area[c as usize] >= comp.len() / 100)
        .collect();
    if big.is_empty() {
        return;
    }
    let target = big[rng.below(big.len() as u32) as usize];
    let (mut sx, mut sy) = (0.0, 0.0);
    for (i, _) in comp.iter().enumerate().filter(|(_, c)| **c == target) {
        sx += (i % w) as f32;
        sy += (i / w) as f32;
    }
    let n = area[target as usize] as f32;
    let (cx, cy) = (sx / n, sy / n);
    let angle = rng.range(0.0, std::f32::consts::PI);
    let (nx, ny) = (angle.cos(), angle.sin());
    *count += 1;
    for (i, c) in comp.iter_mut().enumerate() {
        if *c == target && ((i % w) as f32 - cx) * nx + ((i / w) as f32 - cy) * ny > 0.0 {
            *c = *count;
        }
    }
}

/// Renumbers the surviving regions 1..=K in a random order, as SAM's mask order is arbitrary.
fn renumber(comp: &[u32], count: u32, rng: &mut Rng) -> Vec<u16> {
    let area = areas(comp, count);
    let mut alive: Vec<u32> = (1..=count).filter(|&c| area[c as usize] > 0).collect();
    for i in (1..alive.len()).rev() {
        alive.swap(i, rng.below(i as u32 + 1) as usize);
    }
    let mut map = vec![0u16; count as usize + 1];
    for (k, &c) in alive.iter().enumerate() {
        map[c as usize] = (k + 1).min(u16::MAX as usize) as u16;
    }
    comp.iter().map(|&c| map[c as usize]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_split_disconnected_regions_and_renumbering_is_a_permutation() {
        // two blobs of the same key and one of another
        let (w, h) = (6, 3);
        let keys = [1, 1, 0, 1, 1, 2, 1, 1, 0, 1, 1, 2, 0, 0, 0, 0, 0, 2];
        let (comp, count) = components(&keys, w, h);
        assert_eq!(count, 3);
        assert_ne!(comp[0], comp[3]);
        let labels = renumber(&comp, count, &mut Rng::new(7));
        let mut seen: Vec<u16> = labels.iter().copied().filter(|&l| l > 0).collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen, vec![1, 2, 3]);
    }

    #[test]
    fn zero_noise_keeps_regions_exact() {
        let (w, h) = (8, 8);
        let keys: Vec<u32> = (0..64).map(|i| if i % 8 < 4 { 5 } else { 9 }).collect();
        let labels = noisy_labels(&keys, w, h, MaskNoise { level: 0.0 }, &mut Rng::new(1));
        assert!((0..64).all(|i| (labels[i] == labels[i / 8 * 8]) == (i % 8 < 4)));
        assert!(labels.iter().all(|&l| l > 0));
    }
}
