//! SAM's automatic masks (segment-anything's `scripts/amg.py` layout) flattened into the
//! dataset's three label images.
//!
//! Per image, a folder named after the image's file stem holds `metadata.csv` (a header row
//! naming at least `id`; amg.py also writes `area`, `bbox_*`, `predicted_iou`, ...) and one
//! binary mask per row, `ID.png` (any 8- or 16-bit grayscale, non-zero = inside). An optional
//! `level` column (`coarse`/`mid`/`fine`, or LangSplat's `l`/`m`/`s`) says which level a
//! mask belongs to, as LangSplat's three-level generator knows.
//!
//! Flattening follows LangSplat's painting by area: within a level, masks are painted
//! largest first, so a smaller mask wins where two overlap. Without a `level` column each
//! pixel's masks, ordered by area, form its chain from the largest (a group) to the smallest
//! (a part): coarse takes the largest, fine the smallest, mid the middle one (of two, the
//! smaller: the pair is read as a group and an object, so give `level` where objects have
//! parts and no group). Masks that look
//! like the table (over `table_area` of the image, or touching three image borders) are left
//! out, so the table stays unlabelled (background).

use std::path::Path;

use crate::data::DataError;

/// Which level a mask was generated for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SamLevel {
    Coarse,
    Mid,
    Fine,
}

impl SamLevel {
    fn parse(text: &str) -> Option<Self> {
        match text.trim().to_ascii_lowercase().as_str() {
            "coarse" | "l" | "large" => Some(Self::Coarse),
            "mid" | "m" | "medium" => Some(Self::Mid),
            "fine" | "s" | "small" => Some(Self::Fine),
            _ => None,
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// One binary mask of one image.
pub struct SamMask {
    pub inside: Vec<bool>,
    pub area: usize,
    pub level: Option<SamLevel>,
}

/// The masks of the image whose SAM folder is `dir` (`w` x `h` pixels).
pub fn read_masks(dir: &Path, w: u32, h: u32) -> Result<Vec<SamMask>, DataError> {
    let csv = dir.join("metadata.csv");
    let text = std::fs::read_to_string(&csv)
        .map_err(|e| DataError::new(&csv, "(file)", format!("cannot read SAM metadata: {e}")))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| DataError::new(&csv, "(header)", "empty file: no header row"))?
        .split(',')
        .map(|c| c.trim().to_ascii_lowercase())
        .collect();
    let column = |name: &str| header.iter().position(|c| c == name);
    let id_col = column("id")
        .ok_or_else(|| DataError::new(&csv, "(header)", "no `id` column (amg.py writes one)"))?;
    let level_col = column("level");
    let mut masks = Vec::new();
    for (row, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let field = |c: usize, name: &str| {
            cells
                .get(c)
                .map(|s| s.trim())
                .ok_or_else(|| DataError::new(&csv, format!("row {}: {name}", row + 1), "missing"))
        };
        let id = field(id_col, "id")?;
        let level = match level_col {
            Some(c) => {
                let text = field(c, "level")?;
                Some(SamLevel::parse(text).ok_or_else(|| {
                    DataError::new(
                        &csv,
                        format!("row {}: level", row + 1),
                        format!("`{text}`: expected coarse, mid or fine (or l, m, s)"),
                    )
                })?)
            }
            None => None,
        };
        if id.is_empty() || id.contains(['/', '\\']) || id.contains("..") {
            return Err(DataError::new(
                &csv,
                format!("row {}: id", row + 1),
                format!("`{id}` is not a mask file name"),
            ));
        }
        let path = dir.join(format!("{id}.png"));
        let inside = read_binary(&path, w, h)?;
        let area = inside.iter().filter(|&&b| b).count();
        masks.push(SamMask {
            inside,
            area,
            level,
        });
    }
    Ok(masks)
}

fn read_binary(path: &Path, w: u32, h: u32) -> Result<Vec<bool>, DataError> {
    let img = crate::data::read::open_image(path, w, h)?;
    Ok(img.to_luma16().pixels().map(|p| p.0[0] > 0).collect())
}

/// Whether a mask covers more than `table_area` of the image or touches three of its borders.
pub fn looks_like_the_table(mask: &SamMask, w: u32, h: u32, table_area: f32) -> bool {
    let (w, h) = (w as usize, h as usize);
    if mask.area as f32 > table_area * (w * h) as f32 {
        return true;
    }
    let at = |x: usize, y: usize| mask.inside[y * w + x];
    let borders = [
        (0..w).any(|x| at(x, 0)),
        (0..w).any(|x| at(x, h - 1)),
        (0..h).any(|y| at(0, y)),
        (0..h).any(|y| at(w - 1, y)),
    ];
    borders.iter().filter(|&&b| b).count() >= 3
}

/// The three label images (coarse, mid, fine; 0 = unlabelled) of one image's masks.
pub fn flatten(masks: &[SamMask], w: u32, h: u32, table_area: f32) -> [Vec<u16>; 3] {
    let n = (w * h) as usize;
    let mut kept: Vec<(usize, &SamMask)> = masks
        .iter()
        .enumerate()
        .filter(|(_, m)| m.area > 0 && !looks_like_the_table(m, w, h, table_area))
        .collect();
    // largest first; the mask's own index breaks ties, so the result is deterministic
    kept.sort_by_key(|(i, m)| (std::cmp::Reverse(m.area), *i));
    let label = |k: usize| (k + 1).min(u16::MAX as usize) as u16;
    let mut levels = [vec![0u16; n], vec![0u16; n], vec![0u16; n]];
    if kept.iter().all(|(_, m)| m.level.is_some()) {
        for (k, (_, m)) in kept.iter().enumerate() {
            let out = &mut levels[m.level.map_or(0, SamLevel::index)];
            for (px, _) in m.inside.iter().enumerate().filter(|(_, b)| **b) {
                out[px] = label(k);
            }
        }
        return levels;
    }
    let mut chain = Vec::new();
    let [coarse, mid, fine] = &mut levels;
    let pixels = coarse.iter_mut().zip(mid.iter_mut()).zip(fine.iter_mut());
    for (px, ((c, m), f)) in pixels.enumerate() {
        chain.clear();
        chain.extend((0..kept.len()).filter(|&k| kept[k].1.inside[px]));
        if let (Some(&first), Some(&last)) = (chain.first(), chain.last()) {
            *c = label(first);
            *m = label(chain[chain.len() / 2]);
            *f = label(last);
        }
    }
    levels
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(
        w: u32,
        h: u32,
        x0: u32,
        y0: u32,
        x1: u32,
        y1: u32,
        level: Option<SamLevel>,
    ) -> SamMask {
        let inside: Vec<bool> = (0..w * h)
            .map(|i| (x0..x1).contains(&(i % w)) && (y0..y1).contains(&(i / w)))
            .collect();
        let area = inside.iter().filter(|&&b| b).count();
        SamMask {
            inside,
            area,
            level,
        }
    }

    #[test]
    fn chains_give_groups_objects_and_parts() {
        // a group of two objects (one with a part), and the table under everything
        let (w, h) = (40, 30);
        let masks = vec![
            rect(w, h, 0, 0, 40, 30, None),  // the table: the whole image
            rect(w, h, 5, 5, 15, 15, None),  // part of object A
            rect(w, h, 2, 2, 30, 20, None),  // the group
            rect(w, h, 2, 2, 16, 20, None),  // object A
            rect(w, h, 16, 2, 30, 20, None), // object B
        ];
        let [coarse, mid, fine] = flatten(&masks, w, h, 0.5);
        let at = |img: &Vec<u16>, x: u32, y: u32| img[(y * w + x) as usize];
        assert_eq!(at(&coarse, 35, 25), 0, "the table stays unlabelled");
        // coarse: the group everywhere on it
        assert_eq!(at(&coarse, 6, 6), at(&coarse, 20, 10));
        assert_ne!(at(&coarse, 6, 6), 0);
        // mid: A and B apart, A's part inside A
        assert_ne!(at(&mid, 3, 3), at(&mid, 20, 10));
        assert_eq!(
            at(&mid, 3, 3),
            at(&mid, 6, 6),
            "the part's chain's middle is A"
        );
        // fine: the part apart from the rest of A
        assert_ne!(at(&fine, 3, 3), at(&fine, 6, 6));
        assert_eq!(at(&fine, 20, 10), at(&mid, 20, 10));
    }

    #[test]
    fn given_levels_paint_smaller_masks_over_larger_ones() {
        let (w, h) = (20, 20);
        let masks = vec![
            rect(w, h, 5, 5, 8, 8, Some(SamLevel::Fine)),
            rect(w, h, 2, 2, 12, 12, Some(SamLevel::Fine)),
            rect(w, h, 2, 2, 12, 12, Some(SamLevel::Mid)),
            rect(w, h, 2, 2, 14, 14, Some(SamLevel::Coarse)),
        ];
        let [coarse, mid, fine] = flatten(&masks, w, h, 0.9);
        let at = |img: &Vec<u16>, x: u32, y: u32| img[(y * w + x) as usize];
        assert_ne!(at(&fine, 6, 6), at(&fine, 3, 3));
        assert_eq!(at(&mid, 6, 6), at(&mid, 3, 3));
        assert_eq!(at(&mid, 13, 13), 0);
        assert_ne!(at(&coarse, 13, 13), 0);
        assert_eq!(SamLevel::parse(" S "), Some(SamLevel::Fine));
        assert_eq!(SamLevel::parse("big"), None);
    }

    #[test]
    fn a_mask_across_three_borders_is_the_table() {
        let (w, h) = (20, 20);
        assert!(looks_like_the_table(
            &rect(w, h, 0, 10, 20, 20, None),
            w,
            h,
            0.9
        ));
        assert!(!looks_like_the_table(
            &rect(w, h, 0, 10, 8, 20, None),
            w,
            h,
            0.9
        ));
        assert!(looks_like_the_table(
            &rect(w, h, 1, 1, 19, 19, None),
            w,
            h,
            0.5
        ));
    }
}
