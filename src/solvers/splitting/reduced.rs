//! The reduced QP over the free components of a polish: its Hessian (dense, or by
//! weighted columns), the exact solve and clarabel's.

#![allow(clippy::needless_range_loop)]

use super::components::Components;
use super::problem::{Problem, Weighted};
use faer::Mat;

use crate::error::{Error, Result};
use crate::solvers::kernels::{QpStatus, POLISH_MAX};

/// $B^\top PB$, $B^\top(Px_0 + q)$ and the (patch, column) list of a [`ReducedQp`].
pub(super) type Hessian = (Mat<f64>, Vec<f64>, Vec<(usize, usize)>);

/// [`Hessian`] of `r`; refused
/// past [`POLISH_MAX`] columns.
fn hessian(prob: &Problem, r: &ReducedQp) -> Result<Hessian> {
    let n = prob.n();
    let nc = r.columns;
    if nc > POLISH_MAX {
        return Err(Error::TooLarge(format!(
            "the constrained design's polish has {nc} free unknowns, more than the {POLISH_MAX} its dense solve takes: tighten the bounds or lower the resolution"
        )));
    }
    let free: Vec<(usize, usize)> = (0..n).filter_map(|i| r.col[i].map(|c| (i, c))).collect();
    let mut h = Mat::<f64>::zeros(nc, nc);
    if let Some(w) = &prob.weighted {
        weighted_columns(prob, w, &free, &mut h)?;
    } else {
        let table = prob.table.get_or_init(|| prob.op.table());
        for (a, &(i, ca)) in free.iter().enumerate() {
            for &(j, cb) in &free[..a] {
                let v = table.entry(i, j);
                h[(ca, cb)] += v;
                h[(cb, ca)] += v;
            }
            h[(ca, ca)] += table.entry(i, i);
        }
    }
    let g0 = prob.gradient(&r.x0);
    let mut lin = vec![0.0; nc];
    for &(i, c) in &free {
        lin[c] += g0[i];
    }
    Ok((h, lin, free))
}

/// $B^\top PB$ of a weighted objective into `h`: the column $Pb_c$ of each free component
/// $c$ (its patches' indicator $b_c$; `free` lists (patch, column)) by one product, kept
/// across rounds while the component is unchanged (the face steps of [`repair`](super::repair::repair) rebuild
/// this for nearly the same components); refused past [`POLISH_MAX`] free patches.
fn weighted_columns(
    prob: &Problem,
    w: &Weighted,
    free: &[(usize, usize)],
    h: &mut Mat<f64>,
) -> Result<()> {
    let n = prob.n();
    let nc = h.nrows();
    if free.len() > POLISH_MAX {
        return Err(Error::TooLarge(format!(
            "the weighted constrained design's polish has {} free patches, more than the {POLISH_MAX} it takes: tighten the limits or lower the resolution",
            free.len()
        )));
    }
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); nc];
    for &(i, c) in free {
        members[c].push(i);
    }
    let mut cache = w.columns.borrow_mut();
    if cache.len() + nc > 2 * POLISH_MAX {
        // (each column is a vector over all patches)
        cache.clear();
    }
    let mut b = vec![0.0; n];
    for m in &members {
        if !cache.contains_key(m) {
            for &i in m {
                b[i] = 1.0;
            }
            let col = (w.product)(&b);
            for &i in m {
                b[i] = 0.0;
            }
            w.products.set(w.products.get() + 1);
            cache.insert(m.clone(), col);
        }
    }
    for (cb, m) in members.iter().enumerate() {
        let col = &cache[m];
        for &(i, ca) in free {
            h[(ca, cb)] += col[i];
        }
        h[(cb, cb)] += w.shift * m.len() as f64;
    }
    // the columns' rounding makes the sum slightly unsymmetric
    for b in 0..nc {
        for a in 0..b {
            let v = 0.5 * (h[(a, b)] + h[(b, a)]);
            h[(a, b)] = v;
            h[(b, a)] = v;
        }
    }
    Ok(())
}

/// The equality problem of [`ReducedQp`] without its inequalities:
/// $B^\top PBu = -B^\top(Px_0 + q + \nu s)$, $s$ the signs of the free patches at `near`
/// (the L1 penalty, linear within them).
pub(super) fn exact_solve(prob: &Problem, r: &ReducedQp, near: &[f64]) -> Result<Vec<f64>> {
    let nc = r.columns;
    if nc == 0 {
        return Ok(r.x0.clone());
    }
    let (h, mut lin, free) = hessian(prob, r)?;
    if prob.l1 > 0.0 {
        for &(i, c) in &free {
            lin[c] += prob.l1 * near[i].signum();
        }
    }
    let rhs: Vec<f64> = lin.iter().map(|v| -v).collect();
    let u = match crate::solvers::solve::cholesky_solve(h.clone(), &rhs) {
        Ok((u, cond)) if cond * f64::EPSILON < 1e-6 => u,
        _ => crate::solvers::solve::solve_eig_threshold(&h, &rhs)?.x,
    };
    let mut x = r.x0.clone();
    for &(i, c) in &free {
        x[i] += u[c];
    }
    Ok(x)
}

/// The problem in the free components: $x = x_0 + Bu$.
pub(super) struct ReducedQp {
    /// Free components.
    pub(super) columns: usize,
    pub(super) x0: Vec<f64>,
    /// The column of each patch of a free component.
    pub(super) col: Vec<Option<usize>>,
    /// Bounds on each column (the tightest over its patches).
    pub(super) lo: Vec<f64>,
    pub(super) hi: Vec<f64>,
    /// Pairs between two free components (a pair from one to a fixed patch is in the
    /// column's bounds).
    pub(super) rows: Vec<usize>,
}

/// Builds [`ReducedQp`]; the patches the working set forces out of their limits when it
/// cannot.
pub(super) fn reduced(
    prob: &Problem,
    comp: &mut Components,
    feas: f64,
) -> std::result::Result<ReducedQp, Vec<usize>> {
    let n = prob.n();
    let mut x0 = vec![0.0; n];
    let mut col: Vec<Option<usize>> = vec![None; n];
    let mut col_of_root: Vec<Option<usize>> = vec![None; n];
    let (mut lo, mut hi) = (Vec::new(), Vec::new());
    let mut bad = Vec::new();
    for i in 0..n {
        let (r, o) = comp.find(i);
        if let Some(v) = comp.fixed[r] {
            x0[i] = v + o;
            if x0[i] < prob.lo[i] - feas || x0[i] > prob.hi[i] + feas {
                bad.push(i);
            }
        } else {
            x0[i] = o;
            let c = *col_of_root[r].get_or_insert_with(|| {
                lo.push(f64::NEG_INFINITY);
                hi.push(f64::INFINITY);
                lo.len() - 1
            });
            col[i] = Some(c);
            lo[c] = lo[c].max(prob.lo[i] - o);
            hi[c] = hi[c].min(prob.hi[i] - o);
        }
    }
    // a pair from a free component to a fixed patch bounds the component's unknown: it
    // tightens the column's box instead of adding a row
    let mut fixed_ends: Vec<Vec<usize>> = vec![Vec::new(); lo.len()];
    let mut rows = Vec::new();
    for (k, p) in prob.pairs.iter().enumerate() {
        match (col[p.i], col[p.j]) {
            (Some(a), Some(b)) if a != b => rows.push(k),
            (Some(a), None) => {
                // u_a + x0_i - x0_j in [-d, d]
                let c = x0[p.j] - x0[p.i];
                lo[a] = lo[a].max(c - p.d);
                hi[a] = hi[a].min(c + p.d);
                fixed_ends[a].push(p.j);
            }
            (None, Some(b)) => {
                // x0_i - u_b - x0_j in [-d, d]
                let c = x0[p.i] - x0[p.j];
                lo[b] = lo[b].max(c - p.d);
                hi[b] = hi[b].min(c + p.d);
                fixed_ends[b].push(p.i);
            }
            _ => {
                if (x0[p.i] - x0[p.j]).abs() > p.d + feas {
                    bad.extend([p.i, p.j]);
                }
            }
        }
    }
    let mut empty = vec![false; lo.len()];
    for c in 0..lo.len() {
        if lo[c] > hi[c] + feas {
            empty[c] = true;
            bad.extend(&fixed_ends[c]);
        }
    }
    for i in 0..n {
        if col[i].is_some_and(|c| empty[c]) {
            bad.push(i);
        }
    }
    if !bad.is_empty() {
        return Err(bad);
    }
    for c in 0..lo.len() {
        if lo[c] > hi[c] {
            let m = 0.5 * (lo[c] + hi[c]);
            lo[c] = m;
            hi[c] = m;
        }
    }
    Ok(ReducedQp {
        columns: lo.len(),
        x0,
        col,
        lo,
        hi,
        rows,
    })
}

/// clarabel on [`ReducedQp`]: the patches' values and, per pair, the multiplier of its
/// difference rows (0 where it has none).
pub(super) fn solve_reduced(
    prob: &Problem,
    r: &ReducedQp,
    near: &[f64],
) -> Result<(Vec<f64>, Vec<f64>)> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::SupportedConeT;
    let nc = r.columns;
    let mut y = vec![0.0; prob.pairs.len()];
    if nc == 0 {
        return Ok((r.x0.clone(), y));
    }
    let (h, lin, free) = hessian(prob, r)?;
    // the objective scaled to order one for clarabel
    let hs = (0..nc).map(|c| h[(c, c)].abs()).fold(0.0, f64::max);
    let sc = if hs > 0.0 { 1.0 / hs } else { 1.0 };
    let (lo0, hi0) = (r.lo[0], r.hi[0]);
    // one box for every patch (the bounds are copies of one pair of values)
    let uniform = |v: &[f64], first: f64| v.iter().all(|x| x.to_bits() == first.to_bits());
    if r.rows.is_empty() && uniform(&r.lo, lo0) && uniform(&r.hi, hi0) && prob.l1 <= 0.0 {
        // bounds alone: the active-set route of the dense design on the free patches
        let mut hsc = h;
        hsc *= faer::Scale(sc);
        let q: Vec<f64> = lin.iter().map(|v| sc * v).collect();
        // the predictor starts from the ADMM's point (each column's last patch)
        let mut start = vec![0.0; nc];
        for &(i, c) in &free {
            start[c] = near[i] - r.x0[i];
        }
        let qp = crate::solvers::qp::Qp {
            p: &hsc,
            q: &q,
            constant: sc * prob.objective(&r.x0),
            bounds: crate::solvers::qp::Bounds::Box { lo: lo0, hi: hi0 },
            gap_rel: 1e-12,
            floor: sc * prob.floor,
            start: Some(&start),
        };
        let sol = crate::solvers::qp::solve_bounded(&qp, true)?;
        QpStatus::from_clarabel(sol.status)?;
        let mut x = r.x0.clone();
        for &(i, c) in &free {
            x[i] += sol.x[c];
        }
        return Ok((x, y));
    }
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
    for b in 0..nc {
        for a in 0..=b {
            rowval.push(a);
            nzval.push(sc * h[(a, b)]);
        }
        colptr.push(rowval.len());
    }
    // with the L1 penalty, an auxiliary t_j >= |x_j| per free patch, nu t_j in the objective
    let nt = if prob.l1 > 0.0 { free.len() } else { 0 };
    for _ in 0..nt {
        colptr.push(rowval.len());
    }
    let nv = nc + nt;
    let pm = CscMatrix::new(nv, nv, colptr, rowval, nzval);
    let mut q: Vec<f64> = lin.iter().map(|v| sc * v).collect();
    q.extend(std::iter::repeat_n(sc * prob.l1, nt));
    let (mut ti, mut tj, mut tv, mut bv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0usize;
    for c in 0..nc {
        for (sgn, bound) in [(1.0, r.hi[c]), (-1.0, -r.lo[c])] {
            if bound.is_finite() {
                ti.push(row);
                tj.push(c);
                tv.push(sgn);
                bv.push(bound);
                row += 1;
            }
        }
    }
    let mut pair_rows = Vec::with_capacity(r.rows.len());
    for &k in &r.rows {
        let p = prob.pairs[k];
        let konst = r.x0[p.i] - r.x0[p.j];
        let first = row;
        for sgn in [1.0, -1.0] {
            // sgn (x_i - x_j) <= d
            if let Some(a) = r.col[p.i] {
                ti.push(row);
                tj.push(a);
                tv.push(sgn);
            }
            if let Some(b) = r.col[p.j] {
                ti.push(row);
                tj.push(b);
                tv.push(-sgn);
            }
            bv.push(p.d - sgn * konst);
            row += 1;
        }
        pair_rows.push((k, first));
    }
    if nt > 0 {
        // +-(x0_j + u_c) - t_j <= 0
        for (a, &(i, c)) in free.iter().enumerate() {
            for sgn in [1.0, -1.0] {
                ti.extend([row, row]);
                tj.extend([c, nc + a]);
                tv.extend([sgn, -1.0]);
                bv.push(-sgn * r.x0[i]);
                row += 1;
            }
        }
    }
    let am = CscMatrix::new_from_triplets(row, nv, ti, tj, tv);
    let f0 = prob.objective(&r.x0).abs().max(1e-300);
    let sol = crate::solvers::qp::clarabel_solve(
        &pm,
        &q,
        &am,
        &bv,
        &[SupportedConeT::NonnegativeConeT(row)],
        crate::solvers::qp::Attempt {
            gap_abs: (1e-12 * sc * f0).max(1e-15),
            feas: Some(1e-10),
            refine: true,
            max_iter: 400,
        },
    )?;
    QpStatus::from_clarabel(sol.status)?;
    let mut x = r.x0.clone();
    for &(i, c) in &free {
        x[i] += sol.x[c].clamp(r.lo[c], r.hi[c]);
    }
    for (k, first) in pair_rows {
        y[k] = (sol.z[first] - sol.z[first + 1]) / sc;
    }
    Ok((x, y))
}
