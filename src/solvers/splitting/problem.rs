//! The splitting route's problem: the scaled objective, its box, its neighbour pairs
//! and their difference operator $D$, and the L1 penalty (the module docs of
//! [`super`], **Problem**).

#![allow(clippy::needless_range_loop)]

use crate::error::{Error, Result};
use crate::problem::constraints::{Limits, Reduction};
use crate::problem::operator::SpectralQuadratic;
use crate::solvers::kernels::dot;

/// One difference row $x_i - x_j\in[-d, d]$ ($d = 0$: a tie).
#[derive(Clone, Copy, Debug)]
pub(super) struct Pair {
    pub(super) i: usize,
    pub(super) j: usize,
    pub(super) d: f64,
    pub(super) tie: bool,
}

/// The problem in patch space.
pub(super) struct Problem<'a> {
    /// The objective's operator, or with `weighted` the unweighted $P_1$ (module docs,
    /// **Weighted**).
    pub(super) op: &'a SpectralQuadratic,
    pub(super) weighted: Option<Weighted<'a>>,
    /// $\nu$ of the penalty $\nu\\|x\\|\_1$ (an L1 budget's multiplier; 0 for none: module
    /// docs, **L1**).
    pub(super) l1: f64,
    pub(super) lo: Vec<f64>,
    pub(super) hi: Vec<f64>,
    pub(super) pairs: Vec<Pair>,
    /// $1/\max\mu$.
    pub(super) scale: f64,
    pub(super) degree: f64,
    /// The widest box, the scale of the feasibility and activity tolerances.
    pub(super) span: f64,
    /// The unconstrained optimum, a lower bound on every constrained one.
    pub(super) floor: f64,
    /// Entries of $P$ for the polish, built once.
    pub(super) table: std::cell::OnceCell<crate::problem::operator::GramTable>,
    /// Bounds alone within the dense routes' size, chosen for speed: a polish that would
    /// leave more than a quarter of the unknowns free hands the problem to the dense
    /// active-set route instead (an error its caller takes up), whose one predictor run
    /// costs about what one such polish round does, and the polish may take several.
    pub(super) handover: bool,
}

impl<'a> Problem<'a> {
    /// The problem of `limits` on `op` (its reduction `red`): ties as pairs of width zero,
    /// each neighbour limit between patches that are not one unknown or both fixed as a
    /// pair, the box per patch, the scaling $1/\max\mu$.
    pub(super) fn new(
        op: &'a SpectralQuadratic,
        weighted: Option<Weighted<'a>>,
        l1: f64,
        limits: &Limits,
        red: &Reduction,
        handover: bool,
    ) -> Result<Problem<'a>> {
        let n = op.len();
        let (lo, hi) = red.patch_bounds(limits.lo, limits.hi);
        let mut pairs = Vec::new();
        for g in &red.groups {
            for w in g.windows(2) {
                pairs.push(Pair {
                    i: w[0],
                    j: w[1],
                    d: 0.0,
                    tie: true,
                });
            }
        }
        if let Some(d) = limits.neighbour {
            for (i, j) in limits.pairs() {
                let same = red.unknown[i].is_some() && red.unknown[i] == red.unknown[j];
                let fixed = red.unknown[i].is_none() && red.unknown[j].is_none();
                if !same && !fixed {
                    pairs.push(Pair {
                        i,
                        j,
                        d,
                        tie: false,
                    });
                }
            }
        }
        let mu_max = op.eigenvalues().iter().fold(0.0, |m: f64, v| m.max(*v));
        if !(mu_max.is_finite() && mu_max > 0.0) {
            return Err(Error::LinearAlgebra(
                "the constrained design's objective has no curvature (no mode responds)".into(),
            ));
        }
        let mut deg = vec![0usize; n];
        for p in &pairs {
            deg[p.i] += 1;
            deg[p.j] += 1;
        }
        let span = lo
            .iter()
            .zip(&hi)
            .map(|(l, h)| h - l)
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        Ok(Problem {
            op,
            weighted,
            l1,
            lo,
            hi,
            pairs,
            scale: 1.0 / mu_max,
            degree: deg.iter().copied().max().unwrap_or(0) as f64,
            span,
            table: std::cell::OnceCell::new(),
            // (a weighted objective is a relative squared error, not below zero)
            floor: if weighted.is_some() {
                0.0
            } else {
                op.objective(&op.minimiser()).max(0.0)
            },
            handover,
        })
    }

    pub(super) fn n(&self) -> usize {
        self.lo.len()
    }

    pub(super) fn q(&self) -> &[f64] {
        match &self.weighted {
            Some(w) => w.q,
            None => &self.op.q,
        }
    }

    /// $Px$.
    pub(super) fn apply(&self, x: &[f64]) -> Vec<f64> {
        match &self.weighted {
            Some(w) => {
                w.products.set(w.products.get() + 1);
                let mut p = (w.product)(x);
                if w.shift != 0.0 {
                    for (pi, xi) in p.iter_mut().zip(x) {
                        *pi += w.shift * xi;
                    }
                }
                p
            }
            None => self.op.apply(x),
        }
    }

    /// $g = Px + q$.
    pub(super) fn gradient(&self, x: &[f64]) -> Vec<f64> {
        match &self.weighted {
            Some(_) => {
                let mut g = self.apply(x);
                for (gi, qi) in g.iter_mut().zip(self.q()) {
                    *gi += qi;
                }
                g
            }
            None => self.op.gradient(x),
        }
    }

    /// $f(x)$, given its gradient `g`.
    pub(super) fn value(&self, x: &[f64], g: &[f64]) -> f64 {
        match &self.weighted {
            Some(_) => 1.0 + 0.5 * (dot(x, g) + dot(x, self.q())),
            None => self.op.objective(x),
        }
    }

    pub(super) fn objective(&self, x: &[f64]) -> f64 {
        match &self.weighted {
            Some(_) => self.value(x, &self.gradient(x)),
            None => self.op.objective(x),
        }
    }

    /// The certificate's rounding floor at `x` (gradient `g`): none on the unweighted
    /// objective, whose gradient is exact in its eigenbasis; on a weighted one
    /// $R = \sum_i r_i(u_i - \ell_i)$ over the patches inside their bounds, as
    /// [`crate::solvers::face`]'s.
    pub(super) fn rounding(&self, x: &[f64], g: &[f64]) -> f64 {
        let Some(w) = &self.weighted else {
            return 0.0;
        };
        let q = w.q;
        let gn = g
            .iter()
            .zip(q)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        (0..self.n())
            .filter(|&i| x[i] > self.lo[i] && x[i] < self.hi[i])
            .map(|i| {
                crate::solvers::kernels::gradient_rounding(g[i], q[i], gn, w.transform_rounding)
                    * (self.hi[i] - self.lo[i])
            })
            .sum()
    }

    pub(super) fn diff(&self, x: &[f64]) -> Vec<f64> {
        self.pairs.iter().map(|p| x[p.i] - x[p.j]).collect()
    }

    /// $out \mathrel{+}= D^\top w$.
    pub(super) fn add_diff_t(&self, w: &[f64], out: &mut [f64]) {
        for (p, v) in self.pairs.iter().zip(w) {
            out[p.i] += v;
            out[p.j] -= v;
        }
    }
}

impl Problem<'_> {
    /// A patch whose box has zero width (stuck, dead, or tied to one): its bounds were set
    /// to one value, so they compare exactly.
    #[expect(
        clippy::float_cmp,
        reason = "lo and hi are set from one value for a fixed patch"
    )]
    pub(super) fn is_fixed(&self, i: usize) -> bool {
        self.lo[i] == self.hi[i]
    }

    /// Whether patch `i` has the L1 penalty's kink inside its box.
    pub(super) fn kinked(&self, i: usize) -> bool {
        self.l1 > 0.0 && self.lo[i] < 0.0 && self.hi[i] > 0.0
    }

    /// $\nu\\|x\\|_1$.
    pub(super) fn penalty(&self, x: &[f64]) -> f64 {
        if self.l1 > 0.0 {
            self.l1 * x.iter().map(|v| v.abs()).sum::<f64>()
        } else {
            0.0
        }
    }

    pub(super) fn at_bound(&self, i: usize, x: &[f64]) -> bool {
        let tol = 1e-12 * (self.hi[i] - self.lo[i]).abs().max(x[i].abs());
        (x[i] - self.lo[i]).abs() <= tol || (x[i] - self.hi[i]).abs() <= tol
    }
}

/// A weighted objective (module docs, **Weighted**): $P$ by its products, with `op` of
/// [`solve`](super::solve) the unweighted $P_1$ over the same modes (its eigenbasis the preconditioner's).
#[derive(Clone, Copy)]
pub(crate) struct Weighted<'w> {
    /// $x\mapsto Px$.
    pub product: &'w dyn Fn(&[f64]) -> Vec<f64>,
    /// $q$.
    pub q: &'w [f64],
    /// $2\nu$ added to $P$ (an L2 budget's multiplier), as `op` is shifted by $\nu$.
    pub shift: f64,
    /// $\sqrt{\log_2 N/n}$ of the gap's rounding floor ([`crate::solvers::face`]).
    pub transform_rounding: f64,
    /// The columns $Pb_c$ computed for the polish (unshifted), by the patches of the
    /// component $c$, kept across rounds and solves.
    pub columns: &'w std::cell::RefCell<std::collections::HashMap<Vec<usize>, Vec<f64>>>,
    /// Products taken.
    pub products: &'w std::cell::Cell<usize>,
}
