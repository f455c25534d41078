//! The primal active-set predictor of the bounded QP ([`crate::solvers::qp`], step 1): the method
//! for bounded-variable least squares (Stark & Parker 1995) in Gram form.
//!
//! For $\min \tfrac12 x^\top Px + q^\top x$, $\ell \le x \le u$, with $g = Px + q$: every
//! patch starts at the bound $-q$ points to or, given a start (the unconstrained minimiser),
//! held where the start is at or beyond a bound and free inside it, the free patches at the
//! start's values. The held patch whose multiplier has the wrong
//! sign by the most, in $v_j = \mp g_j/\sqrt{P_{jj}}$ ($v_j^2/2$ is what moving it alone
//! would gain), is freed; the Newton step $d = -P_{FF}^{-1}g_F$ on the free set $F$ is taken
//! as far as the bounds allow ($x_F \leftarrow x_F + \alpha d$, $\alpha \le 1$ the largest
//! feasible step), and a free patch that meets a bound is held there; a full step ends the
//! inner loop. $f$ falls at every step, and $g$ is kept by column updates
//! $g \leftarrow g + P_{:i}\\,\delta x_i$. A patch whose column would make $P_{FF}$
//! singular to rounding (in the span of the free ones: the gauge, or an ill-conditioned
//! $P$) is *parked*: free, but out of the factor. When no held multiplier is wrong, $g$ is
//! recomputed exactly and a parked patch $j$ whose $|g_j|$ is above
//! $8\varepsilon(|P_{j:}||x| + |q_j|)$ (its rounding) is followed: along
//! $\pm(d_F, 1)$, $d_F = -P_{FF}^{-1}P_{Fj}$, the curvature $P_{jj} + P_{jF}d_F$ is zero to
//! rounding and $f$ falls at the rate $|g_j + g_F^\top d_F|$, so $x$ moves downhill until a
//! bound stops it and the patch there is held; $j$ then rejoins the free list (factored,
//! or parked again). A parked patch with no gradient (a whole gauge row) stays where it
//! is, free for the reduced solve. On the step channel at D = 72 with $|a_i|\le1000$ three
//! such steps took the predictor's point from $f = 0.301746105$ (gap $1.6\cdot10^{-6}$,
//! all of it from parked patches) to 0.301744984 (gap $1.2\cdot10^{-11}$).
//! When the predictor ends with every
//! multiplier of the right sign, its point is certified on the full problem
//! ([`crate::solvers::qp`]); otherwise, or when the certificate fails, its active set is
//! only a proposal: clarabel solves the QP over the proposed free set and the certificate
//! decides.

use faer::{Mat, Par};

use crate::solvers::solve::matvec;

/// Where a patch is in the active-set view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Hold {
    Lo,
    Hi,
    Free,
}

/// What the predictor proposes.
pub(crate) struct Proposal {
    pub hold: Vec<Hold>,
    /// Newton steps taken.
    pub steps: usize,
    /// Over the work budget: the bounds are too loose for it, solve the full QP.
    /// Otherwise no held patch has a wrong-signed multiplier, or the predictor stalled (a
    /// freed patch that cannot move): either way worth a reduced solve.
    pub abandoned: bool,
    /// The predictor's point when it ended with every multiplier of the right sign (the
    /// optimum up to rounding, for the certificate to judge).
    pub x: Option<Vec<f64>>,
}

impl Proposal {
    /// Over the work budget: the full QP.
    fn abandoned(hold: Vec<Hold>, steps: usize) -> Proposal {
        Proposal {
            hold,
            steps,
            abandoned: true,
            x: None,
        }
    }
}

/// The predictor (module docs). Its work is capped at what the full QP would cost
/// clarabel by the time model ($20n^3/3$ flops, [`crate::resources::cost::dense_qp`]), so
/// that loose bounds lose at most that before the full QP runs. $P_{FF} = LL^\top$ is kept
/// as the free set changes ([`Factor`]): $O(|F|^2)$ per step, not a factorisation.
#[expect(
    clippy::too_many_lines,
    reason = "one primal active-set loop: its add, drop and factor-update steps share the kept Cholesky factor, the free set and the work cap"
)]
pub(crate) fn predict(
    p: &Mat<f64>,
    q: &[f64],
    lo: f64,
    hi: f64,
    start: Option<&[f64]>,
) -> Proposal {
    let n = q.len();
    let mut hold: Vec<Hold> = q
        .iter()
        .map(|v| if *v < 0.0 { Hold::Hi } else { Hold::Lo })
        .collect();
    if hi <= lo {
        return Proposal {
            hold,
            steps: 0,
            abandoned: false,
            x: None,
        };
    }
    // a start: held where it is at or beyond a bound, free inside
    let mut free: Vec<usize> = Vec::new();
    if let Some(s) = start.filter(|s| s.len() == n && s.iter().all(|v| v.is_finite())) {
        for (i, (h, v)) in hold.iter_mut().zip(s).enumerate() {
            *h = if *v <= lo {
                Hold::Lo
            } else if *v >= hi {
                Hold::Hi
            } else {
                free.push(i);
                Hold::Free
            };
        }
    }
    let mut x: Vec<f64> = hold
        .iter()
        .enumerate()
        .map(|(i, h)| match h {
            Hold::Hi => hi,
            Hold::Lo => lo,
            Hold::Free => start.map_or(0.0, |s| s[i]),
        })
        .collect();
    let mut g: Vec<f64> = matvec(p, &x).iter().zip(q).map(|(a, b)| a + b).collect();
    let scale: Vec<f64> = (0..n)
        .map(|i| 1.0 / p[(i, i)].max(f64::MIN_POSITIVE).sqrt())
        .collect();
    // multipliers are rounding below this (units of v_j)
    let tol = 1e-12
        * q.iter()
            .zip(&scale)
            .map(|(v, s)| (v * s).abs())
            .fold(0.0, f64::max);
    // the work of the full QP it would hand clarabel ([`crate::resources::cost::dense_qp`]):
    // a ski-rental bound, at most that lost when the bounds are too loose for it
    let budget = 20.0 * (n as f64).powi(3) / 3.0 + 100.0 * (n * n) as f64;
    let mut work = 0.0;
    let mut steps = 0;
    // the patch freed last (none before the first scan)
    let mut j = usize::MAX;
    // x moved since g was last brought up to date, by patch
    let mut moved: Vec<(usize, f64)> = Vec::new();
    let mut factor = Factor::new(n);
    // patches left free but out of the factor (their columns would make it singular)
    let mut parked: Vec<usize> = Vec::new();
    loop {
        // Newton steps on the free set until one lands inside the bounds. Only g_F is
        // needed here, and it is known: after a step of alpha d with P_FF d = -g_F it is
        // (1 - alpha) g_F; the rest of g is brought up to date once, before the scan.
        let mut gf: Vec<f64> = free.iter().map(|&i| g[i]).collect();
        while !free.is_empty() {
            let nf = free.len();
            steps += 1;
            work += (nf * nf) as f64 + (2 * n * nf) as f64;
            if work > budget {
                return Proposal::abandoned(hold, steps);
            }
            // P_FF, factored as the free set grew and shrank. A patch whose column would
            // make it singular to rounding is in the span of the free ones: parked where
            // it is (still free for clarabel and the certificate), and followed along its
            // direction of no curvature at convergence if f falls along it
            while factor.size < free.len() {
                if !factor.push(p, &free) {
                    parked.push(free.remove(factor.size));
                    gf.remove(factor.size);
                }
            }
            let mut d: Vec<f64> = gf.iter().map(|v| -v).collect();
            factor.solve(&mut d);
            let (alpha, block) = ratio_test(&free, &d, 1.0, &x, lo, hi);
            if alpha == 0.0 && block.map(|a| free[a]) == Some(j) {
                // the freed patch cannot move (rounding): leave it to clarabel
                return Proposal {
                    hold,
                    steps,
                    abandoned: false,
                    x: None,
                };
            }
            for (a, &i) in free.iter().enumerate() {
                let v = x[i] + alpha * d[a];
                moved.push((i, v - x[i]));
                x[i] = v;
            }
            for v in &mut gf {
                *v *= 1.0 - alpha;
            }
            let Some(a) = block else { break };
            let (h, v) = if d[a] > 0.0 {
                (Hold::Hi, hi)
            } else {
                (Hold::Lo, lo)
            };
            let i = free.remove(a);
            gf.remove(a);
            factor.remove(a);
            moved.push((i, v - x[i]));
            x[i] = v;
            hold[i] = h;
        }
        update_gradient(p, &mut g, &mut moved);
        let mut best = (tol, usize::MAX);
        for (k, h) in hold.iter().enumerate() {
            let v = match h {
                Hold::Lo => -g[k],
                Hold::Hi => g[k],
                Hold::Free => continue,
            } * scale[k];
            if v > best.0 {
                best = (v, k);
            }
        }
        j = best.1;
        if j == usize::MAX {
            // converged. A parked patch with a gradient (judged on the exact g, not the
            // kept one): along its direction of no curvature, d_F = -P_FF^{-1} P_Fj and
            // d_j = 1, f falls linearly, so x moves along it until a bound stops it, and
            // the patch there is held
            g = matvec(p, &x).iter().zip(q).map(|(a, b)| a + b).collect();
            work += (2 * n * n) as f64;
            let worst = parked
                .iter()
                .enumerate()
                .filter(|(_, &k)| hold[k] == Hold::Free)
                .map(|(a, &k)| {
                    (
                        a,
                        k,
                        g[k].abs() / rounding(p, &x, q, k).max(f64::MIN_POSITIVE),
                    )
                })
                .filter(|t| t.2 > ROUNDINGS)
                .max_by(|a, b| a.2.total_cmp(&b.2));
            if let Some((a, jd, _)) = worst {
                parked.swap_remove(a);
                let nf = free.len();
                work += (nf * nf) as f64 + (2 * n * n) as f64;
                if work > budget {
                    return Proposal::abandoned(hold, steps);
                }
                steps += 1;
                let step = Step { p, g: &g, lo, hi };
                step.along_no_curvature(
                    jd,
                    &mut x,
                    &mut hold,
                    &mut free,
                    &mut factor,
                    &mut parked,
                    &mut moved,
                );
                update_gradient(p, &mut g, &mut moved);
                j = usize::MAX;
                continue;
            }
        }
        if j == usize::MAX {
            return Proposal {
                hold,
                steps,
                abandoned: false,
                x: Some(x),
            };
        }
        hold[j] = Hold::Free;
        free.push(j);
    }
}

/// What a step along a parked patch's direction reads.
struct Step<'a> {
    p: &'a Mat<f64>,
    g: &'a [f64],
    lo: f64,
    hi: f64,
}

impl Step<'_> {
    /// From a converged point, the parked patch `jd` and the free set move along
    /// $\pm(d_F, 1)$, $d_F = -P_{FF}^{-1}P_{Fj}$, downhill, as far as the curvature
    /// $P_{jj} + P_{jF}d_F$ (zero to rounding) or a bound allows; the patch that meets the
    /// bound is held there and, if it was free, `jd` rejoins the free list (to be factored
    /// again, or parked again).
    #[allow(clippy::too_many_arguments)]
    fn along_no_curvature(
        &self,
        jd: usize,
        x: &mut [f64],
        hold: &mut [Hold],
        free: &mut Vec<usize>,
        factor: &mut Factor,
        parked: &mut Vec<usize>,
        moved: &mut Vec<(usize, f64)>,
    ) {
        let Step { p, g, lo, hi } = *self;
        let nf = free.len();
        let mut d: Vec<f64> = free.iter().map(|&i| -p[(i, jd)]).collect();
        factor.solve(&mut d);
        d.push(1.0);
        let mut cols = free.clone();
        cols.push(jd);
        let slope: f64 = cols.iter().zip(&d).map(|(&i, di)| g[i] * di).sum();
        let curv: f64 = {
            let pd: f64 = cols.iter().zip(&d).map(|(&i, di)| p[(jd, i)] * di).sum();
            pd.max(0.0)
        };
        let sgn = -slope.signum();
        for v in &mut d {
            *v *= sgn;
        }
        let longest = if curv > 0.0 {
            slope.abs() / curv
        } else {
            f64::INFINITY
        };
        let (mut alpha, block) = ratio_test(&cols, &d, longest, x, lo, hi);
        if !alpha.is_finite() {
            alpha = 0.0;
        }
        for (b, &i) in cols.iter().enumerate() {
            let v = x[i] + alpha * d[b];
            moved.push((i, v - x[i]));
            x[i] = v;
        }
        if let Some(b) = block {
            let i = cols[b];
            let (h, v) = if d[b] > 0.0 {
                (Hold::Hi, hi)
            } else {
                (Hold::Lo, lo)
            };
            moved.push((i, v - x[i]));
            x[i] = v;
            hold[i] = h;
            if b < nf {
                free.remove(b);
                factor.remove(b);
                free.push(jd);
            }
        } else {
            parked.push(jd);
        }
    }
}

/// The largest step $\alpha\le$ `longest` along `d` (over the patches `cols`) that keeps
/// $x$ within $[\ell, u]$, and the position in `cols` of the patch that meets its bound
/// there (`None` when none does before `longest`).
fn ratio_test(
    cols: &[usize],
    d: &[f64],
    longest: f64,
    x: &[f64],
    lo: f64,
    hi: f64,
) -> (f64, Option<usize>) {
    let (mut alpha, mut block) = (longest, None);
    for (a, &i) in cols.iter().enumerate() {
        let di = d[a];
        let room = if di > 0.0 {
            (hi - x[i]) / di
        } else if di < 0.0 {
            (lo - x[i]) / di
        } else {
            f64::INFINITY
        };
        if room < alpha {
            alpha = room.max(0.0);
            block = Some(a);
        }
    }
    (alpha, block)
}

/// The rounding of $g_i = (Px + q)_i$: $\varepsilon(|P_{i:}||x| + |q_i|)$.
pub(crate) fn rounding(p: &Mat<f64>, x: &[f64], q: &[f64], i: usize) -> f64 {
    let s: f64 = p
        .col_as_slice(i)
        .iter()
        .zip(x)
        .map(|(a, b)| (a * b).abs())
        .sum();
    f64::EPSILON * (s + q[i].abs())
}

/// Roundings of its gradient above which a parked patch is followed (module docs).
const ROUNDINGS: f64 = 8.0;

/// $g \leftarrow g + \sum_i P_{:i}\,\delta x_i$ over the moves `moved` (emptied), merged by
/// patch and four columns at a time (one pass over $g$ per four columns).
fn update_gradient(p: &Mat<f64>, g: &mut [f64], moved: &mut Vec<(usize, f64)>) {
    moved.sort_unstable_by_key(|m| m.0);
    moved.dedup_by(|b, a| {
        let same = a.0 == b.0;
        if same {
            a.1 += b.1;
        }
        same
    });
    moved.retain(|m| m.1 != 0.0);
    let mut chunks = moved.chunks_exact(4);
    for c in &mut chunks {
        let cols = [c[0], c[1], c[2], c[3]].map(|(i, _)| p.col_as_slice(i));
        let [d0, d1, d2, d3] = [c[0].1, c[1].1, c[2].1, c[3].1];
        for (k, gk) in g.iter_mut().enumerate() {
            *gk += cols[0][k] * d0 + cols[1][k] * d1 + cols[2][k] * d2 + cols[3][k] * d3;
        }
    }
    for &(i, d) in chunks.remainder() {
        for (gk, pk) in g.iter_mut().zip(p.col_as_slice(i)) {
            *gk += pk * d;
        }
    }
    moved.clear();
}

/// The Cholesky factor $L$ of $P_{FF}$ in the order of the free list, kept through
/// appends (a new last row, $L y = P_{Fj}$, $l_{jj} = (P_{jj} - y^\top y)^{1/2}$) and
/// removals (the rows below the removed one move up and their trailing block takes the
/// rank-one update $L_{33}L_{33}^\top + l_{32}l_{32}^\top$), each $O(|F|^2)$.
struct Factor {
    /// Grown by doubling up to `capacity`.
    l: Mat<f64>,
    size: usize,
    capacity: usize,
}

impl Factor {
    fn new(capacity: usize) -> Factor {
        Factor {
            l: Mat::zeros(capacity.min(64), capacity.min(64)),
            size: 0,
            capacity,
        }
    }

    /// Appends `free[size]` (the free list's next patch); false when $P_{FF}$ would not be
    /// positive definite.
    fn push(&mut self, p: &Mat<f64>, free: &[usize]) -> bool {
        let k = self.size;
        if k >= self.capacity {
            return false;
        }
        if k >= self.l.nrows() {
            let m = (2 * k).clamp(64, self.capacity);
            self.l.resize_with(m, m, |_, _| 0.0);
        }
        let j = free[k];
        let mut y: Vec<f64> = free[..k].iter().map(|&i| p[(i, j)]).collect();
        if k > 0 {
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(
                self.l.as_ref().submatrix(0, 0, k, k),
                faer::MatMut::from_column_major_slice_mut(&mut y, k, 1),
                Par::Seq,
            );
        }
        let pjj = p[(j, j)];
        let d2 = pjj - y.iter().map(|v| v * v).sum::<f64>();
        if d2.is_nan() || d2 <= 1e-14 * pjj.abs() {
            return false;
        }
        for (a, v) in y.iter().enumerate() {
            self.l[(k, a)] = *v;
        }
        self.l[(k, k)] = d2.sqrt();
        self.size += 1;
        true
    }

    /// Removes the factor's row and column `a`.
    fn remove(&mut self, a: usize) {
        let k = self.size;
        if a >= k {
            // not in the factor (one being rebuilt): the next pushes rebuild it
            self.size = 0;
            return;
        }
        let mut w: Vec<f64> = (a + 1..k).map(|r| self.l[(r, a)]).collect();
        for r in a + 1..k {
            for c in 0..a {
                self.l[(r - 1, c)] = self.l[(r, c)];
            }
            for c in a + 1..=r {
                self.l[(r - 1, c - 1)] = self.l[(r, c)];
            }
        }
        for c in 0..k {
            self.l[(k - 1, c)] = 0.0;
        }
        let t = k - 1 - a;
        if t > 0 {
            let mut alpha = faer::Col::<f64>::ones(1);
            let updated = faer::linalg::cholesky::llt::update::rank_r_update_clobber(
                self.l.as_mut().submatrix_mut(a, a, t, t),
                faer::MatMut::from_column_major_slice_mut(&mut w, t, 1),
                alpha.as_diagonal_mut(),
            );
            // a positive update of a positive-definite factor cannot fail; if it did, the
            // factor is rebuilt from the next push on
            if updated.is_err() {
                self.size = 0;
                return;
            }
        }
        self.size = k - 1;
    }

    /// $x \leftarrow (LL^\top)^{-1}x$.
    fn solve(&self, x: &mut [f64]) {
        let k = self.size;
        let l = self.l.as_ref().submatrix(0, 0, k, k);
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            l,
            faer::MatMut::from_column_major_slice_mut(x, k, 1),
            Par::Seq,
        );
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(
            l.transpose(),
            faer::MatMut::from_column_major_slice_mut(x, k, 1),
            Par::Seq,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Appends and removals in any order keep $LL^\top = P_{FF}$ (to rounding), against
    /// the product of the kept factor on a seeded positive-definite matrix.
    #[test]
    fn the_factor_follows_the_free_set_through_appends_and_removals() {
        let n = 12;
        let mut s = 0x9e37_79b9_7f4a_7c15_u64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let r = Mat::from_fn(n + 3, n, |_, _| rnd());
        let p = r.transpose() * &r;
        let mut free: Vec<usize> = Vec::new();
        let mut f = Factor::new(n);
        // (patch to append) or (position to remove)
        let script: [(bool, usize); 14] = [
            (true, 3),
            (true, 7),
            (true, 0),
            (false, 1),
            (true, 11),
            (true, 5),
            (false, 0),
            (true, 2),
            (true, 9),
            (false, 3),
            (false, 3),
            (true, 4),
            (true, 8),
            (false, 0),
        ];
        for (append, v) in script {
            if append {
                free.push(v);
                assert!(f.push(&p, &free));
            } else {
                free.remove(v);
                f.remove(v);
            }
            assert_eq!(f.size, free.len());
            let k = free.len();
            for a in 0..k {
                for b in 0..k {
                    let llt: f64 = (0..k).map(|c| f.l[(a, c)] * f.l[(b, c)]).sum();
                    let want = p[(free[a], free[b])];
                    assert!(
                        (llt - want).abs() <= 1e-12 * (1.0 + want.abs()),
                        "{free:?} ({a},{b})"
                    );
                }
            }
            // and it solves P_FF x = b
            let b: Vec<f64> = (0..k).map(|a| a as f64 - 1.5).collect();
            let mut x = b.clone();
            f.solve(&mut x);
            for a in 0..k {
                let px: f64 = (0..k).map(|c| p[(free[a], free[c])] * x[c]).sum();
                assert!((px - b[a]).abs() <= 1e-9 * (1.0 + b[a].abs()));
            }
        }
        // a patch whose column repeats another's is refused, not factored
        let mut q = p.clone();
        for i in 0..n {
            q[(i, 1)] = q[(i, 0)];
            q[(1, i)] = q[(0, i)];
        }
        q[(1, 1)] = q[(0, 0)];
        let mut g = Factor::new(n);
        assert!(g.push(&q, &[0]));
        assert!(!g.push(&q, &[0, 1]));
    }
}
