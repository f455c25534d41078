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
//! $g \leftarrow g + P_{:i}\\,\delta x_i$. The result is only a proposal: clarabel solves
//! the QP over the proposed free set and a certificate on the full problem decides.

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};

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
    /// Over the free-set cap or the work budget: the bounds are loose, solve the full QP.
    /// Otherwise no held patch has a wrong-signed multiplier, or the predictor stalled
    /// ($P_{FF}$ singular, a freed patch that cannot move): either way worth a reduced solve.
    pub abandoned: bool,
}

/// The predictor (module docs). The free set is capped at a quarter of the patches and the
/// work at half a dense factorisation of $P$ ($n^3/6$ flops; one interior-point iteration
/// of the full QP costs more than a factorisation).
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
    let nf_cap = n / 4;
    let budget = (n as f64).powi(3) / 6.0 + 100.0 * (n * n) as f64;
    let mut work = 0.0;
    let mut steps = 0;
    if free.len() > nf_cap {
        return Proposal {
            hold,
            steps,
            abandoned: true,
        };
    }
    // the patch freed last (none before the first scan)
    let mut j = usize::MAX;
    // x moved since g was last brought up to date, by patch
    let mut moved: Vec<(usize, f64)> = Vec::new();
    loop {
        // Newton steps on the free set until one lands inside the bounds. Only g_F is
        // needed here, and it is known: after a step of alpha d with P_FF d = -g_F it is
        // (1 - alpha) g_F; the rest of g is brought up to date once, before the scan.
        let mut gf: Vec<f64> = free.iter().map(|&i| g[i]).collect();
        while !free.is_empty() {
            let nf = free.len();
            steps += 1;
            work += (nf * nf * nf) as f64 / 3.0 + (2 * n * nf) as f64;
            if work > budget {
                return Proposal {
                    hold,
                    steps,
                    abandoned: true,
                };
            }
            let pff = Mat::from_fn(nf, nf, |a, b| p[(free[a], free[b])]);
            let rhs = Mat::from_fn(nf, 1, |a, _| -gf[a]);
            let Ok(llt) = pff.llt(Side::Lower) else {
                return Proposal {
                    hold,
                    steps,
                    abandoned: false,
                };
            };
            let d = llt.solve(&rhs);
            let (mut alpha, mut block) = (1.0, None);
            for (a, &i) in free.iter().enumerate() {
                let di = d[(a, 0)];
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
            if alpha == 0.0 && block.map(|a| free[a]) == Some(j) {
                // the freed patch cannot move (rounding): leave it to clarabel
                return Proposal {
                    hold,
                    steps,
                    abandoned: false,
                };
            }
            for (a, &i) in free.iter().enumerate() {
                let v = x[i] + alpha * d[(a, 0)];
                moved.push((i, v - x[i]));
                x[i] = v;
            }
            for v in &mut gf {
                *v *= 1.0 - alpha;
            }
            let Some(a) = block else { break };
            let (h, v) = if d[(a, 0)] > 0.0 {
                (Hold::Hi, hi)
            } else {
                (Hold::Lo, lo)
            };
            let i = free.swap_remove(a);
            gf.swap_remove(a);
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
            return Proposal {
                hold,
                steps,
                abandoned: false,
            };
        }
        if free.len() >= nf_cap {
            return Proposal {
                hold,
                steps,
                abandoned: true,
            };
        }
        hold[j] = Hold::Free;
        free.push(j);
    }
}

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
