//! Twin of shaders/shared/corner_runs.wgsl: a walk sums what it adds to a voxel over the run of
//! consecutive samples the voxel is a corner of, and adds it once per run (the same sums, in
//! another order; at half-voxel steps a run spans about 2.7 samples).

use std::ops::Add;

/// The last sample's 8 corners, each with its sum over its run so far.
pub struct CornerRuns<T> {
    index: [usize; 8],
    sum: [T; 8],
}

impl<T: Copy + Default + Add<Output = T>> CornerRuns<T> {
    const NO_VOXEL: usize = usize::MAX;

    /// No run yet.
    pub fn new() -> Self {
        Self {
            index: [Self::NO_VOXEL; 8],
            sum: [T::default(); 8],
        }
    }

    /// The next sample's corners `index` and what it adds to each: a corner of the last sample
    /// too carries its run on, and the last sample's other runs end, in corner order, through
    /// `end(voxel, sum)`. A sample's corners are distinct voxels.
    pub fn push(&mut self, index: [usize; 8], terms: [T; 8], end: &mut impl FnMut(usize, T)) {
        let mut next = Self { index, sum: terms };
        let mut carried = [false; 8];
        for (voxel, sum) in index.iter().zip(&mut next.sum) {
            for ((last, last_sum), carried) in self.index.iter().zip(&self.sum).zip(&mut carried) {
                if last == voxel {
                    *sum = *sum + *last_sum;
                    *carried = true;
                }
            }
        }
        self.end_where(|j| !carried[j], end);
        *self = next;
    }

    /// Ends every run: the end of the walk.
    pub fn finish(self, end: &mut impl FnMut(usize, T)) {
        self.end_where(|_| true, end);
    }

    /// Ends the runs of corners `j` for which `which(j)`, in corner order.
    fn end_where(&self, which: impl Fn(usize) -> bool, end: &mut impl FnMut(usize, T)) {
        let runs = self.index.iter().zip(&self.sum).enumerate();
        for (j, (&voxel, &sum)) in runs {
            if voxel != Self::NO_VOXEL && which(j) {
                end(voxel, sum);
            }
        }
    }
}

impl<T: Copy + Default + Add<Output = T>> Default for CornerRuns<T> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_term_is_added_once_to_its_voxel() {
        // three samples: the second shares four corners with the first, the third none
        let a = [0, 1, 2, 3, 4, 5, 6, 7];
        let b = [4, 5, 6, 7, 8, 9, 10, 11];
        let c = [20, 21, 22, 23, 24, 25, 26, 27];
        let mut sums = vec![0.0f64; 28];
        let mut ends = [0; 28];
        let mut end = |v: usize, s: f64| {
            sums[v] += s;
            ends[v] += 1;
        };
        let mut runs = CornerRuns::new();
        for (k, index) in [a, b, c].into_iter().enumerate() {
            let terms = std::array::from_fn(|j| (10 * k + j) as f64);
            runs.push(index, terms, &mut end);
        }
        runs.finish(&mut end);
        // voxel 4 is corner 4 of a (term 4) and corner 0 of b (term 10): one run
        assert_eq!((sums[4], ends[4]), (14.0, 1));
        assert_eq!((sums[0], ends[0]), (0.0, 1));
        assert_eq!((sums[8], ends[8]), (14.0, 1));
        assert_eq!((sums[27], ends[27]), (27.0, 1));
        let expected: f64 = (0..3)
            .flat_map(|k| (0..8).map(move |j| (10 * k + j) as f64))
            .sum();
        assert_eq!(sums.iter().sum::<f64>(), expected);
        assert_eq!(ends[12..20], [0; 8]);
    }
}
