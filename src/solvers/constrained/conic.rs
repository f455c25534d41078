//! The conic route: the problem reduced over stuck and tied patches, assembled as
//! clarabel's cones (module docs of [`super`]) and solved.

use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;
use faer::Mat;

use crate::error::Result;
use crate::problem::constraints::{Limits, Reduction};
use crate::solvers::kernels::QpStatus;
use crate::solvers::solve::matvec;

/// The reduced quadratic: $B^\top PB$, its linear term, and (homogeneous) the column of $e$.
pub(super) struct Reduced {
    pub(super) p: Mat<f64>,
    pub(super) q: Vec<f64>,
    pub(super) constant: f64,
    /// Homogeneous: $B^\top Px_0$, $x_0^\top Px_0$ and $q^\top x_0$ (the $e$ row of the Hessian
    /// and its linear term).
    pe: Vec<f64>,
    pee: f64,
    qe: f64,
}

pub(super) fn reduce(p: Mat<f64>, q: &[f64], red: &Reduction, homogeneous: bool) -> Reduced {
    let n = q.len();
    let nu = red.len();
    let x0 = &red.constant;
    let px0 = if x0.iter().all(|v| *v == 0.0) {
        vec![0.0; n]
    } else {
        matvec(&p, x0)
    };
    let x0px0: f64 = x0.iter().zip(&px0).map(|(a, b)| a * b).sum();
    let qx0: f64 = x0.iter().zip(q).map(|(a, b)| a * b).sum();
    let pu = if nu == n && red.groups.iter().enumerate().all(|(k, g)| g == &[k]) {
        p
    } else {
        // rows summed by group, then columns
        let mut rows = Mat::<f64>::zeros(nu, n);
        for (k, g) in red.groups.iter().enumerate() {
            for &i in g {
                for c in 0..n {
                    rows[(k, c)] += p[(i, c)];
                }
            }
        }
        Mat::from_fn(nu, nu, |a, b| {
            red.groups[b].iter().map(|&c| rows[(a, c)]).sum()
        })
    };
    let gsum = |v: &[f64]| -> Vec<f64> {
        red.groups
            .iter()
            .map(|g| g.iter().map(|&i| v[i]).sum())
            .collect()
    };
    let mut qu = gsum(q);
    let pe = gsum(&px0);
    let mut constant = 1.0;
    if !homogeneous {
        for (a, b) in qu.iter_mut().zip(&pe) {
            *a += b;
        }
        constant += 0.5 * x0px0 + qx0;
    }
    Reduced {
        p: pu,
        q: qu,
        constant,
        pe,
        pee: x0px0,
        qe: qx0,
    }
}

/// clarabel on the reduced problem with every cone (module docs). Returns the unknowns,
/// $e$, the status, iterations and clarabel's primal–dual gap (in the objective's units).
#[expect(
    clippy::too_many_lines,
    reason = "clarabel's rows in the order of the module docs (box, pairs, L1, L2, the field), each a few lines on one shared row count"
)]
pub(super) fn conic(
    sys: &Reduced,
    limits: &Limits,
    red: &Reduction,
    tol_abs: f64,
) -> Result<(Vec<f64>, f64, QpStatus, u32, f64)> {
    let nu = red.len();
    let hom = limits.homogeneous;
    let ie = nu; // column of e (when homogeneous)
    let it0 = nu + usize::from(hom); // first L1 auxiliary
    let nv = it0 + if limits.l1.is_some() { nu } else { 0 };
    // objective, upper triangle by columns
    let mut colptr = vec![0usize];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for b in 0..nu {
        let col = sys.p.col_as_slice(b);
        for (a, v) in col.iter().enumerate().take(b + 1) {
            rowval.push(a);
            nzval.push(*v);
        }
        colptr.push(rowval.len());
    }
    let mut qv = sys.q.clone();
    if hom {
        for (a, v) in sys.pe.iter().enumerate() {
            rowval.push(a);
            nzval.push(*v);
        }
        rowval.push(ie);
        nzval.push(sys.pee);
        colptr.push(rowval.len());
        qv.push(sys.qe);
    }
    while colptr.len() < nv + 1 {
        colptr.push(rowval.len());
    }
    qv.resize(nv, 0.0);
    let pm = CscMatrix::new(nv, nv, colptr, rowval, nzval);

    // A z + s = b, s in the cones
    let (mut ti, mut tj, mut tv, mut bv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0usize;
    // one row sum_i c_i x_i <= bound (times e when homogeneous)
    let mut lin = |coef: &[(usize, f64)], aux: &[(usize, f64)], bound: f64| {
        let mut konst = 0.0;
        for &(i, c) in coef {
            match red.unknown[i] {
                Some(k) => {
                    ti.push(row);
                    tj.push(k);
                    tv.push(c);
                }
                None => konst += c * red.constant[i],
            }
        }
        for &(j, c) in aux {
            ti.push(row);
            tj.push(j);
            tv.push(c);
        }
        if hom {
            ti.push(row);
            tj.push(ie);
            tv.push(konst - bound);
            bv.push(0.0);
        } else {
            bv.push(bound - konst);
        }
        row += 1;
    };
    for g in &red.groups {
        let i = g[0];
        if limits.hi.is_finite() {
            lin(&[(i, 1.0)], &[], limits.hi);
        }
        if limits.lo.is_finite() {
            lin(&[(i, -1.0)], &[], -limits.lo);
        }
    }
    if let Some(d) = limits.neighbour {
        for (i, j) in limits.pairs() {
            let same = matches!((red.unknown[i], red.unknown[j]), (Some(a), Some(b)) if a == b);
            if same || (red.unknown[i].is_none() && red.unknown[j].is_none()) {
                continue;
            }
            lin(&[(i, 1.0), (j, -1.0)], &[], d);
            lin(&[(i, -1.0), (j, 1.0)], &[], d);
        }
    }
    if let Some(p1) = limits.l1 {
        for (k, g) in red.groups.iter().enumerate() {
            lin(&[(g[0], 1.0)], &[(it0 + k, -1.0)], 0.0);
            lin(&[(g[0], -1.0)], &[(it0 + k, -1.0)], 0.0);
        }
        let used: f64 = (0..red.unknown.len())
            .filter(|i| red.unknown[*i].is_none())
            .map(|i| red.constant[i].abs())
            .sum();
        let aux: Vec<(usize, f64)> = red
            .groups
            .iter()
            .enumerate()
            .map(|(k, g)| (it0 + k, g.len() as f64))
            .collect();
        lin(&[], &aux, p1 - used);
    }
    if hom {
        for (c, b) in [(1.0, 1.0), (-1.0, 0.0)] {
            ti.push(row);
            tj.push(ie);
            tv.push(c);
            bv.push(b);
            row += 1;
        }
    }
    let n_lin = row;
    let mut cones = vec![SupportedConeT::NonnegativeConeT(n_lin)];
    if let Some(p2) = limits.l2 {
        let r = p2.sqrt();
        // s_0 = sqrt(P2) (e), s_k = sqrt|G_k| u_k, s_last = |x0| (e)
        let stuck_norm = red
            .constant
            .iter()
            .zip(&red.unknown)
            .filter(|(_, k)| k.is_none())
            .map(|(c, _)| c * c)
            .sum::<f64>()
            .sqrt();
        let start = row;
        if hom {
            ti.push(row);
            tj.push(ie);
            tv.push(-r);
            bv.push(0.0);
        } else {
            bv.push(r);
        }
        row += 1;
        for (k, g) in red.groups.iter().enumerate() {
            ti.push(row);
            tj.push(k);
            tv.push(-(g.len() as f64).sqrt());
            bv.push(0.0);
            row += 1;
        }
        if stuck_norm > 0.0 {
            if hom {
                ti.push(row);
                tj.push(ie);
                tv.push(-stuck_norm);
                bv.push(0.0);
            } else {
                bv.push(stuck_norm);
            }
            row += 1;
        }
        cones.push(SupportedConeT::SecondOrderConeT(row - start));
    }
    let am = CscMatrix::new_from_triplets(row, nv, ti, tj, tv);
    let sol = crate::solvers::qp::clarabel_solve(
        &pm,
        &qv,
        &am,
        &bv,
        &cones,
        crate::solvers::qp::Attempt {
            gap_abs: tol_abs,
            feas: Some(1e-10),
            refine: true,
            max_iter: 400,
        },
    )?;
    let status = QpStatus::from_clarabel(sol.status)?;
    let e = if hom { sol.x[ie].clamp(0.0, 1.0) } else { 1.0 };
    let gap = (sol.obj_val - sol.obj_val_dual).abs();
    Ok((sol.x[..nu].to_vec(), e, status, sol.iterations, gap))
}
