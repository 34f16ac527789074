//! Axis-aligned 3D-box precision and recall. Precision: mean over predicted instances of the
//! IoU with their best-matching ground-truth box; recall: mean over ground-truth objects of
//! the IoU with their best-matching predicted box. The paper does not state its matching, so
//! both readings are reported: best IoU (boxes may share a match) and one-to-one (Hungarian,
//! maximising the summed IoU; unmatched boxes count 0).

use glam::Vec3;
use serde::Serialize;

pub fn box_iou(a: (Vec3, Vec3), b: (Vec3, Vec3)) -> f32 {
    let inter = (a.1.min(b.1) - a.0.max(b.0))
        .max(Vec3::ZERO)
        .element_product();
    let vol = |(lo, hi): (Vec3, Vec3)| (hi - lo).max(Vec3::ZERO).element_product();
    let union = vol(a) + vol(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct BoxScores {
    /// `None` without predicted boxes (a mean over none).
    pub precision: Option<f32>,
    /// `None` without ground-truth boxes.
    pub recall: Option<f32>,
    pub precision_one_to_one: Option<f32>,
    pub recall_one_to_one: Option<f32>,
}

pub fn box_scores(pred: &[(Vec3, Vec3)], gt: &[(Vec3, Vec3)]) -> BoxScores {
    let ious: Vec<Vec<f32>> = pred
        .iter()
        .map(|&p| gt.iter().map(|&g| box_iou(p, g)).collect())
        .collect();
    let mean = |v: Vec<f32>| (!v.is_empty()).then(|| v.iter().sum::<f32>() / v.len() as f32);
    let best = |v: &mut dyn Iterator<Item = f32>| v.fold(0.0f32, f32::max);
    let precision = mean(
        ious.iter()
            .map(|row| best(&mut row.iter().copied()))
            .collect(),
    );
    let recall = mean(
        (0..gt.len())
            .map(|j| best(&mut ious.iter().map(|row| row[j])))
            .collect(),
    );
    let matched: f32 = hungarian_max(&ious)
        .iter()
        .enumerate()
        .filter_map(|(i, m)| m.map(|j| ious[i][j]))
        .sum();
    BoxScores {
        precision,
        recall,
        precision_one_to_one: (!pred.is_empty()).then(|| matched / pred.len() as f32),
        recall_one_to_one: (!gt.is_empty()).then(|| matched / gt.len() as f32),
    }
}

/// The one-to-one assignment of rows to columns that maximises the summed score (Hungarian
/// method, O(n^3) on the padded square matrix); `None` for rows left unmatched.
pub fn hungarian_max(score: &[Vec<f32>]) -> Vec<Option<usize>> {
    let rows = score.len();
    let cols = score.first().map_or(0, Vec::len);
    let n = rows.max(cols);
    if n == 0 {
        return Vec::new();
    }
    let top = score
        .iter()
        .flatten()
        .copied()
        .fold(0.0f64, |a, b| a.max(b as f64));
    // minimise cost = top - score; padding costs `top` (score 0)
    let cost = |i: usize, j: usize| {
        top - if i < rows && j < cols {
            score[i][j] as f64
        } else {
            0.0
        }
    };
    // potentials u (rows), v (columns), 1-based with column 0 as the sentinel
    let (mut u, mut v) = (vec![0.0f64; n + 1], vec![0.0f64; n + 1]);
    let mut way = vec![0usize; n + 1];
    let mut row_of = vec![0usize; n + 1]; // row_of[j]: the row assigned to column j (1-based)
    for i in 1..=n {
        row_of[0] = i;
        let mut j0 = 0;
        let mut min_to = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = row_of[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=n {
                if !used[j] {
                    let reduced = cost(i0 - 1, j - 1) - u[i0] - v[j];
                    if reduced < min_to[j] {
                        min_to[j] = reduced;
                        way[j] = j0;
                    }
                    if min_to[j] < delta {
                        delta = min_to[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[row_of[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            j0 = j1;
            if row_of[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            row_of[j0] = row_of[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; rows];
    for (j, &i) in row_of.iter().enumerate().skip(1) {
        if i >= 1 && i <= rows && j <= cols {
            out[i - 1] = Some(j - 1);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_iou_of_overlapping_and_disjoint_boxes() {
        let a = (Vec3::ZERO, Vec3::ONE);
        let b = (Vec3::new(0.5, 0.0, 0.0), Vec3::new(1.5, 1.0, 1.0));
        assert!((box_iou(a, b) - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(box_iou(a, (Vec3::splat(2.0), Vec3::splat(3.0))), 0.0);
        assert!((box_iou(a, a) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn hungarian_finds_the_best_one_to_one_assignment() {
        // greedy would take (0, 0) = 0.9 and leave 0.1; the best is 0.8 + 0.7
        let m = vec![vec![0.9, 0.8], vec![0.7, 0.1], vec![0.0, 0.05]];
        assert_eq!(hungarian_max(&m), vec![Some(1), Some(0), None]);
        // brute force on random 4 x 3 matrices
        let mut rng = crate::rng::Rng::new(7);
        for _ in 0..50 {
            let m: Vec<Vec<f32>> = (0..4)
                .map(|_| (0..3).map(|_| rng.f32()).collect())
                .collect();
            let got: f32 = hungarian_max(&m)
                .iter()
                .enumerate()
                .filter_map(|(i, j)| j.map(|j| m[i][j]))
                .sum();
            let mut best = 0.0f32;
            for a in 0..4 {
                for b in 0..4 {
                    for c in 0..4 {
                        if a != b && b != c && a != c {
                            best = best.max(m[a][0] + m[b][1] + m[c][2]);
                        }
                    }
                }
            }
            assert!((got - best).abs() < 1e-5, "{got} vs {best}");
        }
    }

    #[test]
    fn precision_and_recall_of_hand_built_boxes() {
        // ground truth: a unit cube A and a cube C far away; predictions: A exactly and B,
        // A shifted by half its width (IoU 1/3 with A), and nothing near C
        let a = (Vec3::ZERO, Vec3::ONE);
        let b = (Vec3::new(0.5, 0.0, 0.0), Vec3::new(1.5, 1.0, 1.0));
        let c = (Vec3::splat(5.0), Vec3::splat(6.0));
        let s = box_scores(&[a, b], &[a, c]);
        // precision: (1 + 1/3) / 2; recall: (1 + 0) / 2
        assert!((s.precision.unwrap() - 2.0 / 3.0).abs() < 1e-6, "{s:?}");
        assert!((s.recall.unwrap() - 0.5).abs() < 1e-6, "{s:?}");
        // one-to-one: A-A (1) and B-C (0): 1 / 2 both ways
        assert!(
            (s.precision_one_to_one.unwrap() - 0.5).abs() < 1e-6,
            "{s:?}"
        );
        assert!((s.recall_one_to_one.unwrap() - 0.5).abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn scores_over_no_boxes_are_none_not_zero() {
        let a = (Vec3::ZERO, Vec3::ONE);
        let s = box_scores(&[], &[a]);
        assert_eq!((s.precision, s.precision_one_to_one), (None, None));
        // no prediction matches the object: a recall that is computed, and 0
        assert_eq!((s.recall, s.recall_one_to_one), (Some(0.0), Some(0.0)));
        let s = box_scores(&[a], &[]);
        assert_eq!((s.recall, s.recall_one_to_one), (None, None));
        assert_eq!(s.precision, Some(0.0));
    }

    #[test]
    fn duplicate_predictions_differ_between_the_two_matchings() {
        let gt = [(Vec3::ZERO, Vec3::ONE)];
        let pred = [gt[0], gt[0]];
        let s = box_scores(&pred, &gt);
        assert!(
            (s.precision.unwrap() - 1.0).abs() < 1e-6 && (s.recall.unwrap() - 1.0).abs() < 1e-6
        );
        assert!((s.precision_one_to_one.unwrap() - 0.5).abs() < 1e-6);
        assert!((s.recall_one_to_one.unwrap() - 1.0).abs() < 1e-6);
    }
}
