//! Disjoint sets over 0..n: object groups in the mask simulator, spatial components of
//! clusters and touching roots of the instance tree.

#[derive(Debug, Clone)]
pub struct UnionFind(Vec<usize>);

impl UnionFind {
    pub fn new(n: usize) -> Self {
        Self((0..n).collect())
    }

    /// The representative of `i`'s set: the smallest member.
    pub fn find(&mut self, i: usize) -> usize {
        let mut r = i;
        while self.0[r] != r {
            r = self.0[r];
        }
        let mut j = i;
        while self.0[j] != r {
            j = std::mem::replace(&mut self.0[j], r);
        }
        r
    }

    pub fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        self.0[ra.max(rb)] = ra.min(rb);
    }
}
