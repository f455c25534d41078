//! The components of a polish: patches joined by equalities (a union-find with offsets,
//! $x_i = x_{\text{root}} + o_i$, roots possibly fixed), and the hold that the ADMM's state
//! predicts for each patch.

#![allow(clippy::needless_range_loop)]

use super::problem::Problem;
use crate::solvers::kernels::AdmmState;

/// Union-find with offsets: $x_i = x_{\text{root}} + o_i$, roots possibly fixed.
pub(super) struct Components {
    pub(super) parent: Vec<usize>,
    pub(super) off: Vec<f64>,
    pub(super) size: Vec<usize>,
    pub(super) fixed: Vec<Option<f64>>,
}

impl Components {
    pub(super) fn new(n: usize) -> Components {
        Components {
            parent: (0..n).collect(),
            off: vec![0.0; n],
            size: vec![1; n],
            fixed: vec![None; n],
        }
    }

    pub(super) fn find(&mut self, i: usize) -> (usize, f64) {
        let mut path = Vec::new();
        let mut r = i;
        while self.parent[r] != r {
            path.push(r);
            r = self.parent[r];
        }
        // compress from the top down: offsets accumulate towards the root
        for &v in path.iter().rev() {
            let p = self.parent[v];
            if p != r {
                self.off[v] += self.off[p];
                self.parent[v] = r;
            }
        }
        (r, if i == r { 0.0 } else { self.off[i] })
    }

    /// Asks $x_i - x_j = d$; false (and nothing changed) when it contradicts the set.
    pub(super) fn join(&mut self, i: usize, j: usize, d: f64, tol: f64) -> Option<bool> {
        let (ri, oi) = self.find(i);
        let (rj, oj) = self.find(j);
        if ri == rj {
            return if (oi - oj - d).abs() <= tol {
                Some(false)
            } else {
                None
            };
        }
        // x_rj = x_ri + (oi - oj - d)
        let rel = oi - oj - d;
        let (fi, fj) = (self.fixed[ri], self.fixed[rj]);
        if let (Some(a), Some(b)) = (fi, fj) {
            if (b - (a + rel)).abs() > tol {
                return None;
            }
        }
        let (root, child, off) = if self.size[ri] >= self.size[rj] {
            (ri, rj, rel)
        } else {
            (rj, ri, -rel)
        };
        self.parent[child] = root;
        self.off[child] = off;
        self.size[root] += self.size[child];
        if self.fixed[root].is_none() {
            self.fixed[root] = self.fixed[child].map(|v| v - off);
        }
        Some(true)
    }

    /// Asks $x_i = v$.
    pub(super) fn fix(&mut self, i: usize, v: f64, tol: f64) -> bool {
        let (r, o) = self.find(i);
        if let Some(w) = self.fixed[r] {
            (w - (v - o)).abs() <= tol
        } else {
            self.fixed[r] = Some(v - o);
            true
        }
    }
}

/// Which bound holds a patch.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Hold {
    Free,
    Lower,
    Upper,
    /// At zero, the kink of the L1 penalty.
    Zero,
}

/// The bounds the ADMM finds active (slack below multiplier, as OSQP); fixed patches at
/// their one value.
pub(super) fn predicted_hold(prob: &Problem, s: &AdmmState) -> Vec<Hold> {
    (0..prob.n())
        .map(|i| {
            if prob.is_fixed(i) || s.zb[i] - prob.lo[i] < -s.yb[i] {
                Hold::Lower
            } else if prob.hi[i] - s.zb[i] < s.yb[i] {
                Hold::Upper
            } else if prob.kinked(i) && s.zb[i].abs() < f64::MIN_POSITIVE {
                // (the z-step's soft threshold puts a patch at its kink exactly)
                Hold::Zero
            } else {
                Hold::Free
            }
        })
        .collect()
}
