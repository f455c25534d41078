//! The certificate of the splitting route: the Lagrangian bound from the best multipliers
//! of the neighbour pairs (a small LP), and each patch's share of the gap.

#![allow(clippy::needless_range_loop)]

use super::problem::Problem;
use crate::problem::constraints::Reduction;

/// One share of the certificate.
pub(super) enum Item {
    Patch(usize),
    Group(Vec<usize>),
    Pair(usize),
}

/// The gap $G$ of the module docs at `x`, with multipliers from flows along `edges`, and
/// each item's share.
pub(super) fn certificate(
    prob: &Problem,
    x: &[f64],
    edges: &[usize],
    red: &Reduction,
    y0: &[f64],
) -> (f64, Vec<(f64, Item)>, Vec<f64>) {
    let n = prob.n();
    let g = prob.gradient(x);
    // the ADMM's multipliers on the active pairs, corrected by flows: in reverse
    // breadth-first order from a root per component (a held patch where there is one),
    // each free patch passes what is left of its stationarity residual to its parent;
    // held patches keep theirs (their bound's multiplier)
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &k in edges {
        let p = prob.pairs[k];
        adj[p.i].push(k);
        adj[p.j].push(k);
    }
    let mut y = y0.to_vec();
    let mut r = g.clone();
    prob.add_diff_t(&y, &mut r);
    let mut seen = vec![false; n];
    // (a patch at the L1 penalty's kink keeps its residual, as one at a bound does; a free
    // one passes on what is left beyond its penalty's slope)
    let held: Vec<bool> = (0..n)
        .map(|i| prob.at_bound(i, x) || (prob.kinked(i) && x[i].abs() < f64::MIN_POSITIVE))
        .collect();
    let mut roots: Vec<usize> = (0..n).filter(|&i| held[i]).collect();
    roots.extend(0..n);
    for root in roots {
        if seen[root] {
            continue;
        }
        seen[root] = true;
        let mut order = vec![(root, usize::MAX)];
        let mut head = 0;
        while head < order.len() {
            let (v, _) = order[head];
            head += 1;
            for &k in &adj[v] {
                let p = prob.pairs[k];
                let w = if p.i == v { p.j } else { p.i };
                if !seen[w] {
                    seen[w] = true;
                    order.push((w, k));
                }
            }
        }
        for &(v, k) in order.iter().skip(1).rev() {
            if held[v] {
                continue;
            }
            let p = prob.pairs[k];
            let parent = if p.i == v { p.j } else { p.i };
            let pass = r[v] + prob.l1 * x[v].signum();
            y[k] += if p.i == v { -pass } else { pass };
            r[parent] += pass;
            r[v] -= pass;
        }
    }
    let (gap, items) = shares(prob, x, &g, red, &y);
    (gap, items, g)
}

/// $G$ and each item's share for the multipliers `y` at `x` ($g = Px + q$).
pub(super) fn shares(
    prob: &Problem,
    x: &[f64],
    g: &[f64],
    red: &Reduction,
    y: &[f64],
) -> (f64, Vec<(f64, Item)>) {
    let mut c = g.to_vec();
    for (k, p) in prob.pairs.iter().enumerate() {
        if !p.tie {
            c[p.i] += y[k];
            c[p.j] -= y[k];
        }
    }
    let mut items = Vec::new();
    let mut gap = 0.0;
    for grp in &red.groups {
        let ck: f64 = grp.iter().map(|&i| c[i]).sum();
        let u = x[grp[0]];
        let (l, h) = (prob.lo[grp[0]], prob.hi[grp[0]]);
        // with the L1 penalty, the group's part c u + nu m |u| against its least over the
        // box: at an end, or at the kink
        let nm = prob.l1 * grp.len() as f64;
        let part = |w: f64| ck * w + nm * w.abs();
        let mut least = part(l).min(part(h));
        if prob.kinked(grp[0]) {
            least = least.min(0.0);
        }
        let share = (part(u) - least).max(0.0);
        gap += share;
        if grp.len() == 1 {
            items.push((share, Item::Patch(grp[0])));
        } else {
            items.push((share, Item::Group(grp.clone())));
        }
    }
    for (k, p) in prob.pairs.iter().enumerate() {
        if !p.tie {
            let share = (p.d * y[k].abs() - y[k] * (x[p.i] - x[p.j])).max(0.0);
            gap += share;
            items.push((share, Item::Pair(k)));
        }
    }
    (gap, items)
}

/// The multipliers that make $G$ smallest at `x`, over the pairs at their limit: $G$ is
/// convex and piecewise linear in $y$, so this is a linear program,
/// $$\min_{y^\pm,t\ge0}\ \sum_k t_k + \sum_{\text{pairs}}\big((\delta - (Dx)\_k)y^+\_k +
///   (\delta + (Dx)\_k)y^-\_k\big),\quad t_k\ge(u_k - \ell)C_k,\ t_k\ge-(h - u_k)C_k,$$
/// over the groups $k$ the pairs touch ($C_k$ affine in $y = y^+ - y^-$). `None` when
/// clarabel does not solve it (the flows' multipliers stand).
pub(super) fn best_multipliers(
    prob: &Problem,
    x: &[f64],
    g: &[f64],
    red: &Reduction,
    tol: f64,
) -> Option<Vec<f64>> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{SolverStatus, SupportedConeT};
    let near = 1e-7 * prob.span;
    let vars: Vec<usize> = prob
        .pairs
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.tie && p.d - (x[p.i] - x[p.j]).abs() <= near)
        .map(|(k, _)| k)
        .collect();
    if vars.is_empty() {
        return None;
    }
    // the groups the pairs touch, numbered
    let mut slot: Vec<Option<usize>> = vec![None; red.groups.len()];
    let mut touched: Vec<usize> = Vec::new();
    let mut ends: Vec<[Option<usize>; 2]> = Vec::with_capacity(vars.len());
    for &k in &vars {
        let p = prob.pairs[k];
        let mut e = [None, None];
        for (m, i) in [p.i, p.j].into_iter().enumerate() {
            if let Some(grp) = red.unknown[i] {
                e[m] = Some(*slot[grp].get_or_insert_with(|| {
                    touched.push(grp);
                    touched.len() - 1
                }));
            }
        }
        ends.push(e);
    }
    let (nv, nt) = (vars.len(), touched.len());
    // columns: y+ (nv), y- (nv), t (nt)
    let ncol = 2 * nv + nt;
    let mut cost = vec![0.0; ncol];
    for (m, &k) in vars.iter().enumerate() {
        let p = prob.pairs[k];
        let dx = x[p.i] - x[p.j];
        cost[m] = (p.d - dx).max(0.0);
        cost[nv + m] = (p.d + dx).max(0.0);
    }
    for c in &mut cost[2 * nv..] {
        *c = 1.0;
    }
    // C_k = G_k + sum over its pairs of +-(y+ - y-)
    let gk: Vec<f64> = touched
        .iter()
        .map(|&grp| red.groups[grp].iter().map(|&i| g[i]).sum())
        .collect();
    // in units of the largest residual, for clarabel's tolerances
    let unit = gk.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
    if unit == 0.0 {
        return None;
    }
    let gk: Vec<f64> = gk.iter().map(|v| v / unit).collect();
    let mut coef: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nt];
    for (m, e) in ends.iter().enumerate() {
        for (side, sgn) in [(0usize, 1.0), (1, -1.0)] {
            if let Some(t) = e[side] {
                coef[t].push((m, sgn));
            }
        }
    }
    let (mut ti, mut tj, mut tv, mut bv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0usize;
    for (t, &grp) in touched.iter().enumerate() {
        let i0 = red.groups[grp][0];
        let u = x[i0];
        // t >= (u - e) C + nu m (|u| - |e|) for each end e of the box, and the L1 kink
        // e = 0 where it is inside (module docs, **L1**)
        let nm = prob.l1 * red.groups[grp].len() as f64 / unit;
        let mut ends = vec![
            ((u - prob.lo[i0]).max(0.0), prob.lo[i0]),
            (-(prob.hi[i0] - u).max(0.0), prob.hi[i0]),
        ];
        if prob.kinked(i0) {
            ends.push((u, 0.0));
        }
        for (a, e) in ends {
            for &(m, c) in &coef[t] {
                ti.extend([row, row]);
                tj.extend([m, nv + m]);
                tv.extend([a * c, -a * c]);
            }
            ti.push(row);
            tj.push(2 * nv + t);
            tv.push(-1.0);
            bv.push(-a * gk[t] - nm * (u.abs() - e.abs()));
            row += 1;
        }
    }
    for col in 0..ncol {
        ti.push(row);
        tj.push(col);
        tv.push(-1.0);
        bv.push(0.0);
        row += 1;
    }
    let am = CscMatrix::new_from_triplets(row, ncol, ti, tj, tv);
    let pm = CscMatrix::zeros((ncol, ncol));
    let sol = crate::solvers::qp::clarabel_solve(
        &pm,
        &cost,
        &am,
        &bv,
        &[SupportedConeT::NonnegativeConeT(row)],
        crate::solvers::qp::Attempt {
            gap_abs: (0.01 * tol / unit).max(1e-14),
            feas: Some(1e-12),
            refine: true,
            max_iter: 200,
        },
    )
    .ok()?;
    if !matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let mut y = vec![0.0; prob.pairs.len()];
    for (m, &k) in vars.iter().enumerate() {
        y[k] = unit * (sol.x[m] - sol.x[nv + m]);
    }
    Some(y)
}
